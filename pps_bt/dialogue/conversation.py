"""The speech channel between the robot and its partner: :class:`Conversation`.

A behaviour tree's Say and Listen behaviours talk through the three calls of
:class:`SpeechChannel` and nothing else, so the same tree runs against a scripted
dialogue (a :class:`~pps_bt.dialogue.player.DialoguePlayer` feeding the partner's lines
as they fall due), a keyboard or a test that pushes lines with :meth:`Conversation.tell`.
Times are the simulated clock [s]; every utterance is kept in the transcript.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

from pps_bt.dialogue.errors import DialogueError
from pps_bt.errors import ConfigurationError

if TYPE_CHECKING:
    from pps_bt.dialogue.player import DialoguePlayer

__all__ = ["Speaker", "Utterance", "SpeechChannel", "Conversation", "ConversationError"]

Speaker = Literal["robot", "partner"]


class ConversationError(DialogueError, ConfigurationError):
    """A line or a time given to a conversation is unusable (not a string, NaN time)."""


@dataclass(frozen=True)
class Utterance:
    """One line said.

    Attributes:
        speaker: ``"robot"`` or ``"partner"``.
        text: what was said.
        time_s: when [s, simulated clock].
        name: the dialogue file's name for a scripted partner line ("" otherwise).
    """

    speaker: Speaker
    text: str
    time_s: float
    name: str = ""

    def __post_init__(self) -> None:
        if self.speaker not in ("robot", "partner"):
            raise ConversationError(
                f"speaker = {self.speaker!r}; use 'robot' or 'partner'")
        if not isinstance(self.text, str):
            raise ConversationError(f"text = {self.text!r} is not a string")
        object.__setattr__(self, "time_s", _time(self.time_s))


def _time(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            float(value)) or float(value) < 0:
        raise ConversationError(f"time_s = {value!r} must be a finite time >= 0 [s]")
    return float(value)


@runtime_checkable
class SpeechChannel(Protocol):
    """What Say/Listen behaviours need: robot lines out, partner lines in, a record."""

    def say(self, text: str, time_s: float) -> None:
        """The robot says ``text`` at ``time_s`` [s]."""

    def hear(self, time_s: float) -> list[Utterance]:
        """The partner lines said up to ``time_s`` that no earlier call returned."""

    def transcript(self) -> list[Utterance]:
        """Everything said so far, in time order."""


class Conversation:
    """A :class:`SpeechChannel` in memory, optionally fed by a scripted partner.

    Args:
        player: plays a dialogue file's partner (its lines fall due as time passes and as
            the robot speaks); ``None`` for lines pushed with :meth:`tell` only.
    """

    def __init__(self, player: DialoguePlayer | None = None) -> None:
        self.player = player
        self._lines: list[Utterance] = []
        self._taken: set[int] = set()  # indices of the partner lines hear() returned

    def say(self, text: str, time_s: float) -> None:
        """The robot says ``text`` at ``time_s`` [s]; a scripted partner hears it."""
        line = Utterance("robot", text, time_s)
        self._lines.append(line)
        if self.player is not None:
            self.player.robot_said(text, line.time_s)

    def tell(self, text: str, time_s: float) -> None:
        """The partner says ``text`` at ``time_s`` [s] (a keyboard, a test)."""
        self._lines.append(Utterance("partner", text, time_s))

    def event(self, name: str, time_s: float) -> None:
        """A named event (a sub-task outcome such as ``receive.success``) at ``time_s``,
        passed to the scripted partner's triggers."""
        if self.player is not None:
            self.player.event(name, _time(time_s))

    def hear(self, time_s: float) -> list[Utterance]:
        """The partner lines said up to ``time_s`` not returned before, in time order."""
        now = _time(time_s)
        if self.player is not None:
            self._lines.extend(self.player.due(now))
        fresh = [(i, u) for i, u in enumerate(self._lines) if u.speaker == "partner"
                 and i not in self._taken and u.time_s <= now]
        fresh.sort(key=lambda item: item[1].time_s)
        self._taken.update(i for i, _ in fresh)
        return [u for _, u in fresh]

    def heard(self, since_time_s: float) -> list[Utterance]:
        """Every partner line said at or after ``since_time_s`` (consumed or not)."""
        since = _time(since_time_s)
        return [u for u in self.transcript() if u.speaker == "partner" and u.time_s >= since]

    def transcript(self) -> list[Utterance]:
        """Everything said so far, in time order (on a tie, in the order it was said)."""
        return sorted(self._lines, key=lambda u: u.time_s)
