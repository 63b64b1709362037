"""Place: put the held object at a pose, open the hand, check it stays, retreat.

:class:`PlaceSkill` takes a :class:`PlaceGoal` (where the object's centre should end, on a
table spot or in the basket) and, one period per :meth:`PlaceSkill.step`:

1. checks the hand holds something (finger curl stopped short of closed; else NOT_HELD);
2. **transport**: a :class:`~pps_bt.skills.reach.ReachSkill` to the pose ``above_m`` over
   the place, keeping the hand's orientation; the hand pose is the one that puts the
   object's centre (``T_hand_object`` from the grasp) on the goal. Fingers closing fully on
   the way mean the object dropped: SLIPPED;
3. **lower** on a slow straight line towards ``lower_extra_m`` (8 cm) below the place,
   until the object is felt to touch down (the hand lags its reference, the palm is
   pressed or the fingers move): the height of the object in the hand is known only
   roughly, and one let go in the air drops off the spot;
4. **open**: hold still ``settle_s``, loosen the grip (closure ramped from the grip's to
   ``release_closure`` over ``open_s``), back
   the hand off ``back_off_m`` against its palm's normal (away from the object), then open
   it fully;
5. **retreat** ``retreat_m`` straight up;
6. **verify**: no palm pressure and the fingers open (nothing left in the hand); when a
   ``perceived_position`` source is given (the OPC's object position from perception),
   the object must be within ``stable_tolerance_m`` of the goal, else NOT_STABLE.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.robot import Side
from pps_bt.skills.arm import ReactiveArm
from pps_bt.skills.hand_sense import HandFeel, HandSense
from pps_bt.skills.reach import ReachConfig, ReachGoal, ReachSkill, arms_by_side
from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    SkillBase,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)

__all__ = ["PlaceConfig", "PlaceGoal", "PlaceOutcome", "PlaceSkill"]


@dataclass(frozen=True)
class PlaceGoal:
    """Where to put the held object.

    Attributes:
        side: the hand that holds it.
        p_root_object: (3,) where the object's centre should end, root frame [m] (its
            resting height: the surface plus half its height, plus a few mm).
        T_hand_object: (4, 4) the object's pose in the hand frame
            (:attr:`GraspOutcome.T_hand_object`) [m]; None: the object's centre is taken
            to be 4 cm out of the palm.
        object_name: the object (for the OPC check and the reach), or None.
        closure: the grip's closure command (:attr:`GraspOutcome.closure`), or None: with
            it a dropped object is noticed against an empty hand's curl at that closure.
        above_m: height above the place the transport ends at [m].
        retreat_m: how far the open hand moves up after the release [m].
        time_limit_s: fail TIMEOUT after this long [s].
    """

    side: Side
    p_root_object: np.ndarray
    T_hand_object: np.ndarray | None = None
    object_name: str | None = None
    closure: float | None = None
    above_m: float = 0.06
    retreat_m: float = 0.10
    time_limit_s: float = 40.0

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise SkillGoalError(f"place side {self.side!r} unknown: use 'right' or 'left'")
        p = np.asarray(self.p_root_object, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise SkillGoalError(f"p_root_object must be a finite (3,) point [m], got {p}")
        object.__setattr__(self, "p_root_object", readonly(p))
        if self.T_hand_object is not None:
            T = np.asarray(self.T_hand_object, dtype=float)
            if T.shape != (4, 4) or not np.isfinite(T).all():
                raise SkillGoalError("T_hand_object must be a finite (4, 4) pose [m]")
            object.__setattr__(self, "T_hand_object", readonly(T))
        for name in ("above_m", "retreat_m", "time_limit_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise SkillGoalError(f"PlaceGoal.{name} must be finite and >= 0, got {v}")


@dataclass(frozen=True)
class PlaceOutcome:
    """How the place went (the :attr:`SkillResult.value`).

    Attributes:
        T_root_hand_release: (4, 4) hand pose when the hand opened [m], or None.
        perceived_error_m: perceived object position to the goal at the end [m]; nan when
            no perception was given.
        feel: the hand at the end.
    """

    T_root_hand_release: np.ndarray | None = field(repr=False)
    perceived_error_m: float
    feel: HandFeel


@dataclass(frozen=True)
class PlaceConfig:
    """Settings of :class:`PlaceSkill`.

    Attributes:
        lower_speed_m_s: peak speed of the lowering line [m/s].
        lower_extra_m: the lowering aims this far below the estimated place [m] and stops
            where the object is felt to touch down (the estimate of the object in the hand
            is off by a centimetre or more after the grip settles: an object let go above
            the table drops and rolls off the spot).
        landing_lag_m: hand lag behind the lowering reference that means touch-down [m].
        landing_pressure: palm pressure rise that means touch-down [0, 1].
        landing_curl: finger curl change that means touch-down [0, 1].
        lower_wait_s: how long the hand may rest at the lowering line's end for a
            touch-down before it opens anyway [s].
        held_curl: at the start, a curl under this with no palm pressure is an open hand
            (NOT_HELD); a wide object (the bottle from the side) stops the fingers at
            0.2-0.3 [0, 1].
        open_s: time to loosen the grip to ``release_closure`` [s].
        settle_s: the arm holds still this long after the touch-down before the grip
            loosens [s].
        release_closure: the closure the grip is loosened to before the hand backs off.
        back_off_m: how far the loosened hand backs off against its palm's normal [m],
            before it opens fully and retreats up.
        stable_tolerance_m: the perceived object must end this close to the goal [m].
        open_curl: curl below which the hand counts as open [0, 1].
        reach: the transport reach's settings.
        sense: the hand's sensing constants.
    """

    lower_speed_m_s: float = 0.05
    open_s: float = 1.0
    settle_s: float = 0.3
    release_closure: float = 0.3
    lower_extra_m: float = 0.08
    lower_wait_s: float = 0.5
    held_curl: float = 0.15
    landing_lag_m: float = 0.012
    landing_pressure: float = 0.3
    landing_curl: float = 0.1
    back_off_m: float = 0.05
    stable_tolerance_m: float = 0.03
    open_curl: float = 0.35
    reach: ReachConfig = field(default_factory=ReachConfig)
    sense: HandSense = field(default_factory=HandSense)


class PlaceSkill(SkillBase[PlaceOutcome]):
    """Put the held object down (see the module docstring).

    Args:
        arms: the arm, or ``side -> arm``.
        opc: obstacles for the transport (see :class:`ReachSkill`), or None.
        config: the skill's settings.
        perceived_position: ``object name -> (3,) position [m] or None`` from perception
            (e.g. the OPC's ``Object.position``), used to check the object stayed; None
            judges from touch and finger curl only.
    """

    name = "place"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any = None,
                 config: PlaceConfig | None = None,
                 perceived_position: Callable[[str], Iterable[float] | None] | None = None
                 ) -> None:
        super().__init__()
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else PlaceConfig()
        self.perceived_position = perceived_position
        self._reach = ReachSkill(self.arms, opc, self.config.reach)
        self._goal: PlaceGoal | None = None
        self._phase = "idle"

    @property
    def phase(self) -> str:
        """``check``, ``transport``, ``lower``, ``open``, ``back``, ``retreat`` or ``done``."""
        return self._phase

    def start(self, goal: PlaceGoal) -> None:
        """Begin placing."""
        self._check_goal(goal, PlaceGoal, self.arms)
        self._goal = goal
        self._arm = self.arms[goal.side]
        self._backend = self._arm.backend
        self._sense = dataclasses.replace(self.config.sense, side=goal.side)
        self._t_start = float(self._backend.time)
        self._status = SkillStatus.RUNNING
        self._result = None
        self._release: np.ndarray | None = None
        self._feel = HandFeel(0.0, 0.0)
        self._landing = ""
        self._enter("check")

    def cancel(self) -> None:
        """Hold the arm where it is (the hand keeps its closure) and end CANCELLED."""
        if self._status is not SkillStatus.RUNNING:
            return
        self._reach.cancel()
        self._arm.hold()
        self._finish(SkillStatus.CANCELLED, None, "cancelled")

    def _enter(self, phase: str) -> None:
        self._phase = phase
        self._t_phase = float(self._backend.time)

    def _hand_goal(self, lift_m: float) -> np.ndarray:
        goal = self._goal
        assert goal is not None
        T_hand = self._arm.hand_pose
        o = (goal.T_hand_object[:3, 3] if goal.T_hand_object is not None
             else np.array([0.0, 0.0, 0.04 if goal.side == "right" else -0.04]))
        T = T_hand.copy()
        T[:3, 3] = goal.p_root_object - T_hand[:3, :3] @ o + (0.0, 0.0, lift_m)
        return T

    def step(self, obs: Observation) -> SkillStatus:
        """One period of the place (never blocks)."""
        if self._status is not SkillStatus.RUNNING or self._goal is None:
            return self._status
        goal, arm, t = self._goal, self._arm, float(obs.time)
        self._feel = self._sense.feel(arm.hand_pose, self._backend.link_poses(), obs.skin)
        top = self._sense.empty_curl
        if goal.closure is not None:
            from pps_bt.skills.handover import empty_curl

            top = min(top, empty_curl(goal.closure) - 0.05)
        empty = self._feel.curl >= top
        if t - self._t_start > goal.time_limit_s:
            self._reach.cancel()
            arm.hold()
            return self._fail(FailureReason.TIMEOUT, f"not done after {goal.time_limit_s} s")
        if self._phase == "check":
            if empty or not (self._feel.curl >= self.config.held_curl
                             or self._feel.palm_pressure > 0.05):
                return self._fail(FailureReason.NOT_HELD, f"nothing in the {goal.side} hand "
                                  f"(finger curl {self._feel.curl:.2f})")
            arm.exempt_touch(("hand", "fingertips"))
            self._reach.start(ReachGoal(goal.side, self._hand_goal(goal.above_m),
                                        position_tolerance_m=0.015,
                                        orientation_tolerance_rad=0.3, time_limit_s=20.0,
                                        target_object=goal.object_name))
            self._enter("transport")
            return self._status
        # while lowering, fingers closing further are the object pushed in the grip as it
        # touches down (a landing, below), not a reason to stop with it in the air
        if self._phase == "transport" and empty:
            self._reach.cancel()
            arm.hold()
            return self._fail(FailureReason.SLIPPED, f"the object left the hand during the "
                              f"{self._phase} (curl {self._feel.curl:.2f})")
        if self._phase == "transport":
            st = self._reach.step(obs)
            if st is SkillStatus.RUNNING:
                return self._status
            r = self._reach.result
            assert r is not None
            if not r.ok:
                return self._fail(r.reason or FailureReason.STALLED, f"transport: {r.message}")
            arm.move_to(self._hand_goal(-self.config.lower_extra_m), self.config.lower_speed_m_s)
            self._feel0 = self._feel
            self._enter("lower")
            return self._status
        state = arm.state
        if self._phase == "lower":
            landed = state is not None and (self._landed(state.tracking_error_m) or empty)
            if state is not None and state.path_done and not landed:
                if t - self._t_phase < self._line_s() + self.config.lower_wait_s:
                    return self._status  # the hand settles onto the line's end
                self._landing = "the lowering ended without a touch-down"
                landed = True
            if landed:
                arm.hold()
                self._release = arm.hand_pose
                self._closure = 1.0
                self._enter("open")
            return self._status
        if self._phase == "open":  # loosen the grip, not a full opening: fingers that
            # straighten around an object standing on the table sweep it aside; first a
            # still moment, the arm holding where it touched down (no push left in it)
            k = max(0.0, t - self._t_phase - self.config.settle_s) / self.config.open_s
            c0 = goal.closure if goal.closure is not None else 1.0  # the grip's closure
            c = max(self.config.release_closure, c0 - k * (c0 - self.config.release_closure))
            self._backend.set_hand_closure(goal.side, c)
            if t - self._t_phase >= self.config.settle_s + self.config.open_s + 0.2:
                T = arm.hand_pose
                palm = T[:3, 2] if goal.side == "right" else -T[:3, 2]  # where the palm faces
                T[:3, 3] += -self.config.back_off_m * palm + (0.0, 0.0, 0.01)
                arm.move_to(T, 0.05)
                self._enter("back")
            return self._status
        if self._phase == "back":
            if state is not None and state.path_done:
                self._backend.set_hand_closure(goal.side, 0.0)
                up = arm.hand_pose
                up[2, 3] += goal.retreat_m
                arm.move_to(up, 0.1)
                self._enter("retreat")
            return self._status
        if self._phase == "retreat":
            if state is None or not state.path_done:
                return self._status
            arm.exempt_touch(())
            if self._feel.palm_pressure > 0.05 or self._feel.curl > self.config.open_curl:
                return self._fail(FailureReason.NOT_STABLE, f"the hand still feels the object "
                                  f"after opening (palm {self._feel.palm_pressure:.2f}, curl "
                                  f"{self._feel.curl:.2f})")
            err = self._perceived_error()
            if np.isfinite(err) and err > self.config.stable_tolerance_m:
                return self._fail(FailureReason.NOT_STABLE, f"the object is seen "
                                  f"{err * 1e3:.0f} mm from where it was put")
            return self._finish(SkillStatus.SUCCEEDED, None, "placed and released"
                                + (f"; seen {err * 1e3:.0f} mm from the goal"
                                   if np.isfinite(err) else "")
                                + (f" ({self._landing})" if self._landing else ""))
        return self._status

    def _landed(self, tracking_error_m: float) -> bool:
        """The object is felt to touch down: the hand lags its descending reference, the
        palm is pressed or the fingers move (the object pushed in the grip)."""
        cfg, f0, f = self.config, self._feel0, self._feel
        return (tracking_error_m > cfg.landing_lag_m
                or f.palm_pressure - f0.palm_pressure > cfg.landing_pressure
                or abs(f.curl - f0.curl) > cfg.landing_curl)

    def _line_s(self) -> float:
        return float(getattr(self._arm.target, "duration_s", 0.0))

    def _perceived_error(self) -> float:
        goal = self._goal
        if self.perceived_position is None or goal is None or goal.object_name is None:
            return float("nan")
        p = self.perceived_position(goal.object_name)
        if p is None:
            return float("nan")
        return float(np.linalg.norm(np.asarray(list(p), dtype=float) - goal.p_root_object))

    def _fail(self, reason: FailureReason, message: str) -> SkillStatus:
        return self._finish(SkillStatus.FAILED, reason, message)

    def _finish(self, status: SkillStatus, reason: FailureReason | None,
                message: str) -> SkillStatus:
        self._status = status
        self._phase = "done"
        self._result = SkillResult(status, reason, message, self._t_start,
                                   float(self._backend.time),
                                   PlaceOutcome(self._release, self._perceived_error(),
                                                self._feel))
        return status
