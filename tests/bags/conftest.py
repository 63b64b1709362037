"""Bag regression tests: every ``*.scenario.yaml`` here is judged on its sample bag.

The hooks of :mod:`pps_bt.bags.pytest_plugin` are imported (not listed in
``pytest_plugins``, which pytest refuses in a conftest below the rootdir), so they act on
this folder only. Regenerate the bags with ``pps-bt bag samples --out tests/bags``.
"""

from pps_bt.bags.pytest_plugin import pytest_collect_file, pytest_terminal_summary

__all__ = ["pytest_collect_file", "pytest_terminal_summary"]
