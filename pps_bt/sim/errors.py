"""Errors of the simulation package."""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["SimError", "UnknownPropError", "MotionError", "UnknownNameError"]


class SimError(PPSBTError):
    """Something went wrong in the simulated world."""


class UnknownPropError(ConfigurationError, SimError):
    """A prop name that the world does not have."""


class UnknownNameError(ConfigurationError, SimError):
    """A joint, body, camera or taxel name that the world does not have."""


class MotionError(ConfigurationError, SimError):
    """A scripted motion that cannot be played: NaN target, outside the workspace, bad timing."""
