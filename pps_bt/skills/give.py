"""Give: offer the held object at the partner's hand, then release it once they hold it.

Robot → human (thesis §4.3.2, the *Give* sub-task). The tree runs, inside its PPS
context (the receiving hand and the object contactable, Eq. 4.2: the tree writes that
into the OPC, these skills never touch it)::

    OfferSkill  →  wait until the OPC says the partner holds the object  →  ReleaseSkill

:class:`OfferSkill` (:class:`OfferGoal`), one control period per step:

1. **check**: the hand holds something (finger curl stopped between the open level and
   short of what an empty hand curls to at the grip's closure:
   :func:`~pps_bt.skills.handover.grips`), else NOT_HELD;
2. **offer**: the object goes to the *offer point*: the partner's hand (read from the
   OPC every period, or given) raised by ``goal.offset_m``, brought into the arm's
   :class:`~pps_bt.skills.handover.HandoverRegion` (its nearest point); the hand keeps
   its orientation (the object is presented as it was grasped, its far side free for the
   partner's fingers) and a :class:`~pps_bt.skills.reach.ReachSkill` takes it there,
   PPS and touch bounding every period. The reach starts again when the offer point
   moves by more than ``retarget_m`` (the hand moves). A partner hand further than
   ``partner_reach_m`` from the offer point, or unknown for ``lost_s``, fails
   PARTNER_AWAY; a blocked reach STALLED (its own reason otherwise); fingers curling
   empty on the way NOT_HELD;
3. **present**: the arm holds the pose; after ``still_s`` with the hand still (what a
   partner waits for before it reaches: the simulated one 0.4 s) the offer SUCCEEDS and
   the arm keeps holding it there. Receiving hand and object are contactable, so the
   partner's hand closing on the object does not push the arm away.

:class:`ReleaseSkill` (:class:`ReleaseGoal`):

1. **check**: NOT_HELD when the hand already holds nothing (the same test);
2. **open** the fingers over ``open_s``;
3. **back** the open hand off ``back_off_m`` against its palm's normal (away from the
   object) and ``clear_m`` towards the robot;
4. **verify**: the palm feels nothing and the fingers are open (else NOT_TAKEN: the
   object still lies in the hand); when the OPC sees the object, it must not have dropped
   more than ``drop_m`` below where it was at the opening while the OPC does not say the
   partner holds it (else NOT_TAKEN: it fell instead of being taken);
5. **rest**: a reach to ``goal.T_root_rest`` (if given), then SUCCEEDED.

Frames and units: the robot root frame (x backwards, y to the robot's right, z up) [m];
hand poses are the ``{r,l}_hand_dh_frame`` (4, 4); times the backend's clock [s].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.robot import Side
from pps_bt.skills.arm import ReactiveArm
from pps_bt.skills.cartesian_line import check_pose
from pps_bt.skills.hand_sense import HandFeel, HandSense
from pps_bt.skills.handover import (
    HandoverRegion,
    grips,
    holds,
    object_position,
    part_position,
)
from pps_bt.skills.reach import ReachConfig, ReachGoal, ReachSkill, arms_by_side
from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    SkillBase,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)

__all__ = [
    "OfferConfig",
    "OfferGoal",
    "OfferOutcome",
    "OfferSkill",
    "ReleaseConfig",
    "ReleaseGoal",
    "ReleaseOutcome",
    "ReleaseSkill",
    "object_offset",
]

_GRIP_PARTS = ("hand", "fingertips")  # the held object presses these: expected touch


def _side(side: str, who: str) -> None:
    if side not in ("right", "left"):
        raise SkillGoalError(f"{who} side {side!r} unknown: use 'right' or 'left'")


def _pose_or_none(T: np.ndarray | None, what: str) -> np.ndarray | None:
    return None if T is None else readonly(check_pose(T, what))


def _positive(obj: object, names: Iterable[str], strict: bool = True) -> None:
    for name in names:
        v = getattr(obj, name)
        if not (np.isfinite(v) and (v > 0 if strict else v >= 0)):
            raise SkillGoalError(f"{type(obj).__name__}.{name} must be finite and "
                                 f"{'> 0' if strict else '>= 0'}, got {v}")


def object_offset(side: Side, T_hand_object: np.ndarray | None) -> np.ndarray:
    """(3,) the held object's centre in the hand frame [m]: from ``T_hand_object`` (4, 4)
    when known, else 4 cm out of the palm (+z of the right hand, −z of the left), as
    :class:`~pps_bt.skills.place.PlaceGoal` assumes."""
    if T_hand_object is not None:
        return np.asarray(T_hand_object, dtype=float)[:3, 3].copy()
    return np.array([0.0, 0.0, 0.04 if side == "right" else -0.04])


# ----------------------------------------------------------------------------- offer
@dataclass(frozen=True)
class OfferGoal:
    """Where to offer the held object.

    Attributes:
        side: the robot hand that holds it.
        object_name: the held object (left out of this arm's PPS stimuli: it is in the
            hand), or None.
        partner: the OPC agent to give to.
        hand: the partner's body part that receives (``"right_hand"``, ``"left_hand"``).
        p_root_hand: (3,) the partner's hand position [m] when given; None reads it from
            the OPC every period (it moves).
        offset_m: (3,) added to the partner's hand position to make the offer point,
            root frame [m]: by default 8 cm above the hand, so that it closes on the object
            from below or the side instead of running into it.
        T_hand_object: (4, 4) the object in the hand frame [m] (the grasp's or the take's
            outcome), or None (4 cm out of the palm).
        time_limit_s: fail TIMEOUT after this long [s].
        closure: the closure the grip holds at, in [0, 1] (the grasp's or the take's
            outcome), to tell a dropped object from a held one (:func:`~pps_bt.skills.
            handover.grips`); None: only fingers closed fully on nothing count as empty.
    """

    side: Side
    object_name: str | None = None
    partner: str = "partner"
    hand: str = "right_hand"
    p_root_hand: np.ndarray | None = None
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.08)
    T_hand_object: np.ndarray | None = None
    time_limit_s: float = 20.0
    closure: float | None = None

    def __post_init__(self) -> None:
        _side(self.side, "offer")
        if self.closure is not None and not (np.isfinite(self.closure)
                                             and 0.0 <= self.closure <= 1.0):
            raise SkillGoalError(f"OfferGoal.closure must lie in [0, 1], got {self.closure}")
        if self.p_root_hand is not None:
            p = np.asarray(self.p_root_hand, dtype=float)
            if p.shape != (3,) or not np.isfinite(p).all():
                raise SkillGoalError(f"OfferGoal.p_root_hand must be a finite (3,) point [m], "
                                     f"got {self.p_root_hand!r}")
            object.__setattr__(self, "p_root_hand", readonly(p))
        off = np.asarray(self.offset_m, dtype=float)
        if off.shape != (3,) or not np.isfinite(off).all():
            raise SkillGoalError(f"OfferGoal.offset_m must be 3 finite numbers [m], "
                                 f"got {self.offset_m!r}")
        object.__setattr__(self, "offset_m", tuple(float(v) for v in off))
        object.__setattr__(self, "T_hand_object",
                           _pose_or_none(self.T_hand_object, "T_hand_object"))
        _positive(self, ("time_limit_s",))


@dataclass(frozen=True)
class OfferOutcome:
    """Where the offer ended (the :attr:`SkillResult.value`).

    Attributes:
        p_root_offer: (3,) the last offer point [m] (None if none was formed).
        T_root_hand: (4, 4) the measured hand pose at the end [m].
        hand_distance_m: the partner's hand to the offer point at the end [m] (nan when
            unknown).
        retargets: reaches started (1 + how often the partner's hand moved).
        feel: the hand at the end.
    """

    p_root_offer: np.ndarray | None = field(repr=False)
    T_root_hand: np.ndarray = field(repr=False)
    hand_distance_m: float
    retargets: int
    feel: HandFeel


@dataclass(frozen=True)
class OfferConfig:
    """Settings of :class:`OfferSkill`.

    Attributes:
        region: where the robot's hands meet the partner's.
        partner_reach_m: a partner hand further than this from the offer point is out of
            reach [m] (a seated adult's forearm and hand cover half a metre without
            leaning).
        lost_s: how long the partner's hand may be unknown before PARTNER_AWAY [s].
        retarget_m: the offer point moving this far restarts the reach [m].
        still_s: how long the hand must be still at the offer point [s].
        still_speed_m_s: a hand slower than this is still [m/s].
        open_curl: curl below which the hand counts as open (holding nothing) [0, 1].
        reach: the settings of the reach to the offer point.
        sense: the hand's sensing constants.
    """

    region: HandoverRegion = field(default_factory=HandoverRegion)
    partner_reach_m: float = 0.55
    lost_s: float = 0.5
    retarget_m: float = 0.03
    still_s: float = 0.5
    still_speed_m_s: float = 0.01
    open_curl: float = 0.3
    reach: ReachConfig = field(default_factory=ReachConfig)
    sense: HandSense = field(default_factory=HandSense)


class OfferSkill(SkillBase[OfferOutcome]):
    """Bring the held object to the partner's hand and hold it there (see the module
    docstring).

    Args:
        arms: the arm, or ``side -> arm``.
        opc: where the partner's hand comes from (and the reach's obstacles), or None
            (then the goal must give ``p_root_hand``).
        config: the skill's settings.
    """

    name = "offer"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any = None,
                 config: OfferConfig | None = None) -> None:
        super().__init__()
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else OfferConfig()
        self._reach = ReachSkill(self.arms, opc, self.config.reach)
        self._goal: OfferGoal | None = None
        self._phase = "idle"

    @property
    def phase(self) -> str:
        """``check``, ``offer``, ``present`` or ``done``."""
        return self._phase

    def start(self, goal: OfferGoal) -> None:
        """Begin an offer (replaces one in progress)."""
        self._check_goal(goal, OfferGoal, self.arms)
        if goal.p_root_hand is None and self.opc is None:
            raise SkillGoalError("OfferGoal.p_root_hand is None and the skill has no OPC: "
                                 "give the partner's hand position or an OPC")
        self._reach.cancel()
        self._goal = goal
        self._arm = self.arms[goal.side]
        self._backend = self._arm.backend
        self._sense = dataclasses.replace(self.config.sense, side=goal.side)
        self._t_start = float(self._backend.time)
        self._status = SkillStatus.RUNNING
        self._result = None
        self._feel = HandFeel(0.0, 0.0)
        self._p_offer: np.ndarray | None = None
        self._p_hand: np.ndarray | None = None
        self._seen_s = self._t_start
        self._retargets = 0
        self._enter("check")

    def cancel(self) -> None:
        """Hold the arm where it is (the hand keeps its grip) and end CANCELLED."""
        if self._status is not SkillStatus.RUNNING:
            return
        self._reach.cancel()
        self._arm.hold()
        self._finish(SkillStatus.CANCELLED, None, "cancelled")

    def _enter(self, phase: str) -> None:
        self._phase = phase
        self._t_phase = float(self._backend.time)

    # -- geometry ----------------------------------------------------------------------
    def _partner_hand(self) -> np.ndarray | None:
        goal = self._goal
        assert goal is not None
        if goal.p_root_hand is not None:
            return np.asarray(goal.p_root_hand, dtype=float)
        return part_position(self.opc, goal.partner, goal.hand)

    def offer_point(self, p_root_hand: np.ndarray) -> np.ndarray:
        """(3,) where the object goes for a partner hand at ``p_root_hand`` (3,) [m]."""
        goal = self._goal
        assert goal is not None
        want = np.asarray(p_root_hand, dtype=float) + np.asarray(goal.offset_m)
        return self.config.region.nearest(goal.side, want)

    def _hand_goal(self, p_offer: np.ndarray) -> np.ndarray:
        goal = self._goal
        assert goal is not None
        T = self._arm.hand_pose
        T[:3, 3] = p_offer - T[:3, :3] @ object_offset(goal.side, goal.T_hand_object)
        return T

    def _start_reach(self, p_offer: np.ndarray) -> None:
        goal = self._goal
        assert goal is not None
        self._p_offer = p_offer
        self._retargets += 1
        self._reach.start(ReachGoal(goal.side, self._hand_goal(p_offer),
                                    position_tolerance_m=0.015, orientation_tolerance_rad=0.3,
                                    time_limit_s=goal.time_limit_s,
                                    target_object=goal.object_name))

    # -- the period --------------------------------------------------------------------
    def step(self, obs: Observation) -> SkillStatus:
        """One period of the offer (never blocks; the arm is stepped by its owner)."""
        if self._status is not SkillStatus.RUNNING or self._goal is None:
            return self._status
        goal, arm, cfg, t = self._goal, self._arm, self.config, float(obs.time)
        self._feel = self._sense.feel(arm.hand_pose, self._backend.link_poses(), obs.skin)
        if t - self._t_start > goal.time_limit_s:
            return self._stop(FailureReason.TIMEOUT,
                              f"no offer made in {goal.time_limit_s} s (phase {self._phase})")
        if not grips(self._feel, self._sense, goal.closure, cfg.open_curl):
            when = "at the start" if self._phase == "check" else "on the way"
            return self._stop(FailureReason.NOT_HELD, f"nothing in the {goal.side} hand "
                              f"{when} (finger curl {self._feel.curl:.2f})")
        p_hand = self._partner_hand()
        if p_hand is not None:
            self._p_hand, self._seen_s = p_hand, t
        elif t - self._seen_s > cfg.lost_s:
            return self._stop(FailureReason.PARTNER_AWAY,
                              f"the partner's {goal.hand} not seen for {t - self._seen_s:.1f} s")
        if self._phase == "check":
            if goal.object_name is not None:
                arm.ignore_stimuli((goal.object_name,))
            arm.exempt_touch(_GRIP_PARTS)
            self._enter("offer")
        if self._p_hand is None:
            return self._status  # waiting (at most lost_s) to see the hand
        p_offer = self.offer_point(self._p_hand)
        gap = float(np.linalg.norm(self._p_hand - p_offer))
        if gap > cfg.partner_reach_m and self._phase != "present":
            return self._stop(FailureReason.PARTNER_AWAY,
                              f"the partner's {goal.hand} is {gap:.2f} m from the offer point "
                              f"(at most {cfg.partner_reach_m} m)")
        if self._phase == "offer":
            if self._p_offer is None or (float(np.linalg.norm(p_offer - self._p_offer))
                                         > cfg.retarget_m):
                self._start_reach(p_offer)
                return self._status
            st = self._reach.step(obs)
            if st is SkillStatus.RUNNING:
                return self._status
            r = self._reach.result
            assert r is not None
            if not r.ok:
                reason = r.reason or FailureReason.STALLED
                return self._stop(reason, f"offer reach: {r.message}")
            arm.hold_pose(arm.T_goal)
            self._enter("present")
            self._still_since = t
            return self._status
        # present: hold still until the partner can count on the object
        speed = float(np.linalg.norm([obs.dq.get(n, 0.0) for n in
                                      arm.controller.config.chain_joint_names]))
        state = arm.state
        moving = speed > 0.05 or (state is not None and state.tracking_error_m > 0.02)
        if moving:
            self._still_since = t
        if t - self._still_since >= cfg.still_s:
            at = np.round(np.asarray(self._p_offer), 3).tolist()
            return self._finish(SkillStatus.SUCCEEDED, None, f"offering at {at} m, the "
                                f"partner's hand {gap:.2f} m away")
        return self._status

    # -- endings -----------------------------------------------------------------------
    def _stop(self, reason: FailureReason, message: str) -> SkillStatus:
        self._reach.cancel()
        self._arm.hold()
        return self._finish(SkillStatus.FAILED, reason, message)

    def _finish(self, status: SkillStatus, reason: FailureReason | None,
                message: str) -> SkillStatus:
        self._status = status
        self._phase = "done"
        dist = (float(np.linalg.norm(self._p_hand - self._p_offer))
                if self._p_hand is not None and self._p_offer is not None else float("nan"))
        out = OfferOutcome(None if self._p_offer is None else readonly(self._p_offer),
                           readonly(self._arm.hand_pose), dist, self._retargets, self._feel)
        self._result = SkillResult(status, reason, message, self._t_start,
                                   float(self._backend.time), out)
        return status


# ----------------------------------------------------------------------------- release
@dataclass(frozen=True)
class ReleaseGoal:
    """Let go of the offered object.

    Attributes:
        side: the robot hand that holds it.
        object_name: the object, to check in the OPC that it was taken and did not fall
            (None: the hand's own sensors only).
        partner: the OPC agent taking it.
        T_root_rest: (4, 4) where the hand goes after the release [m], or None (it stays
            backed off).
        closure: the hand closure the grip holds at, in [0, 1] (the grasp's or the take's
            outcome): the opening ramps down from it (the backend's command cannot be
            read back through the protocol).
        time_limit_s: fail TIMEOUT after this long [s].
    """

    side: Side
    object_name: str | None = None
    partner: str = "partner"
    T_root_rest: np.ndarray | None = None
    closure: float = 1.0
    time_limit_s: float = 15.0

    def __post_init__(self) -> None:
        _side(self.side, "release")
        if not (np.isfinite(self.closure) and 0.0 <= self.closure <= 1.0):
            raise SkillGoalError(f"ReleaseGoal.closure must lie in [0, 1], got {self.closure}")
        object.__setattr__(self, "T_root_rest", _pose_or_none(self.T_root_rest, "T_root_rest"))
        _positive(self, ("time_limit_s",))


@dataclass(frozen=True)
class ReleaseOutcome:
    """How the release went (the :attr:`SkillResult.value`).

    Attributes:
        T_root_hand_release: (4, 4) hand pose when it began to open [m], or None.
        drop_m: how far the object was seen to sink below where it was at the opening
            [m] (nan when not seen).
        taken: the OPC said the partner holds the object at the verification.
        feel: the hand at the end.
    """

    T_root_hand_release: np.ndarray | None = field(repr=False)
    drop_m: float
    taken: bool
    feel: HandFeel


@dataclass(frozen=True)
class ReleaseConfig:
    """Settings of :class:`ReleaseSkill`.

    Attributes:
        open_s: time to open the fingers fully [s].
        back_off_m: how far the open hand backs off against its palm's normal [m].
        clear_m: ... and towards the robot (+x) [m].
        back_speed_m_s: peak speed of that motion [m/s].
        empty_pressure: palm pressure above which the hand still feels the object [0, 1].
        open_curl: curl below which the hand counts as open [0, 1].
        drop_m: the object seen sinking further than this below its height at the
            opening, with no partner holding it, has fallen [m].
        reach: the settings of the reach to the rest pose.
        sense: the hand's sensing constants.
    """

    open_s: float = 0.5
    back_off_m: float = 0.05
    clear_m: float = 0.04
    back_speed_m_s: float = 0.08
    empty_pressure: float = 0.05
    open_curl: float = 0.3
    drop_m: float = 0.10
    reach: ReachConfig = field(default_factory=ReachConfig)
    sense: HandSense = field(default_factory=HandSense)


class ReleaseSkill(SkillBase[ReleaseOutcome]):
    """Open the hand, check the object left it (and was taken), retreat (see the module
    docstring).

    Args:
        arms: the arm, or ``side -> arm``.
        opc: where the object's perceived position and its holder come from (and the rest
            reach's obstacles), or None.
        config: the skill's settings.
    """

    name = "release"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any = None,
                 config: ReleaseConfig | None = None) -> None:
        super().__init__()
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else ReleaseConfig()
        self._reach = ReachSkill(self.arms, opc, self.config.reach)
        self._goal: ReleaseGoal | None = None
        self._phase = "idle"

    @property
    def phase(self) -> str:
        """``check``, ``open``, ``back``, ``rest`` or ``done``."""
        return self._phase

    def start(self, goal: ReleaseGoal) -> None:
        """Begin the release (replaces one in progress)."""
        self._check_goal(goal, ReleaseGoal, self.arms)
        self._reach.cancel()
        self._goal = goal
        self._arm = self.arms[goal.side]
        self._backend = self._arm.backend
        self._sense = dataclasses.replace(self.config.sense, side=goal.side)
        self._t_start = float(self._backend.time)
        self._status = SkillStatus.RUNNING
        self._result = None
        self._feel = HandFeel(0.0, 0.0)
        self._T_release: np.ndarray | None = None
        self._z0: float | None = None
        self._z_min = float("inf")
        self._taken = False
        self._enter("check")

    def cancel(self) -> None:
        """Hold the arm where it is (the fingers keep their closure) and end CANCELLED."""
        if self._status is not SkillStatus.RUNNING:
            return
        self._reach.cancel()
        self._arm.hold()
        self._finish(SkillStatus.CANCELLED, None, "cancelled")

    def _enter(self, phase: str) -> None:
        self._phase = phase
        self._t_phase = float(self._backend.time)

    def _watch_object(self) -> None:
        goal = self._goal
        assert goal is not None
        if goal.object_name is None or self.opc is None:
            return
        p = object_position(self.opc, goal.object_name)
        if p is None:
            return
        if self._z0 is None:
            self._z0 = float(p[2])
        self._z_min = min(self._z_min, float(p[2]))

    def step(self, obs: Observation) -> SkillStatus:
        """One period of the release (never blocks)."""
        if self._status is not SkillStatus.RUNNING or self._goal is None:
            return self._status
        goal, arm, cfg, t = self._goal, self._arm, self.config, float(obs.time)
        self._feel = self._sense.feel(arm.hand_pose, self._backend.link_poses(), obs.skin)
        if t - self._t_start > goal.time_limit_s:
            self._reach.cancel()
            arm.hold()
            return self._fail(FailureReason.TIMEOUT, f"not done after {goal.time_limit_s} s "
                              f"(phase {self._phase})")
        state = arm.state
        if self._phase == "check":
            if not grips(self._feel, self._sense, goal.closure, cfg.open_curl):
                return self._fail(FailureReason.NOT_HELD, f"nothing in the {goal.side} hand "
                                  f"to release (finger curl {self._feel.curl:.2f})")
            arm.exempt_touch(_GRIP_PARTS)
            arm.hold()
            self._T_release = arm.hand_pose
            self._watch_object()
            self._enter("open")
            return self._status
        self._watch_object()
        if self._phase == "open":
            share = min((t - self._t_phase) / cfg.open_s, 1.0)
            self._backend.set_hand_closure(goal.side, goal.closure * (1.0 - share))
            if share >= 1.0:
                T = arm.hand_pose
                palm = T[:3, 2] if goal.side == "right" else -T[:3, 2]  # where the palm faces
                T[:3, 3] += -cfg.back_off_m * palm + np.array([cfg.clear_m, 0.0, 0.0])
                arm.move_to(T, cfg.back_speed_m_s)
                self._enter("back")
            return self._status
        if self._phase == "back":
            if state is None or not state.path_done:
                return self._status
            arm.exempt_touch(())
            if goal.object_name is not None:
                self._taken = holds(self.opc, goal.partner, goal.object_name)
            if (self._feel.palm_pressure > cfg.empty_pressure
                    or self._feel.curl > cfg.open_curl):
                return self._fail(FailureReason.NOT_TAKEN, f"the hand still feels the object "
                                  f"after opening (palm {self._feel.palm_pressure:.2f}, curl "
                                  f"{self._feel.curl:.2f})")
            drop = self._drop()
            if np.isfinite(drop) and drop > cfg.drop_m and not self._taken:
                return self._fail(FailureReason.NOT_TAKEN,
                                  f"the object fell: seen {drop * 100:.0f} cm below where it "
                                  f"was let go, and no one holds it")
            if goal.T_root_rest is None:
                return self._finish(SkillStatus.SUCCEEDED, None, self._left_message())
            self._reach.start(ReachGoal(goal.side, goal.T_root_rest, position_tolerance_m=0.02,
                                        orientation_tolerance_rad=0.3,
                                        time_limit_s=goal.time_limit_s))
            self._enter("rest")
            return self._status
        # rest
        st = self._reach.step(obs)
        if st is SkillStatus.RUNNING:
            return self._status
        r = self._reach.result
        assert r is not None
        if not r.ok:  # released all the same: say so, but the hand is not at rest
            return self._fail(r.reason or FailureReason.STALLED,
                              f"released; the retreat failed: {r.message}")
        return self._finish(SkillStatus.SUCCEEDED, None, self._left_message() + "; at rest")

    def _drop(self) -> float:
        return (self._z0 - self._z_min) if self._z0 is not None else float("nan")

    def _left_message(self) -> str:
        drop = self._drop()
        seen = f", seen {drop * 100:.0f} cm lower" if np.isfinite(drop) else ""
        who = "the partner holds it" if self._taken else "released"
        return f"{who}: the hand is empty (palm {self._feel.palm_pressure:.2f}){seen}"

    def _fail(self, reason: FailureReason, message: str) -> SkillStatus:
        return self._finish(SkillStatus.FAILED, reason, message)

    def _finish(self, status: SkillStatus, reason: FailureReason | None,
                message: str) -> SkillStatus:
        self._status = status
        self._phase = "done"
        out = ReleaseOutcome(None if self._T_release is None else readonly(self._T_release),
                             self._drop(), self._taken, self._feel)
        self._result = SkillResult(status, reason, message, self._t_start,
                                   float(self._backend.time), out)
        return status
