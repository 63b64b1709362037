"""The one exception tree of pps-bt.

Every error the package raises on purpose derives from :class:`PPSBTError`, so a caller
can catch everything pps-bt means to signal with one ``except``. Each package defines its
specific subclasses next to its code; the messages name the bad value and how to fix it.
"""

from __future__ import annotations

__all__ = ["PPSBTError", "ConfigurationError", "ModelError"]


class PPSBTError(Exception):
    """Root of every error pps-bt raises on purpose."""


class ConfigurationError(PPSBTError, ValueError):
    """A value given to pps-bt is malformed or out of range (bad argument, NaN, ...)."""


class ModelError(PPSBTError):
    """The robot description cannot be found or does not hold what pps-bt needs."""
