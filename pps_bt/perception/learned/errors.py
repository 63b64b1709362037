"""Errors of the learned perception (all :class:`~pps_bt.errors.PPSBTError`)."""

from __future__ import annotations

from pps_bt.errors import PPSBTError

__all__ = ["DatasetError", "WeightsError"]


class DatasetError(PPSBTError):
    """A dataset folder is missing, of another kind or version, or damaged."""


class WeightsError(PPSBTError):
    """A weight or model file is missing, damaged, or made for another architecture."""
