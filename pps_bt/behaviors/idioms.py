"""Reusable subtrees and decorators: retry with a limit, sim-time timeout, wait-until,
say-and-fail, ask-again, and the stop guard around a task.

Time here is simulated time (the context's clock): py_trees' own ``Timeout`` reads the
wall clock and would make a run depend on the machine's speed.
"""

from __future__ import annotations

from collections.abc import Callable

import py_trees

from pps_bt.behaviors.base import ContextDecorator, Status
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.behaviors.params import fill
from pps_bt.behaviors.speech import Say, StopOnRequest

__all__ = [
    "FailWith",
    "RetryWithLimit",
    "SimTimeout",
    "WaitUntil",
    "ask_again",
    "guarded_by_stop",
    "say_and_fail",
    "wait_until",
]

Behaviour = py_trees.behaviour.Behaviour


def feedback(node: Behaviour) -> str:
    """A node's feedback message, or its running/last tip's when it has none (composites)."""
    if node.feedback_message:
        return str(node.feedback_message)
    tip = node.tip()
    return str(tip.feedback_message) if tip is not None and tip is not node else ""


class RetryWithLimit(ContextDecorator):
    """Re-run a failed child up to ``attempts`` times in all.

    After a FAILURE with attempts left, ``on_retry()`` runs (advance to the next grasp
    candidate, say something) and the decorator returns RUNNING; the child starts afresh
    on the next tick. ``on_retry`` returning False ends the retries early (no candidate
    left). With ``say`` (a template, or a callable returning one or None, e.g. a line
    chosen by the failed skill's :attr:`SkillBehaviour.reason`) the robot says it before
    each retry (the context is then needed). FAILURE after the last attempt, with the
    child's last feedback.
    """

    def __init__(self, child: Behaviour, attempts: int,
                 on_retry: Callable[[], bool | None] | None = None,
                 say: str | Callable[[], str | None] | None = None,
                 name: str | None = None) -> None:
        if attempts < 1:
            raise BehaviorConfigError(f"attempts = {attempts} must be >= 1")
        super().__init__(name or f"Retry x{attempts}", child)
        self.attempts, self.on_retry, self.say = attempts, on_retry, say
        self.failures = 0

    def setup(self, **kwargs: object) -> None:
        """The context is optional here (used by nothing but ``on_retry``)."""
        if "context" in kwargs:
            super().setup(**kwargs)

    def initialise(self) -> None:
        """A fresh start: no failures yet."""
        self.failures = 0

    def update(self) -> Status:
        """Pass SUCCESS/RUNNING through; retry a FAILURE while attempts are left."""
        status = self.decorated.status
        if status is not Status.FAILURE:
            self.feedback_message = (f"attempt {self.failures + 1}/{self.attempts}: "
                                     f"{feedback(self.decorated)}")
            return status
        self.failures += 1
        why = feedback(self.decorated)
        if self.failures < self.attempts:
            more = self.on_retry() if self.on_retry is not None else None
            if more is not False:
                line = self.say() if callable(self.say) else self.say
                if line is not None:
                    self.context.say(fill(line))
                self.feedback_message = f"attempt {self.failures} failed ({why}); retrying"
                return Status.RUNNING
        self.feedback_message = f"failed after {self.failures} attempt(s): {why}"
        return Status.FAILURE


class SimTimeout(ContextDecorator):
    """FAILURE when the child is still RUNNING ``duration_s`` [s] of sim time after it
    started (the child is then preempted: its ``terminate(INVALID)`` cancels it)."""

    def __init__(self, child: Behaviour, duration_s: float, name: str | None = None) -> None:
        if not duration_s > 0:
            raise BehaviorConfigError(f"duration_s = {duration_s} must be > 0 [s]")
        super().__init__(name or f"Timeout {duration_s:g} s", child)
        self.duration_s = duration_s
        self._start = 0.0

    def initialise(self) -> None:
        """Start the clock."""
        self._start = self.context.now

    def update(self) -> Status:
        """The child's status, or FAILURE once the time is up."""
        status = self.decorated.status
        if status is Status.RUNNING and self.context.now - self._start >= self.duration_s:
            self.feedback_message = (f"timed out after {self.duration_s:g} s: "
                                     f"{feedback(self.decorated)}")
            return Status.FAILURE
        self.feedback_message = feedback(self.decorated)
        return status


class WaitUntil(ContextDecorator):
    """Tick a condition until it succeeds: RUNNING while it fails, SUCCESS once it holds,
    FAILURE (with the condition's last feedback) after ``timeout_s`` [s] of sim time."""

    def __init__(self, condition: Behaviour, timeout_s: float, name: str | None = None) -> None:
        if not timeout_s > 0:
            raise BehaviorConfigError(f"timeout_s = {timeout_s} must be > 0 [s]")
        super().__init__(name or f"Until {condition.name}", condition)
        self.timeout_s = timeout_s
        self._start = 0.0

    def initialise(self) -> None:
        """Start the clock."""
        self._start = self.context.now

    def update(self) -> Status:
        """SUCCESS, RUNNING, or FAILURE after the timeout."""
        status = self.decorated.status
        if status is Status.SUCCESS:
            self.feedback_message = feedback(self.decorated)
            return Status.SUCCESS
        if self.context.now - self._start >= self.timeout_s:
            self.feedback_message = (f"not within {self.timeout_s:g} s: "
                                     f"{feedback(self.decorated)}")
            return Status.FAILURE
        self.feedback_message = f"waiting: {feedback(self.decorated)}"
        return Status.RUNNING


def wait_until(condition: Behaviour, timeout_s: float, name: str | None = None) -> WaitUntil:
    """:class:`WaitUntil` as a factory function."""
    return WaitUntil(condition, timeout_s, name)


class FailWith(py_trees.behaviour.Behaviour):
    """FAILURE with a fixed ``feedback_message``."""

    def __init__(self, message: str, name: str = "Fail") -> None:
        super().__init__(name)
        self.message = message

    def update(self) -> Status:
        """Fail."""
        self.feedback_message = self.message
        return Status.FAILURE


def say_and_fail(text: str, name: str | None = None) -> Behaviour:
    """Say ``text`` (a template), then fail with it as the feedback."""
    return py_trees.composites.Sequence(
        name or "Say and fail", memory=True,
        children=[Say(text), FailWith(text, name="Give up")])


def ask_again(find: Behaviour, question: str, attempts: int = 3,
              name: str | None = None) -> Behaviour:
    """Try ``find``; when it fails, say ``question`` and try again, ``attempts`` in all.

    ``Retry(Selector(find, say_and_fail(question)))``: every failed try asks the partner
    (``"I cannot see the {OBJECT}. Where is it?"``) before the next one.
    """
    selector = py_trees.composites.Selector(
        f"{find.name} or ask", memory=True, children=[find, say_and_fail(question, "Ask")])
    return RetryWithLimit(selector, attempts, name=name or f"Ask again x{attempts}")


def guarded_by_stop(task: Behaviour, name: str | None = None) -> Behaviour:
    """``Sequence(memory=False)[StopOnRequest, task]``: the guard is ticked before the task
    on every tick; once the partner says "stop" it fails and the task is preempted."""
    return py_trees.composites.Sequence(
        name or f"{task.name} (stoppable)", memory=False, children=[StopOnRequest(), task])
