"""A reactive partner: takes what the robot offers, gives what it holds, and interferes.

:class:`PartnerBehaviour` reads the world each control period (the robot's hand poses,
the props' poses and velocities, which prop the robot's fingers hold, from contacts: the
simulator's ground truth) and moves the partner through
:meth:`~pps_bt.sim.partner.Partner.steer`, grabbing and releasing props with
:meth:`~pps_bt.sim.world.World.partner_grab` / :meth:`~pps_bt.sim.world.World.partner_release`.

Its goals (one at a time, set by the caller):

* ``idle()``: stay seated, hands at rest.
* ``take()``: wait until the robot offers a prop (held by the robot's fingers, still,
  within the partner's reach and in front of it), reach the right hand to it, grab it
  once the hand is on it, hold on until the robot lets go (or ``BehaviourConfig.
  let_go_wait_s`` passes), then withdraw with it.
* ``give()``: offer the prop in the right hand at the handover point in front of the
  robot, let go only once the robot's fingers hold it, then withdraw; withdraw still
  holding it when the robot has not taken it within ``patience_s``.

``look_at_robot_hand(True)`` makes :attr:`PartnerBehaviour.gaze_point` follow the robot's
hand (the body model has no head orientation, so looking is reported, not drawn).

An :class:`InterferencePlan` adds the interferences of thesis §4.3 at seeded moments:
the free left hand in the way of the robot's reach, the head leaning in toward the
robot's hand, the left hand pushing onto the robot's forearm, pulling the offered object
back, walking away (and coming back). Everything the partner does is logged as
:class:`PartnerEvent` values with sim times; :meth:`PartnerBehaviour.report` returns them.

Call :meth:`PartnerBehaviour.step` once per control period, before ``world.step()``.
All positions are in the robot root frame (x backwards, y to the robot's right, z up)
[m]; speeds [m/s]; times are sim seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, get_args
from weakref import WeakKeyDictionary

import numpy as np

from pps_bt.sim import motion
from pps_bt.sim.errors import MotionError, SimError, UnknownNameError
from pps_bt.sim.hand import FINGERS
from pps_bt.sim.human import PART_RADII
from pps_bt.sim.partner_draw import PartnerDraw
from pps_bt.sim.props import prop_spec

if TYPE_CHECKING:
    from pps_bt.sim.world import World, WorldConfig

__all__ = [
    "BehaviourConfig",
    "Interference",
    "InterferenceKind",
    "INTERFERENCE_KINDS",
    "InterferencePlan",
    "PartnerBehaviour",
    "PartnerEvent",
    "PartnerReport",
    "PartnerTrial",
    "robot_holds",
]

InterferenceKind = Literal["left_hand_in_way", "head_lean_in", "push_arm", "pull_back", "walk_away"]
INTERFERENCE_KINDS: tuple[InterferenceKind, ...] = get_args(InterferenceKind)
"""The named interferences, in the order of thesis §4.3's list."""

Goal = Literal["idle", "take", "give"]
EventKind = Literal[
    "reach",
    "grab",
    "offer",
    "release",
    "withdraw",
    "gave_up",
    "nothing_to_give",
    "interfere",
    "interfere_end",
    "left",
    "returned",
]

_FOREARM_RADIUS_M = 0.03  # iCub forearm half-thickness [m], from the forearm hull (~6 cm)
_CHANNELS = ("right_hand", "left_hand", "head")
_MAX_TRAVEL_S = 4.0  # an interfering hand or head gets anywhere in reach within this [s]
_HAND_R = PART_RADII["hand"]  # the partner's hand sphere [m] (thesis §3.2.2: 3.5 cm)


