"""Errors of the peripersonal-space package.

All derive from :class:`PPSError`, itself a :class:`pps_bt.errors.PPSBTError`; the ones
about bad input values are also :class:`pps_bt.errors.ConfigurationError` (a
``ValueError``), so callers that validate arguments can catch them the usual way.
"""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = [
    "PPSError",
    "StimulusError",
    "ReceptiveFieldError",
    "HistogramFileError",
    "LinkPoseError",
    "TaxelNameError",
    "PPSValueError",
]


class PPSError(PPSBTError):
    """Root of every error the PPS package raises on purpose."""


class StimulusError(PPSError, ConfigurationError):
    """A stimulus is malformed: NaN position, negative radius, valence outside [-1, 1], a
    missing field in the OPC entity it was built from."""


class ReceptiveFieldError(PPSError, ConfigurationError):
    """A receptive field's geometry or histogram is malformed (bad shape, negative counts,
    no positive count at all, non-positive angle)."""


class HistogramFileError(ReceptiveFieldError):
    """A saved receptive-field file cannot be read back (missing, not JSON, wrong format,
    missing keys, bad values)."""


class LinkPoseError(PPSError, ConfigurationError):
    """A link pose needed to place the skin is missing or is not a rigid (4, 4) transform."""


class TaxelNameError(PPSError, ConfigurationError):
    """A taxel name (e.g. a key of a pressure map) is not one of the skin's taxels."""


class PPSValueError(PPSError, ConfigurationError):
    """A PPS parameter or reading is out of range (threshold, full scale, adjacency
    distance, a NaN or negative pressure)."""
