"""Losing the object, noticed and recovered: the grip guard and what the trees do after.

A robot that carries something must notice when it no longer does. While the robot
holds the task's object (the transport, the offer, the wait for the partner's hand),
:class:`GripGuard` re-checks the grip on every tick with a :data:`GripCheck` the
assembly gives: the hand's own sense (finger curl and palm pressure,
:mod:`pps_bt.skills.hand_sense`) and perception seeing the object away from the palm.
On a lost grip it:

* fails its child (the running skill is cancelled, the arm held);
* clears the robot's belief in the OPC (the robot agent's ``holding`` and any
  ``robot holds object`` relation), so that perception stops keeping the object at the
  palm and sees where it fell;
* says so (``"I dropped the OCTOPUS."``) and records the loss in an :class:`ObjectLoss`.

The trees then recover through :class:`ObjectLoss`: a :class:`~pps_bt.behaviors.idioms.
RetryWithLimit` whose ``on_retry`` is :meth:`ObjectLoss.retry` runs the task's fetch
again (re-detect, re-plan, re-grasp) only when the failure was a loss, and
:class:`AfterLoss` lets the fallen object come to rest (and perception see it) before
the re-detection. :class:`InReachAfterLoss` ends the task cleanly when the object fell
where the robot cannot reach it. :class:`~pps_bt.behaviors.placement.PlacedIn` records a
loss too, when a placed object is seen to have landed outside its target.

Times are simulated seconds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import py_trees

from pps_bt.behaviors.base import ContextBehaviour, ContextDecorator, Status
from pps_bt.behaviors.conditions import HOLDING, find_object
from pps_bt.behaviors.context import GoalInputs, TaskContext
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.behaviors.idioms import feedback
from pps_bt.behaviors.params import fill, task_params
from pps_bt.knowledge import Agent, Object

__all__ = ["TAKEN", "AfterLoss", "GripCheck", "GripGuard", "InReachAfterLoss", "NotLost",
           "ObjectLoss", "TakenFromHand", "forget_holding", "is_seen"]

Behaviour = py_trees.behaviour.Behaviour

GripCheck = Callable[[GoalInputs], str | None]
"""The assembly's grip test: None while the robot's hand holds the task's object
(``inputs.params["object"]``), :data:`TAKEN` when the hand lost it to the partner's hand
(seen on it as it went), else what says it does not (one line, with the numbers:
``"the right hand feels nothing (finger curl 0.97)"``). Called once per tree tick; it
must not block."""

TAKEN = "taken by the partner"
"""What a :data:`GripCheck` returns for an object the partner pulled out of the hand."""


def is_seen(found: Object | None) -> bool:
    """Whether ``found`` was seen in the latest frame: a position and ``visibility``
    ``seen`` (an object without the property, ground truth, counts as seen)."""
    return (found is not None and found.position is not None
            and found.properties.get("visibility", "seen") == "seen")


def forget_holding(context: TaskContext, obj: str) -> None:
    """Clear the robot's belief that it holds ``obj`` (its agent's ``holding`` property
    and any ``robot holds obj`` relation)."""
    opc, robot = context.opc, context.robot_name
    found = find_object(opc, obj)
    name = found.name if found is not None else obj
    if robot in opc:
        agent = opc.get(robot)
        if isinstance(agent, Agent) and agent.properties.get(HOLDING) is not None:
            opc.set(robot, source="tree", **{HOLDING: None})
    for r in opc.relations(robot, "holds", name):
        opc.delete(r.name, source="tree")


class ObjectLoss:
    """The record the guards and placement checks of one tree share: whether the task's
    object left the robot's hand where it should not have, when, and why.

    Attributes:
        pending: a loss happened that the tree has not recovered from yet.
        count: losses so far in this task.
        at_s: sim time of the latest loss [s] (None before any).
        why: what showed it.
        seen_at: (3,) where the object was seen when it was lost, root frame [m], or
            None (a hand that felt it go does not know where it went).
        taken_s: when a guard heard :data:`TAKEN` [s] (the partner has it), or None.
    """

    def __init__(self) -> None:
        self.pending = False
        self.count = 0
        self.at_s: float | None = None
        self.why = ""
        self.seen_at: tuple[float, float, float] | None = None
        self.taken_s: float | None = None

    def record(self, time_s: float, why: str,
               seen_at: tuple[float, float, float] | None = None) -> None:
        """Note a loss at ``time_s`` [s] (the object seen at ``seen_at`` [m], if known)."""
        self.pending, self.at_s, self.why, self.seen_at = True, float(time_s), why, seen_at
        self.count += 1

    def retry(self) -> bool:
        """``on_retry`` of the task's retry: True (retry) only when the failure was a loss."""
        return self.pending

    def no_retry(self) -> bool:
        """``on_retry`` of the retries inside a task (another offer, another take): False
        once the object is lost (nothing to offer: the task's own retry fetches it)."""
        return not self.pending


