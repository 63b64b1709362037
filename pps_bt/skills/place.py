"""Place: put the held object at a pose, open the hand, check it stays, retreat.

:class:`PlaceSkill` takes a :class:`PlaceGoal` (where the object's centre should end, on a
table spot or in the basket) and, one period per :meth:`PlaceSkill.step`:

1. checks the hand holds something (finger curl stopped short of closed; else NOT_HELD);
2. **transport**: a :class:`~pps_bt.skills.reach.ReachSkill` to the pose ``above_m`` over
   the place, keeping the hand's orientation; the hand pose is the one that puts the
   object's centre (``T_hand_object`` from the grasp) on the goal. Fingers closing fully on
   the way mean the object dropped: SLIPPED;
   With a ``locate`` source and the object's model (:attr:`PlaceGoal.model`), the eyes
   then turn to the held object for ``look_s``, :func:`pps_bt.grasping.locate_in_hand`
   finds where it really is, and the hand moves across by what puts the seen centre
   over the place (``correction_m`` in the outcome): an object that slid or turned in the
   grip lands on the spot, not where the grip's pose said;
3. **lower** on a slow straight line towards ``lower_extra_m`` (8 cm) below the place,
   until the object is felt to touch down (the hand lags its reference, the palm is
   pressed or the fingers move): the height of the object in the hand is known only
   roughly, and one let go in the air drops off the spot. Into a container
   (``release_above_m`` set) the lowering ends with the object's centre that far above
   the place and the hand opens there;
4. **open**: hold still ``settle_s``, loosen the grip (closure ramped from the grip's to
   ``release_closure`` over ``open_s``), back
   the hand off ``back_off_m`` against its palm's normal (away from the object), then open
   it fully;
5. **retreat** ``retreat_m`` straight up;
6. **verify**: no palm pressure and the fingers open (nothing left in the hand); when a
   ``perceived_position`` source is given (the OPC's object position from perception),
   or a ``locate`` source and the model (the eyes turn to the place, the model is
   registered to what they see there), the object must be within ``stable_tolerance_m``
   (or the goal's ``tolerance_m``) of the goal, else NOT_STABLE.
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
from pps_bt.skills.grasp import Locate, locate_seen, look_at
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
        model: the object's fitted :class:`pps_bt.grasping.Superquadric` (its sizes and
            exponents; its pose is ``T_hand_object``'s), or None: with it and a
            ``locate`` source the object is seen before the lowering and after the
            release.
        release_above_m: into a container: open with the object's centre this far above
            ``p_root_object`` [m] instead of lowering to a touch-down; None: on a surface.
        tolerance_m: the seen object must end this close to ``p_root_object`` [m] (a
            container: its inner half size); None: :attr:`PlaceConfig.stable_tolerance_m`.
    """

    side: Side
    p_root_object: np.ndarray
    T_hand_object: np.ndarray | None = None
    object_name: str | None = None
    closure: float | None = None
    above_m: float = 0.06
    retreat_m: float = 0.10
    time_limit_s: float = 40.0
    model: Any = None
    release_above_m: float | None = None
    tolerance_m: float | None = None

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise SkillGoalError(f"place side {self.side!r} unknown: use 'right' or 'left'")
        for name in ("release_above_m", "tolerance_m"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise SkillGoalError(f"PlaceGoal.{name} must be None or finite and >= 0 "
                                     f"[m], got {v}")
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
        correction_m: how far the hand moved across after seeing the held object over
            the place [m] (0 when not seen).
    """

    T_root_hand_release: np.ndarray | None = field(repr=False)
    perceived_error_m: float
    feel: HandFeel
    correction_m: float = 0.0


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
        touch_gap_m: with the object seen in the hand, the lowering runs at
            ``lower_speed_m_s`` down to this far over the seen touch-down height [m], and
            on at ``touch_speed_m_s``, with touch-down at a lag of ``touch_lag_m``.
        touch_speed_m_s: peak speed of that last part [m/s].
        touch_extra_m: that last part aims this far below the seen touch-down height [m].
        touch_lag_m: the touch-down lag on that last part [m].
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
        look_s: with a ``locate`` source, how long the eyes turn to the object before it
            is located [s].
        max_correction_m: a seen correction longer than this is not trusted (the view
            caught something else) [m].
        max_seen_rms_m: nor is a view the model fits worse than this (RMS radial
            distance) [m].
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
    touch_gap_m: float = 0.015
    touch_speed_m_s: float = 0.03
    touch_extra_m: float = 0.06
    touch_lag_m: float = 0.006
    landing_pressure: float = 0.3
    landing_curl: float = 0.1
    back_off_m: float = 0.05
    stable_tolerance_m: float = 0.03
    open_curl: float = 0.35
    look_s: float = 0.5
    max_correction_m: float = 0.08
    max_seen_rms_m: float = 0.006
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
        locate: what the eyes see of the object (:data:`pps_bt.skills.grasp.Locate`), or
            None (see the module docstring).
    """

    name = "place"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any = None,
                 config: PlaceConfig | None = None,
                 perceived_position: Callable[[str], Iterable[float] | None] | None = None,
                 locate: Locate | None = None) -> None:
        super().__init__()
        self.locate = locate
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else PlaceConfig()
        self.perceived_position = perceived_position
        self._reach = ReachSkill(self.arms, opc, self.config.reach)
        self._goal: PlaceGoal | None = None
        self._phase = "idle"

    @property
    def phase(self) -> str:
        """``check``, ``transport``, ``look``, ``correct``, ``lower``, ``open``, ``back``,
        ``retreat``, ``verify`` or ``done``."""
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
        self._correction = 0.0
        self._slow = True
        self._seen_in_hand = False
        self._lag0 = 0.0
        self._seen_error = float("nan")
        self._T_hand_object = goal.T_hand_object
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
        o = (self._T_hand_object[:3, 3] if self._T_hand_object is not None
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
            if self._can_look():
                look_at(self._backend, self._predicted().center)
                self._enter("look")
                return self._status
            return self._start_lowering()
        if self._phase == "look":
            if empty:
                look_at(self._backend, None)
                arm.hold()
                return self._fail(FailureReason.SLIPPED, f"the object left the hand while "
                                  f"looking at it (curl {self._feel.curl:.2f})")
            if t - self._t_phase < self.config.look_s:
                return self._status
            self._look_and_correct()
            return self._status
        state = arm.state
        if self._phase == "correct":
            if state is not None and state.path_done:
                return self._start_lowering()
            return self._status
        if self._phase == "lower":
            if goal.release_above_m is not None:  # into a container: open in the air
                if state is None:
                    return self._status
                landed = state.path_done or self._landed(state.tracking_error_m) or empty
                if landed and not state.path_done:
                    self._landing = "touched down above the release height"
                if landed:
                    arm.hold()
                    self._release = arm.hand_pose
                    self._enter("open")
                return self._status
            landed = state is not None and (self._landed(state.tracking_error_m) or empty)
            if state is not None and state.path_done and not landed and not self._slow:
                # over the seen touch-down height: the last of the way slowly, a tilted
                # object pressed on turns over when let go
                self._slow = True
                self._arm.move_to(self._hand_goal(-self.config.touch_extra_m),
                                  self.config.touch_speed_m_s)
                self._feel0 = self._feel
                self._lag0 = state.tracking_error_m  # the grip's sag, not a touch-down
                self._t_phase = t
                return self._status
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
            if self._can_look():
                look_at(self._backend, goal.p_root_object)
                self._enter("verify")
                return self._status
            return self._verified()
        if self._phase == "verify":
            if t - self._t_phase < self.config.look_s:
                return self._status
            self._seen_error = self._seen_at_goal()
            look_at(self._backend, None)
            return self._verified()
        return self._status

    def _tolerance(self) -> float:
        goal = self._goal
        assert goal is not None
        return goal.tolerance_m if goal.tolerance_m is not None else \
            self.config.stable_tolerance_m

    def _verified(self) -> SkillStatus:
        err = self._perceived_error()
        if np.isfinite(err) and err > self._tolerance():
            return self._fail(FailureReason.NOT_STABLE, f"the object is seen "
                              f"{err * 1e3:.0f} mm from where it was put")
        if self._phase == "verify" and not np.isfinite(err):
            return self._fail(FailureReason.NOT_STABLE, "the object is not seen where it "
                              "was put")
        return self._finish(SkillStatus.SUCCEEDED, None, "placed and released"
                                + (f"; seen {err * 1e3:.0f} mm from the goal"
                                   if np.isfinite(err) else "")
                                + (f" ({self._landing})" if self._landing else ""))

    # -- seeing the object ---------------------------------------------------------------
    def _can_look(self) -> bool:
        goal = self._goal
        return (self.locate is not None and goal is not None and goal.model is not None
                and goal.object_name is not None and self._T_hand_object is not None)

    def _predicted(self) -> Any:
        """The object's model where the grip says it is now (root frame)."""
        from pps_bt.grasping import Superquadric

        goal = self._goal
        assert goal is not None and self._T_hand_object is not None
        return Superquadric.from_pose(goal.model.sizes, goal.model.exponents,
                                      self._arm.hand_pose @ self._T_hand_object)

    def _locate(self, guess: Any) -> Any:
        """The model registered to what the eyes see near ``guess``, or None."""
        goal = self._goal
        assert goal is not None and goal.object_name is not None and self.locate is not None
        return locate_seen(self.locate, goal.object_name, guess, self.config.max_seen_rms_m)

    def _look_and_correct(self) -> None:
        """Locate the held object over the place and move the hand across by what puts
        its centre over the goal; then lower."""
        goal = self._goal
        assert goal is not None
        est = self._locate(self._predicted())
        look_at(self._backend, None)
        if est is not None:
            T_hand = self._arm.hand_pose
            c = np.asarray(est.superquadric.center)
            d = np.asarray(goal.p_root_object) - c
            d[2] = 0.0
            if float(np.linalg.norm(d)) <= self.config.max_correction_m:
                self._T_hand_object = readonly(np.linalg.inv(T_hand)
                                               @ est.superquadric.T_root_sq)
                self._correction = float(np.linalg.norm(d))
                self._seen_in_hand = True
                if self._correction > 0.003:
                    self._arm.move_to(self._hand_goal(goal.above_m), 0.05)
                    self._enter("correct")
                    return
        self._start_lowering()

    def _start_lowering(self) -> SkillStatus:
        goal = self._goal
        assert goal is not None
        self._slow = not self._seen_in_hand  # unseen: all the way at one speed
        to = (goal.release_above_m if goal.release_above_m is not None
              else -self.config.lower_extra_m if self._slow else self.config.touch_gap_m)
        self._arm.move_to(self._hand_goal(to), self.config.lower_speed_m_s)
        self._feel0 = self._feel
        self._enter("lower")
        return self._status

    def _seen_at_goal(self) -> float:
        """Distance [m] of the object seen at the place to the goal; nan when unseen."""
        from pps_bt.grasping import Superquadric

        goal = self._goal
        assert goal is not None and self._T_hand_object is not None
        T = (self._release if self._release is not None else self._arm.hand_pose) \
            @ self._T_hand_object
        T[:3, 3] = goal.p_root_object
        est = self._locate(Superquadric.from_pose(goal.model.sizes, goal.model.exponents, T))
        if est is None:
            return float("nan")
        return float(np.linalg.norm(np.asarray(est.superquadric.center)[:2]
                                    - np.asarray(goal.p_root_object)[:2]))

    def _landed(self, tracking_error_m: float) -> bool:
        """The object is felt to touch down: the hand lags its descending reference, the
        palm is pressed or the fingers move (the object pushed in the grip)."""
        cfg, f0, f = self.config, self._feel0, self._feel
        if self._slow and self._seen_in_hand:
            lag, tracking_error_m = cfg.touch_lag_m, tracking_error_m - self._lag0
        else:
            lag = cfg.landing_lag_m
        return (tracking_error_m > lag
                or f.palm_pressure - f0.palm_pressure > cfg.landing_pressure
                or abs(f.curl - f0.curl) > cfg.landing_curl)

    def _line_s(self) -> float:
        return float(getattr(self._arm.target, "duration_s", 0.0))

    def _perceived_error(self) -> float:
        goal = self._goal
        if np.isfinite(self._seen_error):
            return self._seen_error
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
                                                self._feel, self._correction))
        return status
