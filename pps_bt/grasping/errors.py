"""Errors of the grasping package."""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["GraspingError", "PointCloudError", "FitError"]


class GraspingError(PPSBTError):
    """Root of the errors :mod:`pps_bt.grasping` raises."""


class PointCloudError(GraspingError, ConfigurationError):
    """A point cloud cannot be fitted: too few finite points, wrong shape, or degenerate
    (all points on a line or a plane). The message names the problem and the numbers."""


class FitError(GraspingError):
    """The optimiser failed on a valid cloud (its own exception is chained as the cause)."""
