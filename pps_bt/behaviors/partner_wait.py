"""WaitForPartner: wait (and say so) until the partner's hand is within reach."""

from __future__ import annotations

from pps_bt.behaviors.base import Status
from pps_bt.behaviors.conditions import PartnerHandInReach, Reach
from pps_bt.behaviors.params import fill

__all__ = ["WaitForPartner"]


class WaitForPartner(PartnerHandInReach):
    """RUNNING until a partner hand is in reach (SUCCESS); FAILURE after ``timeout_s``.

    The first tick the hand is not in reach, the robot says ``say`` (a template) once per
    start, so the partner knows the robot waits for them.

    Args:
        timeout_s: how long to wait [s] of simulated time.
        say: the line said while waiting (None: silent).
        hand, obj, reach: as :class:`~pps_bt.behaviors.conditions.PartnerHandInReach`.
    """

    def __init__(self, timeout_s: float = 10.0,
                 say: str | None = "I am waiting for you. Please come a little closer.",
                 hand: str | None = None, obj: str | None = None, reach: Reach | None = None,
                 name: str = "Wait for partner") -> None:
        super().__init__(hand, obj, reach, name)
        self.timeout_s, self.say = timeout_s, say
        self._start, self._said = 0.0, False

    def initialise(self) -> None:
        """Start the timeout."""
        self._start, self._said = self.context.now, False

    def update(self) -> Status:
        """Check the hand; say so once while waiting; give up after the timeout."""
        if super().update() is Status.SUCCESS:
            return Status.SUCCESS
        waited = self.context.now - self._start
        if waited >= self.timeout_s:
            self.feedback_message = (f"partner not within reach after {self.timeout_s:g} s "
                                     f"({self.feedback_message})")
            return Status.FAILURE
        if self.say is not None and not self._said:
            self.context.say(fill(self.say))
            self._said = True
        return Status.RUNNING