class GripGuard(ContextDecorator):
    """Ticks its child while checking the grip; FAILURE on a lost grip (see the module
    docstring).

    The check runs after the child's tick; a loss while the child runs counts once it
    was seen on ``confirm_ticks`` ticks in a row (one bad reading is not a drop); a
    child that FAILED (a skill that felt the hand go empty) is checked once. A child that
    SUCCEEDED passes through (the partner took the object: that is no loss), and so does
    a check saying :data:`TAKEN`: SUCCESS, noted in :attr:`ObjectLoss.taken_s`.

    Args:
        child: what runs while the robot holds the object.
        check: the grip test.
        loss: the tree's loss record.
        say: what the robot says on a loss (a template), or None.
        confirm_ticks: consecutive lost readings that make a loss.
        while_running: check while the child runs; False: only once it failed (around
            a skill that opens the hand itself, a place: its own transport check
            decides, the guard tells a drop from another failure).
        name: the node's name.
    """

    def __init__(self, child: Behaviour, check: GripCheck, loss: ObjectLoss,
                 say: str | None = "I dropped the {OBJECT}.", confirm_ticks: int = 2,
                 while_running: bool = True, name: str | None = None) -> None:
        if confirm_ticks < 1:
            raise BehaviorConfigError(f"confirm_ticks = {confirm_ticks} must be >= 1")
        super().__init__(name or f"Grip guard ({child.name})", child)
        self.check, self.loss, self.say, self.confirm_ticks = check, loss, say, confirm_ticks
        self.while_running = while_running
        self._misses = 0

    def initialise(self) -> None:
        """No lost reading yet."""
        self._misses = 0

    def _why(self) -> str | None:
        context = self.context
        return self.check(GoalInputs(context, task_params(), context.now, None))

    def update(self) -> Status:
        """The child's status, or FAILURE once the grip is lost."""
        status = self.decorated.status
        if status is Status.SUCCESS or (status is Status.RUNNING and not self.while_running):
            self.feedback_message = feedback(self.decorated)
            return status
        why = self._why()
        if why == TAKEN:
            self.loss.taken_s = self.context.now
            self.feedback_message = "the partner took it out of the hand"
            return Status.SUCCESS
        if why is None:
            self._misses = 0
            self.feedback_message = (f"grip held; {feedback(self.decorated)}"
                                     if status is Status.RUNNING else feedback(self.decorated))
            return status
        self._misses += 1
        if status is Status.RUNNING and self._misses < self.confirm_ticks:
            self.feedback_message = f"grip in doubt: {why}"
            return status
        context = self.context
        obj = str(task_params().get("object", ""))
        forget_holding(context, obj)
        if self.say is not None:
            context.say(fill(self.say))
        self.loss.record(context.now, why)
        self.feedback_message = f"lost the grip: {why}"
        return Status.FAILURE


