"""Thesis experiments, benchmarks and their plots, on top of the library's public API.

Nothing in the library packages (``robot``, ``knowledge``, ``pps``, ``control``,
``planning``, ``kernels``) imports this package: it is where the simulator, matplotlib
and the measurement loops meet. ``pps-bt bench NAME`` runs :mod:`pps_bt.experiments.bench`,
``pps-bt experiment ...`` runs :mod:`pps_bt.experiments.control`.
"""
