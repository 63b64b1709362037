"""What every skill is: a multi-period action with a goal, a status per period and a result.

A skill (DESIGN.md §5; SkiROS2's skill/primitive split) is a plain object that a behaviour
tree, a test or a script drives the same way::

    skill.start(goal)                    # validate the goal, plan what can be planned now
    while skill.step(obs) is SkillStatus.RUNNING:
        ...                              # one control period later
    result = skill.result                # SUCCEEDED or FAILED, with the reason

Rules every skill keeps:

* ``start`` raises only on a malformed goal (:class:`SkillGoalError`, a programming or
  configuration error); a goal that turns out impossible (out of reach, nothing to grasp)
  is a FAILED result with a :class:`FailureReason`, reported by the next ``step``.
* ``step`` never blocks: long work (planning) runs in a worker and is polled. It returns
  in well under one control period.
* ``step`` never raises on what the world does (a person in the way, a dropped object, a
  lost track): those end the skill FAILED with the reason, and the arm left safe.
* ``cancel`` stops the motion within one control period (the arm holds where it is) and
  ends the skill as CANCELLED; cancelling a finished skill does nothing.
* Skills command the robot only through the reactive controller and the backend's hand
  and gaze commands, so the PPS and touch bound every motion they make.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar, runtime_checkable

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = [
    "FailureReason",
    "Observation",
    "Skill",
    "SkillBase",
    "SkillError",
    "SkillGoalError",
    "SkillResult",
    "SkillStatus",
]


class SkillError(PPSBTError):
    """Root of the errors :mod:`pps_bt.skills` raises."""


class SkillGoalError(SkillError, ConfigurationError):
    """A goal a skill cannot even start on: wrong type, NaN, an unknown side or object.
    The message names the bad field and what is accepted."""


class SkillStatus(enum.Enum):
    """Where a skill stands after a period."""

    IDLE = "idle"
    """Not started (or reset)."""
    RUNNING = "running"
    """Working; step it again next period."""
    SUCCEEDED = "succeeded"
    """Done; :attr:`Skill.result` says what was achieved."""
    FAILED = "failed"
    """Given up; :attr:`SkillResult.reason` says why."""
    CANCELLED = "cancelled"
    """Stopped by :meth:`Skill.cancel`."""

    @property
    def done(self) -> bool:
        """True for SUCCEEDED, FAILED and CANCELLED."""
        return self in (SkillStatus.SUCCEEDED, SkillStatus.FAILED, SkillStatus.CANCELLED)


class FailureReason(enum.Enum):
    """Why a skill failed: what a tree branches on to recover."""

    UNREACHABLE = "unreachable"
    """The goal pose is out of the arm's reach (no IK within tolerance)."""
    NO_PLAN = "no_plan"
    """The planner found no collision-free path in its time budget."""
    STALLED = "stalled"
    """Tracking stopped progressing (blocked by the PPS, a contact or a joint limit) and
    re-planning did not help."""
    TIMEOUT = "timeout"
    """The skill ran past its time limit."""
    COLLIDED = "collided"
    """Touch on the arm or hand where none was expected (an obstacle, the table)."""
    NO_GRASP = "no_grasp"
    """No feasible grasp pose on the object (clear of the table and other objects)."""
    MISSED = "missed"
    """The hand closed on nothing."""
    SLIPPED = "slipped"
    """The object was in the hand and left it (during the lift, the hold or transport)."""
    NOT_HELD = "not_held"
    """An object the skill needed in the hand is not there."""
    NOT_TAKEN = "not_taken"
    """The partner did not take the offered object in time."""
    NOT_STABLE = "not_stable"
    """A placed object did not stay where it was put."""
    PARTNER_AWAY = "partner_away"
    """The partner (or the hand the skill works with) is not where the skill needs it."""
    LOST_TRACK = "lost_track"
    """What the skill follows (an object, a body part) is no longer perceived."""
    BAD_INPUT = "bad_input"
    """The data the skill was given (a point cloud, a pose) cannot be used."""


