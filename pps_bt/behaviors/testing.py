"""Scripted stand-ins to build and test trees without the simulator.

* :class:`ScriptedSkill`: a skill that plays a list of outcomes, one per start (run for N
  periods, then succeed or fail with a reason), and can write its effect to the OPC;
* :class:`ScriptedBackend`: a :class:`~pps_bt.robot.RobotBackend` with a clock, a few
  joints that follow their references, and a log of every command;
* :class:`ScriptedSpeech`: a speech channel that plays the partner's timed lines.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.robot.backend import CameraFrame
from pps_bt.skills.skill import FailureReason, Observation, SkillResult, SkillStatus

__all__ = ["Line", "Outcome", "ScriptedBackend", "ScriptedSkill", "ScriptedSpeech"]


@dataclass(frozen=True)
class Outcome:
    """What one run of a :class:`ScriptedSkill` does.

    Attributes:
        periods: control periods it runs before it ends (>= 1).
        reason: None: it succeeds; a reason: it fails with it.
        effect: called with the goal when it succeeds (writes the OPC: ``icub holds duck``).
    """

    periods: int = 1
    reason: FailureReason | None = None
    effect: Callable[[Any], None] | None = None


class ScriptedSkill:
    """A :class:`~pps_bt.skills.skill.Skill` playing :class:`Outcome`\\ s, one per start.

    After the last outcome it repeats the last one. Records every goal, step and cancel.

    Args:
        name: the skill's name.
        outcomes: one per start.
        clock: the time its results carry [s] (default: the observations' time).
    """

    def __init__(self, name: str, outcomes: Sequence[Outcome] = (Outcome(),),
                 clock: Callable[[], float] | None = None) -> None:
        if not outcomes:
            raise BehaviorConfigError("a ScriptedSkill needs at least one Outcome")
        self._name = name
        self.outcomes = list(outcomes)
        self.clock = clock
        self.goals: list[Any] = []
        self.steps = 0
        self.cancels = 0
        self.step_times: list[float] = []
        self._status = SkillStatus.IDLE
        self._result: SkillResult[Any] | None = None
        self._left = 0
        self._current = self.outcomes[0]
        self._started = 0.0

    @property
    def name(self) -> str:
        """The skill's name."""
        return self._name

    @property
    def status(self) -> SkillStatus:
        """The status after the last call."""
        return self._status

    @property
    def result(self) -> SkillResult[Any] | None:
        """The result once done."""
        return self._result

    @property
    def starts(self) -> int:
        """How often it was started."""
        return len(self.goals)

    def start(self, goal: Any) -> None:
        """Take the next outcome."""
        self._current = self.outcomes[min(len(self.goals), len(self.outcomes) - 1)]
        self.goals.append(goal)
        self._left = max(1, self._current.periods)
        self._status, self._result = SkillStatus.RUNNING, None
        self._started = self.clock() if self.clock is not None else 0.0

    def step(self, obs: Observation) -> SkillStatus:
        """One period; ends after the outcome's periods."""
        if self._status is not SkillStatus.RUNNING:
            return self._status
        self.steps += 1
        self.step_times.append(obs.time)
        self._left -= 1
        if self._left <= 0:
            outcome, now = self._current, obs.time
            if outcome.reason is None:
                if outcome.effect is not None:
                    outcome.effect(self.goals[-1])
                self._status = SkillStatus.SUCCEEDED
                self._result = SkillResult(SkillStatus.SUCCEEDED, None, "done", self._started, now)
            else:
                self._status = SkillStatus.FAILED
                self._result = SkillResult(SkillStatus.FAILED, outcome.reason,
                                           f"scripted {outcome.reason.value}", self._started, now)
        return self._status

    def cancel(self) -> None:
        """Stop; a finished skill stays as it ended."""
        if self._status is SkillStatus.RUNNING:
            self.cancels += 1
            self._status = SkillStatus.CANCELLED
            self._result = SkillResult(SkillStatus.CANCELLED, None, "cancelled", self._started,
                                       self._started)


@dataclass
class ScriptedBackend:
    """A minimal :class:`~pps_bt.robot.RobotBackend`: a clock and joints that jump to their
    references at each :meth:`step` (no cameras, no skin).

    Attributes:
        control_dt: control period [s].
        time: the clock [s].
        q: joint positions [rad].
        refs_log: ``(time_s, references)`` of every ``set_joint_references``.
        gaze_log: ``(time_s, p_root or None)`` of every ``set_gaze``.
        before_step: called at the start of every :meth:`step` (a scripted world: move the
            partner in the OPC, ...) with the backend.
    """

    control_dt: float = 0.02
    time: float = 0.0
    q: dict[str, float] = field(default_factory=lambda: {
        "torso_pitch": 0.0, "neck_pitch": 0.0, "r_shoulder_pitch": -0.5, "r_elbow": 0.8})
    refs_log: list[tuple[float, dict[str, float]]] = field(default_factory=list)
    gaze_log: list[tuple[float, tuple[float, ...] | None]] = field(default_factory=list)
    hand_log: list[tuple[float, str, float]] = field(default_factory=list)
    before_step: Callable[[ScriptedBackend], None] | None = None
    steps: int = 0
    _refs: dict[str, float] = field(default_factory=dict)
    _periods: int = 0

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints, in a fixed order."""
        return tuple(self.q)

    def _names(self, names: Iterable[str] | None) -> list[str]:
        wanted = list(self.q) if names is None else list(names)
        unknown = [n for n in wanted if n not in self.q]
        if unknown:
            raise BehaviorConfigError(f"unknown joints {unknown}; joints: {list(self.q)}")
        return wanted

    def joint_positions(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Positions [rad]."""
        return {n: self.q[n] for n in self._names(names)}

    def joint_velocities(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Zero velocities [rad/s]."""
        return {n: 0.0 for n in self._names(names)}

    def link_poses(self) -> dict[str, np.ndarray]:
        """No links."""
        return {}

    def hand_pose(self, side: str) -> np.ndarray:
        """The identity pose."""
        return np.eye(4)

    @property
    def camera_names(self) -> tuple[str, ...]:
        """No cameras."""
        return ()

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        """No cameras: raises."""
        raise BehaviorConfigError(f"ScriptedBackend has no camera {name!r}")

    def skin_pressures(self) -> dict[str, float]:
        """No skin."""
        return {}

    def set_joint_references(self, refs: Mapping[str, float]) -> None:
        """Log the references; :meth:`step` applies them."""
        self._names(refs)
        self.refs_log.append((self.time, dict(refs)))
        self._refs.update(refs)

    def set_hand_closure(self, side: str, closure: float) -> None:
        """Log it."""
        self.hand_log.append((self.time, side, closure))

    def set_gaze(self, p_root: Sequence[float] | np.ndarray | None) -> None:
        """Log the fixation point."""
        self.gaze_log.append((self.time, None if p_root is None else tuple(map(float, p_root))))

    def step(self) -> int:
        """One control period: apply the references, advance the clock."""
        if self.before_step is not None:
            self.before_step(self)
        self.q.update(self._refs)
        self._periods += 1
        self.steps += 1
        self.time = round(self._periods * self.control_dt, 9)
        return self.steps


@dataclass(frozen=True)
class Line:
    """A partner's line: what and when [s]."""

    text: str
    time_s: float


class ScriptedSpeech:
    """A speech channel that plays the partner's timed :class:`Line`\\ s.

    Attributes:
        said: ``(time_s, text)`` of the robot's lines.
    """

    def __init__(self, lines: Sequence[Line] = ()) -> None:
        self.lines = sorted(lines, key=lambda line: line.time_s)
        self.said: list[tuple[float, str]] = []
        self._next = 0

    def say(self, text: str, time_s: float) -> None:
        """Record a robot line."""
        self.said.append((time_s, text))

    def hear(self, time_s: float) -> list[Line]:
        """The lines said up to ``time_s`` and not yet returned."""
        out = []
        while self._next < len(self.lines) and self.lines[self._next].time_s <= time_s + 1e-9:
            out.append(self.lines[self._next])
            self._next += 1
        return out
