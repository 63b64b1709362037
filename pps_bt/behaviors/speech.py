"""Say, Listen and the stop guard, against :class:`~pps_bt.behaviors.context.SpeechChannel`."""

from __future__ import annotations

import re
from collections.abc import Callable

from pps_bt.behaviors.base import ContextBehaviour, Status
from pps_bt.behaviors.params import fill

__all__ = ["Listen", "Say", "StopOnRequest", "is_stop"]

_STOP = re.compile(r"\b(stop|halt|freeze|abort)\b", re.IGNORECASE)


def is_stop(text: str) -> bool:
    """Whether a line asks the robot to stop (``"stop!"``, ``"iCub, halt"``)."""
    return _STOP.search(text) is not None


class Say(ContextBehaviour):
    """Speak a line (a template on the task parameters) once; SUCCESS the same tick."""

    def __init__(self, text: str, name: str | None = None) -> None:
        super().__init__(name or f'Say "{text if len(text) <= 32 else text[:31] + "…"}"')
        self.text = text

    def update(self) -> Status:
        """Say the line."""
        line = fill(self.text)
        self.context.say(line)
        self.feedback_message = line
        return Status.SUCCESS


class Listen(ContextBehaviour):
    """Wait for a line that ``accept`` takes, said after the behaviour started.

    RUNNING until such a line is heard (SUCCESS, kept in :attr:`line`), FAILURE after
    ``timeout_s`` [s] of simulated time (None: never).
    """

    def __init__(self, accept: Callable[[str], bool], timeout_s: float | None = None,
                 name: str = "Listen") -> None:
        super().__init__(name)
        self.accept, self.timeout_s = accept, timeout_s
        self.line: str | None = None
        self._since = 0.0

    def initialise(self) -> None:
        """Listen from now on."""
        self._since, self.line = self.context.now, None

    def update(self) -> Status:
        """Look through the lines heard since the start."""
        for heard in self.context.heard_since(self._since):
            if self.accept(heard.text):
                self.line = heard.text
                self.feedback_message = f'heard "{heard.text}"'
                return Status.SUCCESS
        if self.timeout_s is not None and self.context.now - self._since >= self.timeout_s:
            self.feedback_message = f"heard nothing in {self.timeout_s:g} s"
            return Status.FAILURE
        self.feedback_message = "listening"
        return Status.RUNNING


class StopOnRequest(ContextBehaviour):
    """The guard of a task: SUCCESS until the partner says "stop", then FAILURE.

    On the tick it hears a stop line (said after the guard's first tick) it asks the
    context to stop (the runtime cancels every skill and holds the arm before the next
    control period) and fails, so a memoryless parent preempts the task (its skills'
    ``terminate(INVALID)`` cancel them too). It keeps failing afterwards.
    """

    def __init__(self, is_stop_line: Callable[[str], bool] = is_stop,
                 name: str = "Stop?") -> None:
        super().__init__(name)
        self.is_stop_line = is_stop_line
        self._since: float | None = None
        self.line: str | None = None

    def update(self) -> Status:
        """Fail once a stop line was heard."""
        context = self.context
        if self._since is None:
            self._since = context.now
        if self.line is None:
            for heard in context.heard_since(self._since):
                if self.is_stop_line(heard.text):
                    self.line = heard.text
                    context.stop(f'partner said "{heard.text}"')
                    break
        if self.line is not None:
            self.feedback_message = f'stopped: "{self.line}"'
            return Status.FAILURE
        self.feedback_message = "no stop heard"
        return Status.SUCCESS
