"""Errors of :mod:`pps_bt.bags`: one subclass of :class:`~pps_bt.errors.PPSBTError` each."""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["BagError", "BagConfigError", "BagNotFoundError", "BagFormatError",
           "UnknownTopicError"]


class BagError(PPSBTError):
    """Root of the errors of the bag recorder and reader."""


class BagConfigError(BagError, ConfigurationError):
    """A recorder or reader was given a bad value (a non-finite stamp, a bad rate, ...)."""


class BagNotFoundError(BagError, FileNotFoundError):
    """No bag at the path given (or the path is not a rosbag2 folder or file)."""


class BagFormatError(BagError):
    """The bag cannot be read: not a rosbag2 bag, truncated beyond repair, foreign types."""


class UnknownTopicError(BagError, KeyError):
    """A topic that the recorder does not write or the bag does not hold."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""
