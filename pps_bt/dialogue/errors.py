"""Errors of the dialogue package."""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["DialogueError", "DialogueFileError", "TeachError"]


class DialogueError(PPSBTError):
    """Root of the errors :mod:`pps_bt.dialogue` raises."""


class DialogueFileError(DialogueError, ConfigurationError):
    """A dialogue (or test-set) file cannot be used. The message reads
    ``file:line: reason``; ``path``, ``line`` (1-based, 0 when unknown) and ``reason``
    hold the parts."""

    def __init__(self, path: str, line: int, reason: str) -> None:
        self.path = path
        self.line = line
        self.reason = reason
        super().__init__(f"{path}:{line}: {reason}")


class TeachError(DialogueError, ConfigurationError):
    """A label cannot be taught: a bad label, or no object in the partner's hand. The
    store is left exactly as it was."""