@dataclass(frozen=True)
class Interference:
    """One interference of the partner, started at a seeded moment.

    Attributes:
        kind: what the partner does (see :data:`INTERFERENCE_KINDS`).
        at_s: when it starts, after the behaviour's first step [s] (>= 0). ``pull_back``
            waits from then on until the partner is offering a prop at the handover point.
        hold_s: how long it stays in place once there [s] (> 0); for ``walk_away``, how
            long the partner stays away before it walks back.
        speed_m_s: speed of the moving hand or head [m/s] (> 0).
        distance_m: ``head_lean_in``: how far the head leans toward the robot's hand;
            ``pull_back``: how far the hand draws the object back [m] (> 0).
    """

    kind: InterferenceKind
    at_s: float
    hold_s: float = 1.5
    speed_m_s: float = 0.4
    distance_m: float = 0.15

    def __post_init__(self) -> None:
        if self.kind not in INTERFERENCE_KINDS:
            raise MotionError(
                f"unknown interference {self.kind!r}; use one of {INTERFERENCE_KINDS}"
            )
        if not (np.isfinite(self.at_s) and self.at_s >= 0):
            raise MotionError(f"interference at_s={self.at_s} must be a time >= 0 s")
        for name in ("hold_s", "speed_m_s", "distance_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise MotionError(f"interference {name}={v} must be > 0")


@dataclass(frozen=True)
class InterferencePlan:
    """The interferences of one trial, by start time (empty: a cooperative partner)."""

    interferences: tuple[Interference, ...] = ()

    def __post_init__(self) -> None:
        ordered = tuple(sorted(self.interferences, key=lambda i: i.at_s))
        object.__setattr__(self, "interferences", ordered)

    @classmethod
    def draw(
        cls,
        rng: np.random.Generator,
        share: float = 0.3,
        kinds: tuple[InterferenceKind, ...] = INTERFERENCE_KINDS,
        window_s: tuple[float, float] = (1.0, 6.0),
        hold_s: tuple[float, float] = (1.0, 2.5),
    ) -> InterferencePlan:
        """Draw a trial's plan: with probability ``share`` one interference, else none.

        The kind is uniform over ``kinds``, the start uniform in ``window_s`` [s] and the
        hold uniform in ``hold_s`` [s]. The same generator state gives the same plan; the
        generator advances by the same number of draws either way.
        """
        if not 0.0 <= share <= 1.0:
            raise MotionError(f"interference share {share} must be in [0, 1]")
        if not kinds or any(k not in INTERFERENCE_KINDS for k in kinds):
            raise MotionError(f"interference kinds {kinds} must be among {INTERFERENCE_KINDS}")
        u, pick, at, hold = rng.uniform(size=4)
        if u >= share:
            return cls()
        kind = kinds[min(int(pick * len(kinds)), len(kinds) - 1)]
        start = window_s[0] + at * (window_s[1] - window_s[0])
        held = hold_s[0] + hold * (hold_s[1] - hold_s[0])
        return cls((Interference(kind, float(start), float(held)),))


@dataclass(frozen=True)
class PartnerEvent:
    """Something the partner did.

    Attributes:
        time_s: sim time [s].
        kind: ``reach`` (toward an offered prop), ``grab``, ``offer`` (reaching out with
            a prop), ``release``, ``withdraw`` (detail: ``empty`` or ``holding``),
            ``gave_up`` (patience ran out), ``nothing_to_give``, ``interfere`` /
            ``interfere_end`` (detail: the interference kind), ``left``, ``returned``.
        prop: the prop involved, if any.
        detail: more about it (see ``kind``).
    """

    time_s: float
    kind: EventKind
    prop: str | None = None
    detail: str = ""


@dataclass(frozen=True)
class PartnerReport:
    """What the partner did in a trial and how it ended.

    Attributes:
        events: everything it did, in time order.
        holding: which prop each partner hand holds at the end (None: empty).
        goal: the goal it had at the end.
        state: the state of its handover hand at the end.
    """

    events: tuple[PartnerEvent, ...]
    holding: dict[str, str | None]
    goal: Goal
    state: str

    def kinds(self) -> list[str]:
        """The event kinds in order (``interfere`` events as ``interfere:<kind>``)."""
        return [
            f"{e.kind}:{e.detail}" if e.kind.startswith("interfere") else e.kind
            for e in self.events
        ]

    def first(self, kind: EventKind) -> PartnerEvent | None:
        """The first event of a kind, or None."""
        return next((e for e in self.events if e.kind == kind), None)


@dataclass(frozen=True)
class BehaviourConfig:
    """How the reactive partner moves and decides.

    Attributes:
        side: the partner's hand that takes and gives.
        robot_side: the robot's hand it takes from and gives to.
        handover_point: where it offers a prop, in front of the robot [m] (the demo's
            handover point, which the robot's scripted side grasp reaches).
        reach_speed_m_s: peak speed of the hand reaching out or withdrawing [m/s]; 0.35
            is the scripted ``motion.offer`` default, a calm human reach.
        accel_m_s2: the hand's and head's acceleration limit [m/s²].
        still_speed_m_s: a held prop moving slower than this counts as still [m/s].
        still_s: how long the robot must hold a prop still before it counts as offered [s].
        reach_extra_m: reach beyond the straight arm the partner accepts by leaning [m].
        front_min_m: an offered prop must lie at least this far in front of the
            partner's root, along its facing direction [m].
        on_tolerance_m: the hand is "on" a prop when its surface is this close to the
            prop's bounding box [m].
        hold_confirm_s: the robot must hold the offered prop this long before the partner
            lets go [s].
        patience_s: how long it offers before it withdraws holding the prop [s].
        let_go_wait_s: after grabbing, how long it waits for the robot to open its hand
            before it withdraws anyway [s].
        keep_offset_m: where the hand keeps a prop it holds, in the partner's frame
            (forward, left, up) from its right shoulder [m].
    """

    side: Literal["right", "left"] = "right"
    robot_side: Literal["right", "left"] = "right"
    handover_point: tuple[float, float, float] = (-0.40, 0.12, 0.10)
    reach_speed_m_s: float = 0.35
    accel_m_s2: float = 1.0
    still_speed_m_s: float = 0.03
    still_s: float = 0.4
    reach_extra_m: float = 0.25
    front_min_m: float = 0.25
    on_tolerance_m: float = 0.015
    hold_confirm_s: float = 0.3
    patience_s: float = 8.0
    let_go_wait_s: float = 3.0
    keep_offset_m: tuple[float, float, float] = (0.30, 0.0, -0.25)

    def __post_init__(self) -> None:
        for name in ("side", "robot_side"):
            if getattr(self, name) not in ("right", "left"):
                raise MotionError(f"{name}={getattr(self, name)!r} must be 'right' or 'left'")
        for name in ("handover_point", "keep_offset_m"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise MotionError(f"{name}={getattr(self, name)} must be 3 finite numbers [m]")
        for name in (
            "reach_speed_m_s",
            "accel_m_s2",
            "still_speed_m_s",
            "on_tolerance_m",
            "patience_s",
            "let_go_wait_s",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise MotionError(f"behaviour {name}={v} must be > 0")
        for name in ("still_s", "reach_extra_m", "front_min_m", "hold_confirm_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise MotionError(f"behaviour {name}={v} must be >= 0")


@dataclass(frozen=True)
class PartnerTrial:
    """Everything drawn about the partner of one trial: body, seat, interference plan.

    Attributes:
        partner: height, proportions and seat offset (:class:`PartnerDraw`).
        plan: the interferences of the trial.
        seed: the seed it was drawn from.
    """

    partner: PartnerDraw
    plan: InterferencePlan
    seed: int

    @classmethod
    def sample(cls, seed: int, share: float = 0.3) -> PartnerTrial:
        """The partner of trial ``seed``: a :meth:`PartnerDraw.sample` body and seat, and
        an :meth:`InterferencePlan.draw` plan with ``share`` from its own stream."""
        rng = np.random.default_rng([seed, 0x1A7E])
        return cls(PartnerDraw.sample(seed), InterferencePlan.draw(rng, share), seed)

    def world_config(self, **fields: object) -> WorldConfig:
        """A world with this partner seated at the nominal seat plus its offset."""
        return self.partner.world_config(**fields)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- world reading
_THUMB, _FINGER, _PALM = 1, 2, 3  # groups of the robot hand's bodies
_LOOKUPS: WeakKeyDictionary[World, dict[str, tuple[np.ndarray, np.ndarray]]] = WeakKeyDictionary()


def _lookups(world: World, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Per MuJoCo body: its robot-hand group (0 none, thumb, finger, palm) and its prop
    index (-1 none), built once per world and side."""
    per_world = _LOOKUPS.setdefault(world, {})
    if side not in per_world:
        m, s = world.model, side[0]
        group = np.zeros(m.nbody, dtype=int)
        for i in range(m.nbody):
            name = m.body(i).name
            for finger in FINGERS:
                if name.startswith(f"icub/{s}_{finger}_"):
                    group[i] = _THUMB if finger == "thumb" else _FINGER
        group[m.body(f"icub/{s}_hand_dh").id] = _PALM
        prop = np.full(m.nbody, -1, dtype=int)
        for k, n in enumerate(world.prop_names):
            prop[m.body(f"{n}/body").id] = k
        per_world[side] = (group, prop)
    return per_world[side]


def robot_holds(world: World, side: Literal["right", "left"] = "right") -> str | None:
    """The prop the robot's hand grips now (ground truth from contacts), or None.

    A grip is the thumb and at least one finger both in contact with the same prop (the
    opposition that holds it by friction); a prop merely resting on the palm or brushing
    one finger is not held. With several, the first in the world's order is returned.
    """
    if side not in ("right", "left"):
        raise UnknownNameError(f"robot hand side {side!r} must be 'right' or 'left'")
    group, prop = _lookups(world, side)
    d = world.data
    if d.ncon == 0:
        return None
    bodies = world.model.geom_bodyid[d.contact.geom[: d.ncon]]  # (ncon, 2)
    found = np.zeros((len(world.prop_names), 4), dtype=bool)
    for a, b in ((0, 1), (1, 0)):
        k, g = prop[bodies[:, a]], group[bodies[:, b]]
        hit = (k >= 0) & (g > 0)
        found[k[hit], g[hit]] = True
    held = np.flatnonzero(found[:, _THUMB] & found[:, _FINGER])
    return world.prop_names[int(held[0])] if held.size else None


def _box_distance(world: World, prop: str, p: np.ndarray) -> float:
    """Distance from p [m] to the prop's bounding box (0 inside)."""
    T = world.prop_pose(prop)
    local = T[:3, :3].T @ (p - T[:3, 3])
    half = 0.5 * np.asarray(prop_spec(prop).dimensions)
    return float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0)))


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.zeros(3)


# ---------------------------------------------------------------------- moving
@dataclass
class _Mover:
    """One steered channel: a point moving toward a goal, speed and acceleration limited."""

    channel: str
    p: np.ndarray
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def step(self, goal: np.ndarray, speed: float, accel: float, dt: float) -> float:
        """Move one period toward ``goal``; returns the remaining distance [m]."""
        e = goal - self.p
        dist = float(np.linalg.norm(e))
        # Brake in time: the speed that still stops at the goal with the acceleration limit.
        v_want = min(speed, float(np.sqrt(2.0 * accel * dist))) * _unit(e)
        dv = v_want - self.v
        n = float(np.linalg.norm(dv))
        if n > accel * dt:
            dv *= accel * dt / n
        self.v = self.v + dv
        step = self.v * dt
        if float(np.linalg.norm(step)) >= dist:
            self.p, self.v = goal.copy(), np.zeros(3)
            return 0.0
        self.p = self.p + step
        return float(np.linalg.norm(goal - self.p))


@dataclass
class _Active:
    """An interference under way."""

    spec: Interference
    started: float
    goal: np.ndarray | None = None
    until: float | None = None


class PartnerBehaviour:
    """The reactive partner of a :class:`~pps_bt.sim.world.World` (see the module docstring).

    Args:
        world: the world whose partner this drives (``world.human`` after its last
            ``reset``; reset the world, then build a new behaviour).
        config: how it moves and decides.
        plan: the interferences of this trial.
    """

    def __init__(
        self,
        world: World,
        config: BehaviourConfig | None = None,
        plan: InterferencePlan | None = None,
    ) -> None:
        self._world = world
        self._partner = world.human
        self.config = config or BehaviourConfig()
        self.plan = plan or InterferencePlan()
        self._goal: Goal = "idle"
        self._state = "rest"
        self._events: list[PartnerEvent] = []
        self._movers: dict[str, _Mover] = {}
        self._t0: float | None = None
        self._pending = list(self.plan.interferences)
        self._active: list[_Active] = []
        self._looking = False
        self._gaze: np.ndarray | None = None
        self._prop: str | None = None
        self._approach: np.ndarray | None = None  # unit vector the hand reaches along
        self._still_since: float | None = None
        self._held_since: float | None = None
        self._since = 0.0  # when the current state began [s]
        self._away_until: float | None = None
        self._seat: tuple[float, float, float] | None = None
        self._back_at: float | None = None
        self._leaving: Interference | None = None  # a walk-away waiting for the rest pose

    # ------------------------------------------------------------------ goals
    @property
    def goal(self) -> Goal:
        """The current goal: ``idle``, ``take`` or ``give``."""
        return self._goal

    @property
    def state(self) -> str:
        """What the handover hand is doing: ``rest``, ``waiting`` (for an offer),
        ``reaching``, ``holding_on`` (grabbed, the robot still grips), ``offering``,
        ``presenting`` (at the handover point), ``withdrawing``, ``keeping`` (a prop held
        near the body), ``away`` (walked away)."""
        return self._state

    @property
    def gaze_point(self) -> np.ndarray | None:
        """Where the partner looks [m]: the robot's hand as of the last :meth:`step`
        while :meth:`look_at_robot_hand` is on, else None."""
        return None if self._gaze is None else self._gaze.copy()

    def idle(self) -> None:
        """Stay seated with the handover hand at rest (a held prop stays held)."""
        self._goal = "idle"
        if self._state not in ("away", "keeping"):
            self._enter("withdrawing")

    def take(self) -> None:
        """Take the prop the robot offers, as soon as it offers one."""
        self._goal = "take"
        if self._state != "away":
            self._enter("waiting")

    def give(self) -> None:
        """Offer the prop held in the handover hand and let go once the robot holds it."""
        self._goal = "give"
        if self._state == "away":
            return
        held = self._world.human.holding()[self.config.side]
        if held is None:
            self._log("nothing_to_give")
            self._goal = "idle"
            return
        self._prop = held
        self._enter("offering")
        self._log("offer", held)

    def look_at_robot_hand(self, on: bool = True) -> None:
        """Keep :attr:`gaze_point` on the robot's hand (the handover side's), or stop."""
        self._looking = on
        if not on:
            self._gaze = None

    def report(self) -> PartnerReport:
        """Everything the partner did so far, and what it holds now."""
        return PartnerReport(
            tuple(self._events), self._world.human.holding(), self._goal, self._state
        )

    # ------------------------------------------------------------------ the period
    def step(self) -> None:
        """Read the world and move the partner for the coming control period.

        Call once per period, before ``world.step()``; never blocks.

        Raises:
            SimError: the world was reset since this behaviour was built.
        """
        w = self._world
        if w.human is not self._partner:
            raise SimError("the world was reset: build a new PartnerBehaviour for the episode")
        t = w.time
        if self._t0 is None:
            self._t0 = t
        robot_hand = w.hand_pose(self.config.robot_side)[:3, 3]
        if self._looking:
            self._gaze = robot_hand.copy()
        if self._state == "away":
            self._step_away(t)
            return
        self._start_interferences(t)
        goals: dict[str, np.ndarray | None] = dict.fromkeys(_CHANNELS)
        speeds = dict.fromkeys(_CHANNELS, self.config.reach_speed_m_s)
        if self._leaving is not None:
            if not self._movers:  # hands and head are back at rest: off it goes
                self._leave(t, self._leaving)
                return
        else:
            goals[f"{self.config.side}_hand"] = self._handover_goal(t)
            for act in list(self._active):
                ch, goal, speed = self._interference_goal(act, t)
                if ch is not None:
                    goals[ch], speeds[ch] = goal, speed
        for ch, goal in goals.items():
            self._move(ch, goal, speeds[ch])

    # ------------------------------------------------------------------ handover
    def _handover_goal(self, t: float) -> np.ndarray | None:
        """The handover hand's goal this period (None: rest), advancing the state."""
        cfg, w = self.config, self._world
        side = cfg.side
        hand = f"{side}_hand"
        mover = self._movers.get(hand)
        p_hand = mover.p if mover is not None else w.human.parts()[hand][0]
        if self._state == "waiting":
            prop = self._offered(t)
            if prop is not None:
                self._prop = prop
                self._approach = self._choose_approach(prop)
                self._enter("reaching")
                self._log("reach", prop)
            return None
        if self._state == "reaching":
            assert self._prop is not None
            if robot_holds(w, cfg.robot_side) != self._prop or not self._within_reach(self._prop):
                self._enter("waiting")  # the offer went away
                return None
            on = _box_distance(w, self._prop, p_hand) <= _HAND_R + cfg.on_tolerance_m
            if on and not self._touches_robot_hand():  # never through the robot's fingers
                w.partner_grab(self._prop, side)
                self._log("grab", self._prop)
                self._enter("holding_on")
                return p_hand.copy()
            return self._grasp_point(self._prop)
        if self._state == "holding_on":
            if robot_holds(w, cfg.robot_side) != self._prop or t - self._since >= cfg.let_go_wait_s:
                self._withdraw(holding=True)
            return p_hand.copy()
        if self._state == "offering":
            goal = np.asarray(cfg.handover_point, dtype=float)
            if mover is not None and np.linalg.norm(mover.p - goal) < 1e-6:
                self._enter("presenting")
            return goal
        if self._state == "presenting":
            goal = np.asarray(cfg.handover_point, dtype=float)
            if any(a.spec.kind == "pull_back" for a in self._active):
                return goal  # the pull itself overrides this goal; no letting go meanwhile
            held = robot_holds(w, cfg.robot_side) == self._prop
            self._held_since = (self._held_since or t) if held else None
            if self._held_since is not None and t - self._held_since >= cfg.hold_confirm_s:
                assert self._prop is not None
                w.partner_release(self._prop, side)
                self._log("release", self._prop)
                self._withdraw(holding=False)
                return None
            if t - self._since >= cfg.patience_s:
                self._log("gave_up", self._prop)
                self._withdraw(holding=True)
                return self._keep_point()
            return goal
        if self._state == "withdrawing":
            return None
        if self._state == "keeping":
            return self._keep_point()
        return None  # rest

    def _withdraw(self, holding: bool) -> None:
        self._log("withdraw", self._prop, "holding" if holding else "empty")
        self._enter("keeping" if holding else "withdrawing")
        if not holding:
            self._prop = None

    def _offered(self, t: float) -> str | None:
        """The prop the robot offers now: held by its fingers, still, reachable, in front."""
        w = self._world
        prop = robot_holds(w, self.config.robot_side)
        if prop is None or w.human.holding()[self.config.side] is not None:
            self._still_since = None
            return None
        still = float(np.linalg.norm(w.prop_velocity(prop)[:3])) < self.config.still_speed_m_s
        if not (still and self._within_reach(prop)):
            self._still_since = None
            return None
        if self._still_since is None:
            self._still_since = t
        return prop if t - self._still_since >= self.config.still_s else None

    def _within_reach(self, prop: str) -> bool:
        w, cfg = self._world, self.config
        parts = w.human.unsteered_parts()
        c = w.prop_pose(prop)[:3, 3]
        shoulder = parts[f"{cfg.side}_shoulder"][0]
        reach = w.human.body.arm_reach + cfg.reach_extra_m
        root, _ = w.human.schedule.root(w.time)
        fwd = np.array([np.cos(root[2]), np.sin(root[2]), 0.0])
        ahead = float((c[:2] - root[:2]) @ fwd[:2])
        return bool(np.linalg.norm(c - shoulder) <= reach and ahead >= cfg.front_min_m)

    def _grasp_point(self, prop: str, approach: np.ndarray | None = None) -> np.ndarray:
        """Hand centre touching the prop's box, coming along ``approach`` (a unit vector;
        default the one chosen when the reach began) [m]."""
        a = self._approach if approach is None else approach
        assert a is not None
        T = self._world.prop_pose(prop)
        half = 0.5 * np.asarray(prop_spec(prop).dimensions)
        extent = float(np.abs(T[:3, :3].T @ a) @ half)
        return np.asarray(T[:3, 3] - a * (extent + _HAND_R), dtype=float)

    def _choose_approach(self, prop: str) -> np.ndarray:
        """The approach, of three a person would use (from its shoulder, level, from
        above), whose grasp point keeps the hand furthest from the robot's hand."""
        w = self._world
        c = w.prop_pose(prop)[:3, 3]
        shoulder = w.human.unsteered_parts()[f"{self.config.side}_shoulder"][0]
        a = _unit(c - shoulder)
        level = _unit(np.array([a[0], a[1], 0.0]))
        group, _ = _lookups(w, self.config.robot_side)
        robot = w.data.xpos[np.flatnonzero(group > 0)]  # palm and phalanx origins
        best, best_gap = a, -np.inf
        for cand in (a, level, np.array([0.0, 0.0, -1.0])):
            g = self._grasp_point(prop, cand)
            gap = float(np.min(np.linalg.norm(robot - g, axis=1)))
            if gap > best_gap + 1e-3:  # ties keep the earlier, more natural approach
                best, best_gap = cand, gap
        return best

    def _touches_robot_hand(self) -> bool:
        """Whether the partner's handover hand is in contact with the robot's hand."""
        w = self._world
        d = w.data
        if d.ncon == 0:
            return False
        group, _ = _lookups(w, self.config.robot_side)
        hand = w.model.body(f"human_{self.config.side}_hand").id
        bodies = w.model.geom_bodyid[d.contact.geom[: d.ncon]]
        mine = (bodies == hand).any(axis=1)
        robot = (group[bodies] > 0).any(axis=1)
        return bool((mine & robot).any())

    def _keep_point(self) -> np.ndarray:
        """Where the hand keeps a held prop: in front of the partner's chest [m]."""
        w = self._world
        root, _ = w.human.schedule.root(w.time)
        c, s = np.cos(root[2]), np.sin(root[2])
        fwd, left = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
        off = self.config.keep_offset_m
        shoulder = w.human.unsteered_parts()[f"{self.config.side}_shoulder"][0]
        return np.asarray(shoulder + off[0] * fwd + off[1] * left + np.array([0, 0, off[2]]))

    # ------------------------------------------------------------------ interferences
    def _start_interferences(self, t: float) -> None:
        assert self._t0 is not None
        for spec in list(self._pending):
            if t - self._t0 < spec.at_s:
                break
            if spec.kind == "pull_back" and self._state != "presenting":
                continue  # waits until there is an offer to pull back
            self._pending.remove(spec)
            self._log("interfere", None, spec.kind)
            if spec.kind == "walk_away":
                self._leaving = spec  # hands and head to rest first, then away
                self._active.clear()
                return
            self._active.append(_Active(spec, t))

    def _interference_goal(
        self, act: _Active, t: float
    ) -> tuple[str | None, np.ndarray | None, float]:
        """(channel, goal, speed) of an interference this period; ends it when done."""
        w, spec = self._world, act.spec
        parts = w.human.parts()
        robot_hand = w.hand_pose(self.config.robot_side)[:3, 3]
        free = "left_hand" if self.config.side == "right" else "right_hand"
        if act.until is None and t - act.started > _MAX_TRAVEL_S:
            act.until = t + spec.hold_s  # a goal that runs away (a yielding arm): hold anyway
        if act.until is not None and t >= act.until:
            self._active.remove(act)
            self._log("interfere_end", None, spec.kind)
            return None, None, spec.speed_m_s
        if spec.kind == "left_hand_in_way":
            if act.goal is None:  # halfway from the robot's hand to where it hands over
                other = (
                    np.asarray(self.config.handover_point, dtype=float)
                    if self._goal == "give"
                    else parts[f"{self.config.side}_hand"][0]
                )
                act.goal = 0.5 * (robot_hand + other)
            channel = free
        elif spec.kind == "push_arm":
            fore = w.link_pose(f"{self.config.robot_side[0]}_forearm")[:3, 3]
            mid = 0.5 * (fore + robot_hand)
            u = _unit(mid - parts[free][0])
            # Hand surface 1 cm into the forearm's surface: a press the servos feel.
            act.goal = mid - u * (_HAND_R + _FOREARM_RADIUS_M - 0.01)
            channel = free
        elif spec.kind == "head_lean_in":
            # From where the head would be (upright, or leaning for a far hand), toward the
            # robot's hand, every period: the head follows the hand.
            head, r_head = w.human.unsteered_parts(channels=("head",))["head"]
            hip = parts["hip_center"][0]
            room = float(np.linalg.norm(robot_hand - head)) - r_head - 0.05
            toward = head + min(spec.distance_m, max(room, 0.0)) * _unit(robot_hand - head)
            # The head moves on its sphere about the hip (the trunk leans, it does not stretch).
            radius = float(np.linalg.norm(head - hip))
            goal = hip + radius * _unit(toward - hip)
            if goal[2] > head[2]:
                # Never lean less than the far hand needs (the steered head replaces the
                # partner's own lean): as low as it would be, turned toward the hand.
                ring = np.sqrt(max(radius**2 - (head[2] - hip[2]) ** 2, 0.0))
                horiz = _unit(np.array([goal[0] - hip[0], goal[1] - hip[1], 0.0]))
                goal = np.array([hip[0], hip[1], head[2]]) + ring * horiz
            act.goal = goal
            channel = "head"
        else:  # pull_back: the offering hand draws back toward the shoulder
            if act.goal is None:
                shoulder = parts[f"{self.config.side}_shoulder"][0]
                here = np.asarray(self.config.handover_point, dtype=float)
                act.goal = here + spec.distance_m * _unit(shoulder - here)
            channel = f"{self.config.side}_hand"
        mover = self._movers.get(channel)
        if act.until is None and mover is not None and np.linalg.norm(mover.p - act.goal) < 0.01:
            act.until = t + spec.hold_s
        return channel, act.goal, spec.speed_m_s

    def _leave(self, t: float, spec: Interference) -> None:
        """Walk away now (hands and head are at rest); back after ``spec.hold_s``."""
        w = self._world
        self._leaving = None
        root, _ = w.human.schedule.root(t)
        self._seat = (float(root[0]), float(root[1]), float(root[2]))
        w.human.play(motion.walk_away(start=t))
        # walk_away stands up and sets off 1.5 s later; about 2.5 s of walking [s].
        self._away_until = t + 4.0 + spec.hold_s
        self._state = "away"
        self._log("left", self._prop)

    def _step_away(self, t: float) -> None:
        assert self._away_until is not None and self._seat is not None
        if t < self._away_until:
            return
        if self._back_at is None:
            x, y, yaw = self._seat
            self._world.human.play(
                motion.walk_to(x, y, yaw, start=t), motion.sit_down(start=t + 3.0)
            )
            self._back_at = t + 4.6  # walking back (3 s) and sitting (1.5 s) [s]
            return
        if t < self._back_at:
            return
        self._back_at = None
        self._away_until = None
        self._log("returned", self._prop)
        self._log("interfere_end", None, "walk_away")
        held = self._world.human.holding()[self.config.side]
        if self._goal == "give" and held is not None:
            self._enter("offering")
            self._log("offer", held)
        elif self._goal == "take" and held is None:
            self._enter("waiting")
        elif held is not None:
            self._enter("keeping")
        else:
            self._enter("rest")

    # ------------------------------------------------------------------ helpers
    def _move(self, channel: str, goal: np.ndarray | None, speed: float) -> None:
        """Steer a channel toward its goal (None: its rest), handing it back once there."""
        w, cfg = self._world, self.config
        mover = self._movers.get(channel)
        if goal is None:
            if mover is None:
                if channel == f"{cfg.side}_hand" and self._state == "withdrawing":
                    self._enter("rest")
                return
            rest = w.human.unsteered_parts(channels=(channel,))[channel][0]
            left = mover.step(rest, speed, cfg.accel_m_s2, w.control_dt)
            if left < 1e-6:
                w.human.steer(channel, None)
                del self._movers[channel]
            else:
                w.human.steer(channel, mover.p)
            return
        if mover is None:
            start = w.human.parts()[channel][0]
            mover = self._movers[channel] = _Mover(channel, start)
        mover.step(np.asarray(goal, dtype=float), speed, cfg.accel_m_s2, w.control_dt)
        w.human.steer(channel, mover.p)

    def _enter(self, state: str) -> None:
        self._state = state
        self._since = self._world.time
        self._held_since = None
        self._still_since = None

    def _log(self, kind: EventKind, prop: str | None = None, detail: str = "") -> None:
        self._events.append(PartnerEvent(round(self._world.time, 6), kind, prop, detail))
