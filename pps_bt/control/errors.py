"""Errors of the reactive controller, all rooted at :class:`pps_bt.errors.PPSBTError`.

Expected runtime conditions (an infeasible QP, a failed solve) are *not* errors: the
controller answers them with a safe stop and reports it in
:class:`~pps_bt.control.controller.ControlCommand`. These exceptions signal programming or
configuration mistakes: a bad target, an unknown frame, an out-of-range setting.
"""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = [
    "ControlError",
    "ControllerConfigError",
    "TargetError",
    "UnknownFrameError",
    "UnreachableTargetError",
]


class ControlError(PPSBTError):
    """Root of the errors of :mod:`pps_bt.control`."""


class ControllerConfigError(ControlError, ConfigurationError):
    """A controller setting is malformed or out of range (gain, period, speed, ...)."""


class TargetError(ControlError, ConfigurationError):
    """A target is malformed: NaN, wrong shape, not a rotation, negative tolerance."""


class UnknownFrameError(TargetError):
    """A target or setting names a control point or link the controller does not have."""

    def __init__(self, name: str, kind: str, known: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {kind} {name!r}; known {kind}s: {sorted(known)}")
        self.name = name
        self.known = tuple(known)


class UnreachableTargetError(TargetError):
    """A target lies farther from the arm's first joint than the arm can reach."""