@dataclass(frozen=True)
class Observation:
    """What the robot measures in one control period, as a skill reads it.

    Attributes:
        time: backend clock [s].
        q: joint positions ``name -> [rad]`` (every joint of the backend).
        dq: joint velocities ``name -> [rad/s]``.
        skin: taxel pressures ``taxel -> [0, 1]``.
    """

    time: float
    q: Mapping[str, float]
    dq: Mapping[str, float] = field(default_factory=dict)
    skin: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def from_backend(cls, backend: Any) -> Observation:
        """Read one observation from a :class:`pps_bt.robot.RobotBackend`."""
        return cls(
            time=float(backend.time),
            q=backend.joint_positions(),
            dq=backend.joint_velocities(),
            skin=backend.skin_pressures(),
        )


R = TypeVar("R")
G = TypeVar("G", contravariant=True)


@dataclass(frozen=True)
class SkillResult(Generic[R]):
    """How a skill ended.

    Attributes:
        status: SUCCEEDED, FAILED or CANCELLED.
        reason: why it failed (None unless FAILED).
        message: one line for people and logs, naming the numbers behind the verdict.
        started_s: backend time the skill started [s].
        ended_s: backend time it ended [s].
        value: what the skill achieved (a grasp verdict, the reached pose, ...), typed per
            skill; None when there is nothing to report.
    """

    status: SkillStatus
    reason: FailureReason | None = None
    message: str = ""
    started_s: float = 0.0
    ended_s: float = 0.0
    value: R | None = None

    def __post_init__(self) -> None:
        if not self.status.done:
            raise SkillError(f"a result needs a final status, got {self.status.value}")
        if (self.status is SkillStatus.FAILED) != (self.reason is not None):
            raise SkillError("a FAILED result needs a reason, and only a FAILED one has one")

    @property
    def duration_s(self) -> float:
        """How long the skill ran [s]."""
        return self.ended_s - self.started_s

    @property
    def ok(self) -> bool:
        """True when the skill SUCCEEDED."""
        return self.status is SkillStatus.SUCCEEDED


@runtime_checkable
class Skill(Protocol[G]):
    """A multi-period action (see the module docstring for the rules)."""

    @property
    def name(self) -> str:
        """A short name for logs and trees (``"reach"``, ``"grasp"``)."""
        ...

    @property
    def status(self) -> SkillStatus:
        """The status after the last call."""
        ...

    @property
    def result(self) -> SkillResult[Any] | None:
        """The result once :attr:`status` is done, else None."""
        ...

    def start(self, goal: G) -> None:
        """Begin working towards ``goal`` (replaces a goal in progress)."""
        ...

    def step(self, obs: Observation) -> SkillStatus:
        """One control period of work; never blocks, never raises on world events."""
        ...

    def cancel(self) -> None:
        """Stop within one control period; the arm holds where it is."""
        ...


class SkillBase(Generic[R]):
    """The state a skill keeps and shows: its status and its result.

    A concrete skill calls ``super().__init__()``, sets ``self._status`` and
    ``self._result`` as it works (the result only once done), and implements ``start``,
    ``step`` and ``cancel`` of :class:`Skill`.
    """

    name: str = "skill"

    def __init__(self) -> None:
        self._status = SkillStatus.IDLE
        self._result: SkillResult[R] | None = None

    @property
    def status(self) -> SkillStatus:
        """The status after the last call."""
        return self._status

    @property
    def result(self) -> SkillResult[R] | None:
        """The result once :attr:`status` is done, else None."""
        return self._result

    def _check_goal(self, goal: object, goal_type: type, arms: Mapping[str, object] | None = None
                    ) -> None:
        """Refuse a goal of the wrong type, or one naming a side without an arm.

        Raises:
            SkillGoalError: the message names the skill, what it got and what it has.
        """
        if not isinstance(goal, goal_type):
            raise SkillGoalError(f"{type(self).__name__} needs a {goal_type.__name__}, "
                                 f"got {type(goal).__name__}")
        side = getattr(goal, "side", None)
        if arms is not None and side is not None and side not in arms:
            raise SkillGoalError(f"no {side} arm given; arms: {sorted(arms)}")
