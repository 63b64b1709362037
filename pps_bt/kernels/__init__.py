"""Every compiled loop of pps-bt, behind one compile helper (a leaf package).

* :mod:`pps_bt.kernels.compile`: :func:`compile_kernel` (numba, fixed signatures, disk
  cache with a fallback) and the argument types;
* :mod:`pps_bt.kernels.point_rows`: the packed PPS point rows both the PPS and the
  controller use (:data:`POINT_ROW`, :class:`PointRows`);
* :mod:`pps_bt.kernels.pps`: posing, receptive fields, aggregation, touch;
* :mod:`pps_bt.kernels.control`: the control step's QP and the PPS velocity bounds.

This package imports only NumPy and numba: the packages that use it (``pps``,
``control``) wrap the loops in validated, typed APIs.
"""

from pps_bt.kernels.compile import cache_dir, compile_kernel, project_cache_dir
from pps_bt.kernels.point_rows import POINT_ROW, PointRowLayout, PointRows

__all__ = ["POINT_ROW", "PointRowLayout", "PointRows", "cache_dir", "compile_kernel",
           "project_cache_dir"]
