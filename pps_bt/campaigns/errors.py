"""Errors of :mod:`pps_bt.campaigns`: one subclass of :class:`~pps_bt.errors.PPSBTError` each."""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["CampaignError", "CampaignConfigError", "CampaignFileError", "UnknownKindError",
           "BackendError"]


class CampaignError(PPSBTError):
    """Root of the errors of the campaign runner, its files and its reports."""


class CampaignConfigError(CampaignError, ConfigurationError):
    """A campaign, trial or runner was given a bad value (a bad parameter, workers < 1, ...)."""


class CampaignFileError(CampaignConfigError):
    """A campaign YAML file cannot be used: ``file:line: reason``."""

    def __init__(self, path: str, line: int, reason: str) -> None:
        self.path, self.line, self.reason = path, line, reason
        super().__init__(f"{path}:{line}: {reason}" if line else f"{path}: {reason}")


class UnknownKindError(CampaignConfigError, KeyError):
    """A trial kind that is neither registered nor a ``package.module:function`` path."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""


class BackendError(CampaignError):
    """The backend cannot run trials (Ray missing or unreachable, workers failing to start)."""
