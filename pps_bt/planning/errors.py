"""Errors of the planning package.

Expected planning outcomes (no path within the budget, goal outside the workspace, start in
collision) are *not* errors: the planners return a failed result that says why. These
exceptions signal programming or configuration mistakes: a malformed box, an unknown
planner name, a broken workspace cache.
"""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["PlanningError", "SceneError", "UnknownPlannerError", "WorkspaceError"]


class PlanningError(PPSBTError):
    """Root of the errors the planning package raises on purpose."""


class SceneError(PlanningError, ConfigurationError):
    """A box or scene is malformed: NaN, wrong shape, non-positive size."""


class UnknownPlannerError(PlanningError, ConfigurationError):
    """A planner name that the package does not provide."""


class WorkspaceError(PlanningError, ConfigurationError):
    """A workspace map cannot be built or read (bad resolution, corrupt cache file)."""
