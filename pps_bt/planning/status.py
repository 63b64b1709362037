"""How a planning call ended: one enum shared by every planner of the package."""

from __future__ import annotations

import enum

__all__ = ["PlanStatus"]


class PlanStatus(enum.Enum):
    """Outcome of a planning call; only ``SOLVED`` carries a path.

    The failures are expected runtime conditions (a behaviour turns them into FAILURE with
    the result's message), not exceptions.
    """

    SOLVED = "solved"
    """A collision-free path to the goal was found."""
    TIMEOUT = "timeout"
    """The time budget ran out before a path was found."""
    INVALID_INPUT = "invalid_input"
    """NaN or malformed start/goal, or inconsistent (overlapping) boxes."""
    START_IN_COLLISION = "start_in_collision"
    """The start (or one of the start control points) lies in an obstacle."""
    GOAL_UNREACHABLE = "goal_unreachable"
    """The goal lies outside the workspace, in an obstacle, or has no collision-free IK."""
    PLANNER_ERROR = "planner_error"
    """OMPL itself failed (reported, never raised)."""
