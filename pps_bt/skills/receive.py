"""Take: the object from the partner's hand into the robot's, never pulling against them.

Human → robot (thesis §4.3.1, the *Receive* sub-task). The tree runs it inside its PPS
context (the partner's holding hand and the object contactable, Eq. 4.2, written into the
OPC by the tree). :class:`TakeSkill` (:class:`TakeGoal`), one control period per step,
reads the object's position from the OPC every period (it moves with the partner's hand)
and moves the arm only through its :class:`~pps_bt.skills.arm.ReactiveArm`:

1. **pre-grasp**: once the object is within reach (see below; the arm holds until then),
   a :class:`~pps_bt.skills.reach.ReachSkill` to ``approach_m`` (7 cm) beside the
   object, on the side the palm faces it from (a pose out of the arm's workspace is tried
   again once the object has moved; PARTNER_AWAY after ``away_s``). The grasp is the
   side grasp of :mod:`pps_bt.demo`: the hand keeps its orientation (at rest the palm faces inwards,
   fingers forward), the palm comes onto the object's flank, away from the partner's
   fingers holding it from below or behind, and the fingers wrap its middle. The reach
   starts again when the object moves more than ``retarget_m``;
2. **approach**: a slow straight line onto the grasp pose (re-aimed when the object moves;
   palm and fingertip touch expected), until the hand is within ``align_m`` of the grasp
   pose for the object where it is now, or the palm presses on it (``palm_touch``: the
   eyes see a held object only in part, the partner's and the robot's hands hiding the
   rest, so its seen centre may lie a few centimetres off and its grasp pose inside the
   real object, where the palm stops on its flank); held off further than that
   ``align_wait_s`` after the line ended (the PPS keeping the fingers from the partner's
   head, say), it fails STALLED rather than pinching the object with its fingertips;
3. **close**: the closure ramps up until the fingers stop curling (or the palm saturates),
   then ``squeeze`` more, with the constants of :class:`~pps_bt.skills.grasp.GraspConfig`:
   the force is bounded by how far the command leads the stopped fingers. Fingers curling
   to what an empty hand reaches at that closure (:func:`~pps_bt.skills.handover.grips`):
   MISSED;
4. **hold**: the arm holds still while the partner still holds the object (the OPC's
   ``holder`` property or ``holds`` relation); the fingers must keep feeling it (curl
   stopped short of empty), else MISSED. Once the OPC no longer says the partner holds it
   and the grip has lasted ``confirm_s``, the robot carries it off. A partner that does
   not let go within ``let_go_s`` ends the take TIMEOUT: the hand opens (the partner
   still has the object) and the arm backs off;
5. **carry**: a reach to the carry pose (by default the hand pose at the start). If the
   OPC says the partner holds the object again and the hand has moved more than
   ``pull_limit_m`` from where it gripped, the arm stops and goes back to *hold*: it never
   pulls the object out of a holding hand. Fingers closing empty on the way: SLIPPED.
   Reached: SUCCEEDED, the object in the hand.

Before the grip, an object not seen for ``lost_s`` fails LOST_TRACK, an object further
than the handover region's ``take_margin_m`` outside the arm's ball for ``away_s`` fails
PARTNER_AWAY, and ``goal.time_limit_s`` TIMEOUT; these open the hand and back the arm off
to where it started (PPS and touch still bound it). The verdict comes from the robot's own
finger curl and palm skin (:class:`~pps_bt.skills.hand_sense.HandSense`); the simulator's
ground truth checks it in tests.

Frames and units: the robot root frame (x backwards, y to the robot's right, z up) [m];
hand poses are the ``{r,l}_hand_dh_frame`` (4, 4); times the backend's clock [s].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.robot import Side
from pps_bt.skills.arm import ReactiveArm
from pps_bt.skills.cartesian_line import check_pose
from pps_bt.skills.grasp import GraspConfig
from pps_bt.skills.hand_sense import HandFeel, HandSense
from pps_bt.skills.handover import HandoverRegion, grips, holds, object_position
from pps_bt.skills.reach import ReachConfig, ReachGoal, ReachSkill, arms_by_side
from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    SkillBase,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)

__all__ = ["TakeConfig", "TakeGoal", "TakeOutcome", "TakeSkill"]

_GRIP_PARTS = ("hand", "fingertips")


@dataclass(frozen=True)
class TakeGoal:
    """What to take from whom.

    Attributes:
        object_name: the OPC object in the partner's hand (not a PPS stimulus of this
            arm, not an obstacle of its reach).
        partner: the OPC agent holding it.
        side: the robot hand to take it with; None: the arm whose handover ball is
            nearest the object when it is first seen.
        width_m: the object's extent across the palm [m]; None: the smallest of its OPC
            ``dimensions`` (6 cm when unknown).
        R_root_hand: (3, 3) the hand orientation of the grasp; None: the hand's
            orientation at the start (the side grasp from the rest posture).
        T_root_carry: (4, 4) where the hand brings the object [m]; None: the hand pose
            at the start.
        time_limit_s: fail TIMEOUT after this long [s].
    """

    object_name: str
    partner: str = "partner"
    side: Side | None = None
    width_m: float | None = None
    R_root_hand: np.ndarray | None = None
    T_root_carry: np.ndarray | None = None
    time_limit_s: float = 30.0

    def __post_init__(self) -> None:
        if not isinstance(self.object_name, str) or not self.object_name:
            raise SkillGoalError("TakeGoal.object_name must be a non-empty string")
        if self.side is not None and self.side not in ("right", "left"):
            raise SkillGoalError(f"take side {self.side!r} unknown: use 'right', 'left' or "
                                 "None")
        if self.width_m is not None and not (np.isfinite(self.width_m)
                                             and 0 < self.width_m < 0.12):
            raise SkillGoalError(f"TakeGoal.width_m must lie in (0, 0.12) m, got {self.width_m}")
        if self.R_root_hand is not None:
            R = np.asarray(self.R_root_hand, dtype=float)
            if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
                raise SkillGoalError("TakeGoal.R_root_hand must be a (3, 3) rotation matrix")
            object.__setattr__(self, "R_root_hand", readonly(R))
        if self.T_root_carry is not None:
            object.__setattr__(self, "T_root_carry",
                               readonly(check_pose(self.T_root_carry, "T_root_carry")))
        if not (np.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise SkillGoalError(f"TakeGoal.time_limit_s must be finite and > 0, "
                                 f"got {self.time_limit_s}")


@dataclass(frozen=True)
class TakeOutcome:
    """How the take went (the :attr:`SkillResult.value`).

    Attributes:
        verdict: ``"held"``, ``"missed"``, ``"slipped"`` or ``"none"`` (no grip made).
        side: the hand used (None if none was chosen).
        closure: the hand closure command at the end, [0, 1].
        curl: the finger curl at the end, [0, 1].
        T_hand_object: (4, 4) the object in the hand frame at the grip [m] (where the
            grasp pose puts it, the hand's orientation), what the offer and place skills
            need; or None.
        retargets: motions started towards the moving object.
        pull_stops: times the carry stopped because the partner still held the object.
        approach_error_m: the hand to the grasp pose when the approach ended [m] (nan
            if it did not get there).
    """

    verdict: str
    side: Side | None
    closure: float
    curl: float
    T_hand_object: np.ndarray | None = field(default=None, repr=False)
    retargets: int = 0
    pull_stops: int = 0
    approach_error_m: float = float("nan")


@dataclass(frozen=True)
class TakeConfig:
    """Settings of :class:`TakeSkill`.

    Attributes:
        region: where the robot's hands meet the partner's.
        approach_m: the pre-grasp pose lies this far back from the grasp pose, against
            the palm's normal [m].
        palm_gap_m: the palm stops this far from the object's flank [m].
        finger_offset_m: the hand frame sits this far back along the fingers from the
            object's centre, so that the fingers wrap its middle [m] (the demo's grasp).
        retarget_m: the object moving this far re-aims the motion [m].
        align_m: the hand this close to the grasp pose for the object where it is now is
            aligned: close [m].
        align_wait_s: a hand still not aligned this long after the approach line ended
            has been held off (by the PPS, by the partner's fingers): STALLED [s] (the
            palm's touch on an object seen off its real place builds up over 1-2 s).
        palm_touch: palm pressure [0, 1] above which the palm lies on the object: close.
        approach_speed_m_s: peak speed of the approach line [m/s].
        lost_s: the object unseen this long before the grip: LOST_TRACK [s] (the
            robot's own hand, coming onto it, hides it for up to a second at a time).
        away_s: the object out of reach this long before the grip: PARTNER_AWAY [s] (a
            partner bringing it from the lap takes about 2 s).
        confirm_s: the grip must last this long before the carry [s].
        let_go_s: how long the robot waits, gripping, for the partner to let go [s].
        pull_limit_m: how far the hand may move from the grip while the partner still
            holds the object [m].
        back_speed_m_s: peak speed of the back-off after a failure [m/s].
        grip: the closing constants (``close_rate_per_s``, ``stop_curl_rate_per_s``,
            ``squeeze``, ``palm_saturation``), shared with the grasp skill.
        reach: the settings of the pre-grasp and carry reaches.
        sense: the hand's sensing constants.
    """

    region: HandoverRegion = field(default_factory=HandoverRegion)
    approach_m: float = 0.07
    palm_gap_m: float = 0.004
    finger_offset_m: float = 0.015
    retarget_m: float = 0.02
    align_m: float = 0.015
    align_wait_s: float = 2.5
    palm_touch: float = 0.1
    approach_speed_m_s: float = 0.05
    lost_s: float = 1.5
    away_s: float = 3.0
    confirm_s: float = 0.5
    let_go_s: float = 4.0
    pull_limit_m: float = 0.02
    back_speed_m_s: float = 0.1
    grip: GraspConfig = field(default_factory=GraspConfig)
    reach: ReachConfig = field(default_factory=ReachConfig)
    sense: HandSense = field(default_factory=HandSense)


class TakeSkill(SkillBase[TakeOutcome]):
    """Take an object from the partner's hand (see the module docstring).

    Args:
        arms: the arm, or ``side -> arm``.
        opc: where the object (position, dimensions, holder) comes from every period, and
            the reaches' obstacles.
        config: the skill's settings.
    """

    name = "take"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any,
                 config: TakeConfig | None = None) -> None:
        super().__init__()
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else TakeConfig()
        self._reach = ReachSkill(self.arms, opc, self.config.reach)
        self._goal: TakeGoal | None = None
        self._phase = "idle"
        self._side: Side | None = None

    @property
    def phase(self) -> str:
        """``pregrasp``, ``approach``, ``close``, ``squeeze``, ``hold``, ``carry`` or
        ``done``."""
        return self._phase

    @property
    def side(self) -> Side | None:
        """The hand in use (None before the object was first seen)."""
        return self._side

    def start(self, goal: TakeGoal) -> None:
        """Begin a take (replaces one in progress)."""
        self._check_goal(goal, TakeGoal, self.arms)
        self._reach.cancel()
        self._goal = goal
        self._backend = next(iter(self.arms.values())).backend
        self._t_start = float(self._backend.time)
        self._status = SkillStatus.RUNNING
        self._result = None
        self._side = goal.side
        self._T_start: dict[str, np.ndarray] = {s: a.hand_pose for s, a in self.arms.items()}
        self._feel = HandFeel(0.0, 0.0)
        self._closure = 0.0
        self._verdict = "none"
        self._seen_s = self._t_start
        self._near_s = self._t_start
        self._near = False
        self._unreachable_s: float | None = None
        self._p_obj: np.ndarray | None = None
        self._p_aim: np.ndarray | None = None
        self._T_hand_object: np.ndarray | None = None
        self._retargets = 0
        self._pull_stops = 0
        self._approach_error = float("nan")
        self._enter("pregrasp")

    def cancel(self) -> None:
        """Hold the arm where it is (the hand keeps its closure) and end CANCELLED."""
        if self._status is not SkillStatus.RUNNING:
            return
        self._reach.cancel()
        if self._side is not None:
            self.arms[self._side].hold()
        self._finish(SkillStatus.CANCELLED, None, "cancelled")

    def _enter(self, phase: str) -> None:
        self._phase = phase
        self._t_phase = float(self._backend.time)

    # -- geometry ----------------------------------------------------------------------
    def _width(self) -> float:
        goal = self._goal
        assert goal is not None
        if goal.width_m is not None:
            return goal.width_m
        dims = getattr(self.opc.get(goal.object_name), "dimensions", None) \
            if goal.object_name in self.opc else None
        return float(min(dims)) if dims is not None else 0.06

    def _R(self) -> np.ndarray:
        goal = self._goal
        assert goal is not None and self._side is not None
        if goal.R_root_hand is not None:
            return np.asarray(goal.R_root_hand)
        return self._T_start[self._side][:3, :3]

    def grasp_pose(self, p_root_object: np.ndarray, back_m: float = 0.0) -> np.ndarray:
        """(4, 4) the hand pose that takes an object centred at ``p_root_object`` (3,) [m]
        from the side, ``back_m`` [m] back from it against the palm's normal."""
        cfg = self.config
        assert self._side is not None
        R = self._R()
        palm = R[:, 2] if self._side == "right" else -R[:, 2]  # where the palm faces
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = (np.asarray(p_root_object, dtype=float)
                    - palm * (self._width() / 2 + cfg.palm_gap_m + back_m)
                    - R[:, 0] * cfg.finger_offset_m)
        return T

    # -- the period --------------------------------------------------------------------
    def step(self, obs: Observation) -> SkillStatus:
        """One period of the take (never blocks; the arms are stepped by their owner)."""
        if self._status is not SkillStatus.RUNNING or self._goal is None:
            return self._status
        goal, cfg, t = self._goal, self.config, float(obs.time)
        p = object_position(self.opc, goal.object_name)
        if p is not None:
            self._p_obj, self._seen_s = p, t
        if self._side is None:
            if p is None:
                if t - self._seen_s > cfg.lost_s:
                    return self._fail(FailureReason.LOST_TRACK, self._unseen(t))
                return self._status
            nearest = min(self.arms, key=lambda s: float(np.linalg.norm(
                p - cfg.region.center("right" if s == "right" else "left"))))
            self._side = "right" if nearest == "right" else "left"
        side: Side = self._side
        arm = self.arms[side]
        sense = dataclasses.replace(cfg.sense, side=side)
        self._feel = sense.feel(arm.hand_pose, self._backend.link_poses(), obs.skin)
        if t - self._t_start > goal.time_limit_s:
            return self._give_up(FailureReason.TIMEOUT, f"not done after {goal.time_limit_s} s "
                                 f"(phase {self._phase})")
        if self._phase in ("pregrasp", "approach"):
            if t - self._seen_s > cfg.lost_s:
                return self._give_up(FailureReason.LOST_TRACK, self._unseen(t))
            assert self._p_obj is not None
            out = cfg.region.outside_m(side, self._p_obj)
            self._near = out <= cfg.region.take_margin_m
            if self._near:
                self._near_s = t
            elif t - self._near_s > cfg.away_s:
                return self._give_up(FailureReason.PARTNER_AWAY,
                                     f"the {goal.object_name} is {out:.2f} m outside the "
                                     f"{side} arm's handover region")
        step = getattr(self, f"_step_{self._phase}")
        status: SkillStatus = step(obs, arm, sense)
        return status

    def _unseen(self, t: float) -> str:
        assert self._goal is not None
        return f"the {self._goal.object_name} not seen for {t - self._seen_s:.1f} s"

    def _moved(self) -> bool:
        return self._p_aim is None or self._p_obj is None or float(
            np.linalg.norm(self._p_obj - self._p_aim)) > self.config.retarget_m

    def _step_pregrasp(self, obs: Observation, arm: ReactiveArm, sense: HandSense) -> SkillStatus:
        goal, cfg = self._goal, self.config
        assert goal is not None and self._side is not None
        if self._p_obj is None or not self._near:
            if self._p_aim is not None:  # it went out of reach: wait where the hand is
                self._reach.cancel()
                arm.hold()
                self._p_aim = None
            return self._status
        if self._moved():
            arm.ignore_stimuli((goal.object_name,))
            arm.exempt_touch(())
            self._backend.set_hand_closure(self._side, 0.0)
            self._p_aim = self._p_obj.copy()
            self._retargets += 1
            self._reach.start(ReachGoal(self._side, self.grasp_pose(self._p_aim, cfg.approach_m),
                                        position_tolerance_m=0.015,
                                        orientation_tolerance_rad=0.3,
                                        time_limit_s=goal.time_limit_s,
                                        target_object=goal.object_name))
            return self._status
        if self._reach.step(obs) is SkillStatus.RUNNING:
            return self._status
        r = self._reach.result
        assert r is not None
        t = float(obs.time)
        if r.reason is FailureReason.UNREACHABLE:  # not yet (or no longer) where the arm
            # reaches: hold, and try again once the object has moved
            if self._unreachable_s is None:
                self._unreachable_s = t
            if t - self._unreachable_s > cfg.away_s:
                return self._give_up(FailureReason.PARTNER_AWAY, f"the {goal.object_name} "
                                     f"stayed out of the arm's reach: {r.message}")
            return self._status
        if not r.ok:
            return self._give_up(r.reason or FailureReason.STALLED, f"pre-grasp reach: "
                                 f"{r.message}")
        self._unreachable_s = None
        arm.exempt_touch(_GRIP_PARTS)
        self._aim_line(arm)
        self._enter("approach")
        return self._status

    def _aim_line(self, arm: ReactiveArm) -> None:
        assert self._p_obj is not None
        self._p_aim = self._p_obj.copy()
        self._retargets += 1
        arm.move_to(self.grasp_pose(self._p_aim), self.config.approach_speed_m_s)

    def _step_approach(self, obs: Observation, arm: ReactiveArm, sense: HandSense) -> SkillStatus:
        cfg = self.config
        t = float(obs.time)
        state = arm.state
        if state is None or self._p_obj is None:
            return self._status
        if self._moved():
            self._aim_line(arm)
            self._t_phase = t
            return self._status
        off = float(np.linalg.norm(arm.hand_pose[:3, 3] - self.grasp_pose(self._p_obj)[:3, 3]))
        self._approach_error = off
        if not state.path_done:
            return self._status
        if off <= cfg.align_m or self._feel.palm_pressure > cfg.palm_touch:
            self._last_curl = self._feel.curl
            self._stopped_s = 0.0
            self._enter("close")
            return self._status
        line_s = float(getattr(arm.target, "duration_s", 0.0))
        if t - self._t_phase > line_s + cfg.align_wait_s:  # held off (the PPS protecting
            # the partner's head, their fingers in the way): closing now would pinch the
            # object with the fingertips, a grip that does not last
            return self._give_up(FailureReason.STALLED,
                                 f"the hand stopped {off * 1e3:.0f} mm short of the grasp "
                                 f"pose ({state.active_points} PPS or touch points bounding "
                                 f"it)")
        return self._status

    def _step_close(self, obs: Observation, arm: ReactiveArm, sense: HandSense) -> SkillStatus:
        grip = self.config.grip
        assert self._side is not None
        dt = float(self._backend.control_dt)
        curl = self._feel.curl
        rate = (curl - self._last_curl) / dt
        self._last_curl = curl
        stopped = rate < grip.stop_curl_rate_per_s and self._closure > 0.2
        self._stopped_s = self._stopped_s + dt if stopped else 0.0
        if curl >= sense.empty_curl:
            return self._give_up(FailureReason.MISSED, f"the fingers closed on nothing "
                                 f"(curl {curl:.2f})", verdict="missed")
        if (self._closure >= 1.0 or self._stopped_s >= 0.1
                or self._feel.palm_pressure >= grip.palm_saturation):
            self._closure = min(1.0, self._closure + grip.squeeze)
            self._backend.set_hand_closure(self._side, self._closure)
            self._enter("squeeze")
            return self._status
        self._closure = min(1.0, self._closure + grip.close_rate_per_s * dt)
        self._backend.set_hand_closure(self._side, self._closure)
        return self._status

    def _step_squeeze(self, obs: Observation, arm: ReactiveArm, sense: HandSense) -> SkillStatus:
        if float(obs.time) - self._t_phase < 0.2:
            return self._status
        if not grips(self._feel, sense, self._closure, 0.0):
            return self._give_up(FailureReason.MISSED, f"the fingers closed on nothing "
                                 f"(curl {self._feel.curl:.2f})", verdict="missed")
        T = arm.hand_pose
        self._T_grip = T
        if self._p_obj is not None:
            # where the grasp pose puts the object in the closed hand (its flank on the
            # palm): the eyes no longer see it under the hand, its last sighting was of
            # the part the hand left free
            cfg = self.config
            palm = T[:3, 2] if self._side == "right" else -T[:3, 2]
            T_obj = np.eye(4)
            T_obj[:3, :3] = T[:3, :3]
            T_obj[:3, 3] = (T[:3, 3] + palm * (self._width() / 2 + cfg.palm_gap_m)
                            + T[:3, 0] * cfg.finger_offset_m)
            self._T_hand_object = readonly(np.linalg.inv(T) @ T_obj)
        arm.hold()
        self._grip_s = float(obs.time) - 0.2
        self._enter("hold")
        return self._status

    def _partner_holds(self) -> bool:
        assert self._goal is not None
        return holds(self.opc, self._goal.partner, self._goal.object_name)

    def _step_hold(self, obs: Observation, arm: ReactiveArm, sense: HandSense) -> SkillStatus:
        cfg, goal = self.config, self._goal
        assert goal is not None and self._side is not None
        t = float(obs.time)
        if not grips(self._feel, sense, self._closure, 0.0):
            return self._give_up(FailureReason.MISSED, f"the fingers lost the object while "
                                 f"the partner held it (curl {self._feel.curl:.2f})",
                                 verdict="missed")
        if not self._partner_holds() and t - self._grip_s >= cfg.confirm_s:
            T_carry = (goal.T_root_carry if goal.T_root_carry is not None
                       else self._T_start[self._side])
            self._reach.start(ReachGoal(self._side, np.asarray(T_carry),
                                        position_tolerance_m=0.02,
                                        orientation_tolerance_rad=0.3,
                                        time_limit_s=goal.time_limit_s,
                                        target_object=goal.object_name))
            self._enter("carry")
            return self._status
        if t - self._t_phase > cfg.let_go_s:
            return self._give_up(FailureReason.TIMEOUT, f"the partner did not let go of the "
                                 f"{goal.object_name} in {cfg.let_go_s} s: handed back")
        return self._status

    def _step_carry(self, obs: Observation, arm: ReactiveArm, sense: HandSense) -> SkillStatus:
        cfg = self.config
        if not grips(self._feel, sense, self._closure, 0.0):
            self._reach.cancel()
            arm.hold()
            self._verdict = "slipped"
            return self._fail(FailureReason.SLIPPED, f"the object left the hand on the way "
                              f"(curl {self._feel.curl:.2f})")
        pulled = float(np.linalg.norm(arm.hand_pose[:3, 3] - self._T_grip[:3, 3]))
        if self._partner_holds() and pulled > cfg.pull_limit_m:
            self._reach.cancel()
            arm.hold()
            self._pull_stops += 1
            self._enter("hold")  # wait (up to let_go_s) for the partner to let go
            return self._status
        st = self._reach.step(obs)
        if st is SkillStatus.RUNNING:
            return self._status
        r = self._reach.result
        assert r is not None
        self._verdict = "held"
        if not r.ok:  # in the hand, not at the carry pose: the tree may still go on
            return self._fail(r.reason or FailureReason.STALLED, f"held, but the carry "
                              f"failed: {r.message}")
        return self._finish(SkillStatus.SUCCEEDED, None,
                            f"taken: curl {self._feel.curl:.2f}, palm "
                            f"{self._feel.palm_pressure:.2f}")

    # -- endings -----------------------------------------------------------------------
    def _give_up(self, reason: FailureReason, message: str, verdict: str | None = None
                 ) -> SkillStatus:
        """Open the hand and back off to where the take started."""
        self._reach.cancel()
        if verdict is not None:
            self._verdict = verdict
        if self._side is not None:
            arm = self.arms[self._side]
            self._closure = 0.0
            self._backend.set_hand_closure(self._side, 0.0)
            arm.move_to(self._T_start[self._side], self.config.back_speed_m_s)
        return self._fail(reason, message)

    def _fail(self, reason: FailureReason, message: str) -> SkillStatus:
        return self._finish(SkillStatus.FAILED, reason, message)

    def _finish(self, status: SkillStatus, reason: FailureReason | None,
                message: str) -> SkillStatus:
        self._status = status
        self._phase = "done"
        out = TakeOutcome(self._verdict, self._side, self._closure, self._feel.curl,
                          self._T_hand_object, self._retargets, self._pull_stops,
                          self._approach_error)
        self._result = SkillResult(status, reason, message, self._t_start,
                                   float(self._backend.time), out)
        return status