class AfterLoss(ContextBehaviour):
    """Before the task fetches its object again.

    SUCCESS at once when no loss is pending. After a loss: RUNNING until ``settle_s``
    past it (the object comes to rest), then the gaze goes where the object was seen
    when it was lost (:attr:`ObjectLoss.seen_at`) or else to ``look_at`` (where dropped
    things land: the robot's table), and RUNNING until perception sees the object there
    (its ``visibility`` ``seen``; an object without the property, ground truth, counts
    as seen) or ``find_s`` more passed; then SUCCESS, the loss handled. The
    re-detection that follows then reads a fresh position and point cloud, not the ones
    from before the grasp.

    Args:
        loss: the tree's loss record.
        settle_s: how long the object is left to come to rest [s].
        look_at: (3,) where to look for it, root frame [m], or None (no gaze command).
        find_s: how long to wait for a fresh sighting after the settling [s].
        obj: the object (template).
    """

    def __init__(self, loss: ObjectLoss, settle_s: float = 1.0,
                 look_at: tuple[float, float, float] | None = None, find_s: float = 2.0,
                 obj: str = "{object}", name: str = "Let it settle") -> None:
        if not (settle_s >= 0 and find_s >= 0):
            raise BehaviorConfigError(f"settle_s = {settle_s} and find_s = {find_s} must "
                                      f"be >= 0 [s]")
        super().__init__(name)
        self.loss, self.settle_s, self.look_at, self.find_s = loss, settle_s, look_at, find_s
        self.obj = obj
        self._looked = False

    def initialise(self) -> None:
        """No gaze sent yet."""
        self._looked = False

    def _seen(self) -> bool:
        return is_seen(find_object(self.context.opc, fill(self.obj)))

    def update(self) -> Status:
        """Wait out the settling time, look, wait for a fresh sighting."""
        loss, context = self.loss, self.context
        if not loss.pending or loss.at_s is None:
            self.feedback_message = "nothing lost"
            return Status.SUCCESS
        since = context.now - loss.at_s
        if since < self.settle_s - 1e-9:
            self.feedback_message = (f"lost ({loss.why}); looking again in "
                                     f"{self.settle_s - since:.1f} s")
            return Status.RUNNING
        if not self._looked:
            self._looked = True
            where = loss.seen_at or self.look_at
            if where is not None and context.gaze is not None:
                context.gaze.set_gaze(where)
        spotted = self._seen()
        if not spotted and since < self.settle_s + self.find_s - 1e-9:
            self.feedback_message = f"lost ({loss.why}); looking for it"
            return Status.RUNNING
        loss.pending = False
        self.feedback_message = (f"seen again after: {loss.why}" if spotted else
                                 f"not seen again {self.find_s:g} s after: {loss.why}")
        return Status.SUCCESS


class InReachAfterLoss(ContextBehaviour):
    """After a loss, SUCCESS only while the object lies in one of ``areas`` (the OPC
    object's ``area``: where the robot reaches); FAILURE ("the octopus fell out of reach:
    it is in area human", and ``say`` said) otherwise. SUCCESS when nothing was lost
    (where the object was to begin with is the task's business)."""

    def __init__(self, loss: ObjectLoss, areas: Sequence[str] = ("robot", "shared"),
                 obj: str = "{object}", say: str | None = "The {OBJECT} fell out of my reach.",
                 name: str = "Still in reach?") -> None:
        super().__init__(name)
        self.loss, self.areas, self.obj, self.say = loss, tuple(areas), obj, say

    def update(self) -> Status:
        """Compare the object's area with the reachable ones."""
        if self.loss.count == 0:
            self.feedback_message = "nothing lost"
            return Status.SUCCESS
        name = fill(self.obj)
        found = find_object(self.context.opc, name)
        if found is None:
            self.feedback_message = f"no {name} in the OPC"
            return Status.FAILURE
        if found.area not in self.areas:
            self.feedback_message = (f"the {name} fell out of reach: it is in area "
                                     f"{found.area}, the robot reaches {list(self.areas)}")
            if self.say is not None:
                self.context.say(fill(self.say))
            return Status.FAILURE
        self.feedback_message = f"the {name} lies in area {found.area}, in reach"
        return Status.SUCCESS


class NotLost(ContextBehaviour):
    """SUCCESS while no loss is pending; FAILURE with the loss's reason otherwise (guards a
    branch that needs the object in the hand, a put back)."""

    def __init__(self, loss: ObjectLoss, name: str = "Not lost?") -> None:
        super().__init__(name)
        self.loss = loss

    def update(self) -> Status:
        """Read the loss record."""
        if self.loss.pending:
            self.feedback_message = f"lost the object: {self.loss.why}"
            return Status.FAILURE
        self.feedback_message = "still in hand"
        return Status.SUCCESS


class TakenFromHand(ContextBehaviour):
    """SUCCESS once a grip guard heard that the partner took the object out of the hand
    (:attr:`ObjectLoss.taken_s`): the fallback of a release that found the hand empty."""

    def __init__(self, loss: ObjectLoss, name: str = "Taken already?") -> None:
        super().__init__(name)
        self.loss = loss

    def update(self) -> Status:
        """Read the loss record."""
        if self.loss.taken_s is None:
            self.feedback_message = "not taken from the hand"
            return Status.FAILURE
        self.feedback_message = f"the partner took it at {self.loss.taken_s:.1f} s"
        return Status.SUCCESS
