"""Scripted motions of the partner, parameterised by target, speed and start time.

A motion moves one channel of the partner's posture (``root``, ``right_hand``,
``left_hand``, ``head``) from wherever it is when the motion starts to its target, along a
minimum-jerk profile whose duration is distance / mean speed. A later motion on the same
channel takes over from wherever the earlier one got to. A target of ``None`` returns the
channel to rest (arm hanging, head upright). Prop events make the partner's hand grab or
release a prop at a given time.

The experiments' motions are factories here: :func:`offer`, :func:`reach_out`,
:func:`block_with_left_hand`, :func:`lean_head_in`, :func:`walk_to_table`,
:func:`walk_away`; :func:`jitter` randomises any of them by seed. All positions are in the
robot root frame [m], speeds in [m/s] (root yaw: the same profile), times in sim seconds.

:class:`Pursuit` is the closed-loop exception: a head or hand that follows a moving point
(the robot arm's nearest point) period by period, through :meth:`Partner.steer
<pps_bt.sim.partner.Partner.steer>`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from pps_bt.sim.errors import MotionError

__all__ = [
    "Channel",
    "Motion",
    "PropEvent",
    "Schedule",
    "min_jerk",
    "walk_to",
    "sit_down",
    "stand_up",
    "move_hand",
    "rest_hand",
    "lean_head",
    "upright",
    "grab",
    "release",
    "offer",
    "reach_out",
    "block_with_left_hand",
    "lean_head_in",
    "walk_to_table",
    "walk_away",
    "jitter",
    "Pursuit",
]

Point = Sequence[float] | np.ndarray
"""A 3D point [m] given as a sequence or an array."""

Channel = Literal["root", "right_hand", "left_hand", "head", "seat"]
CHANNELS: tuple[str, ...] = ("root", "right_hand", "left_hand", "head", "seat")
MIN_DURATION = 0.2  # [s]; shorter moves are stretched to this (no teleporting)


def min_jerk(tau: float) -> float:
    """Minimum-jerk position profile s(tau) in [0, 1] for tau in [0, 1]."""
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)


@dataclass(frozen=True)
class Motion:
    """Move one channel to a target.

    Attributes:
        channel: which part of the posture moves.
        target: root: (x, y, yaw) [m, m, rad]; hands and head: a point [m]; None: rest.
        speed: mean speed [m/s] (> 0).
        start: start time [s] (>= 0).
    """

    channel: Channel
    target: tuple[float, ...] | None
    speed: float
    start: float

    def __post_init__(self) -> None:
        if self.channel not in CHANNELS:
            raise MotionError(f"unknown motion channel {self.channel!r}; use one of {CHANNELS}")
        if not (np.isfinite(self.speed) and self.speed > 0):
            raise MotionError(f"motion speed {self.speed} must be a positive number of m/s")
        if not (np.isfinite(self.start) and self.start >= 0):
            raise MotionError(f"motion start {self.start} must be a time >= 0 s")
        if self.target is None:
            if self.channel == "root":
                raise MotionError("a root motion needs a target (x, y, yaw)")
            return
        arr = np.asarray(self.target, dtype=float)
        if self.channel == "seat":
            if arr.shape != (1,) or not (np.isfinite(arr).all() and 0.0 <= arr[0] <= 1.0):
                raise MotionError(f"seat target must be (s,) with s in [0, 1], got {self.target!r}")
            object.__setattr__(self, "target", (float(arr[0]),))
            return
        if arr.shape != (3,):
            raise MotionError(f"{self.channel} target must have 3 numbers, got {self.target!r}")
        if not np.isfinite(arr).all():
            raise MotionError(f"{self.channel} target {self.target!r} is not finite")
        object.__setattr__(self, "target", tuple(float(v) for v in arr))


@dataclass(frozen=True)
class PropEvent:
    """The partner's hand grabs or releases a prop at ``time`` [s]."""

    kind: Literal["grab", "release"]
    prop: str
    side: Literal["right", "left"]
    time: float

    def __post_init__(self) -> None:
        if self.kind not in ("grab", "release"):
            raise MotionError(f"prop event kind {self.kind!r} must be 'grab' or 'release'")
        if self.side not in ("right", "left"):
            raise MotionError(f"prop event side {self.side!r} must be 'right' or 'left'")
        if not (np.isfinite(self.time) and self.time >= 0):
            raise MotionError(f"prop event time {self.time} must be >= 0 s")


class Schedule:
    """The partner's motions, evaluated as a pure function of time.

    ``rest(channel, root)`` gives the rest value of a channel (hand hanging, head upright)
    for a root pose; it comes from the body model so that motions blend to and from rest.
    """

    def __init__(self, initial_root: Sequence[float], initial_seat: float = 0.0) -> None:
        self._initial_root = np.asarray(initial_root, dtype=float)
        self._initial_seat = float(initial_seat)
        self._motions: dict[str, list[Motion]] = {c: [] for c in CHANNELS}
        self.events: list[PropEvent] = []

    def add(self, motion: Motion) -> None:
        """Add a motion; motions on a channel are kept sorted by start time."""
        lst = self._motions[motion.channel]
        lst.append(motion)
        lst.sort(key=lambda m: m.start)

    def add_event(self, event: PropEvent) -> None:
        """Add a prop event (kept sorted by time)."""
        self.events.append(event)
        self.events.sort(key=lambda e: e.time)

    def motions(self, channel: Channel) -> tuple[Motion, ...]:
        """The motions of one channel, by start time."""
        return tuple(self._motions[channel])

    def root(self, t: float) -> tuple[np.ndarray, float]:
        """Root (x, y, yaw) at time t and the distance walked so far [m]."""
        v = self._initial_root.copy()
        walked = 0.0
        ms = self._motions["root"]
        for i, m in enumerate(ms):
            if m.start > t:
                break
            t_stop = min(t, ms[i + 1].start) if i + 1 < len(ms) else t
            target = np.asarray(m.target)
            dist = float(np.linalg.norm(target[:2] - v[:2]))
            duration = max(max(dist, 0.3 * abs(target[2] - v[2])) / m.speed, MIN_DURATION)
            s = min_jerk((t_stop - m.start) / duration)
            walked += s * dist
            v = v + s * (target - v)
        return v, walked

    def seat(self, t: float) -> float:
        """Seat channel at time t: 0 standing, 1 seated."""
        v = self._initial_seat
        ms = self._motions["seat"]
        for i, m in enumerate(ms):
            if m.start > t:
                break
            t_stop = min(t, ms[i + 1].start) if i + 1 < len(ms) else t
            target = m.target[0] if m.target else 0.0
            s = min_jerk((t_stop - m.start) / max(abs(target - v) / m.speed, MIN_DURATION))
            v = v + s * (target - v)
        return v

    def point(
        self, channel: Channel, t: float, rest_at: Callable[[], np.ndarray]
    ) -> np.ndarray | None:
        """Value of a point channel at time t (None when fully at rest).

        Args:
            channel: ``right_hand``, ``left_hand`` or ``head``.
            t: time [s].
            rest_at: gives the channel's rest point at time t [m], for blending to or from
                rest (called only when needed).
        """
        v: np.ndarray | None = None
        ms = self._motions[channel]
        if not ms or ms[0].start > t:
            return None
        rest = rest_at()
        for i, m in enumerate(ms):
            if m.start > t:
                break
            t_stop = min(t, ms[i + 1].start) if i + 1 < len(ms) else t
            start = rest if v is None else v
            end = rest if m.target is None else np.asarray(m.target)
            dist = float(np.linalg.norm(end - start))
            s = min_jerk((t_stop - m.start) / max(dist / m.speed, MIN_DURATION))
            v = None if (m.target is None and s >= 1.0) else start + s * (end - start)
        return v

    def end_time(self) -> float:
        """A time by which every motion has started (the last start or event) [s]."""
        starts = [m.start for ms in self._motions.values() for m in ms]
        starts += [e.time for e in self.events]
        return max(starts, default=0.0)


def walk_to(x: float, y: float, yaw: float = 0.0, speed: float = 0.8, start: float = 0.0) -> Motion:
    """Walk to (x, y) [m] in the root frame and face ``yaw`` [rad] (0: facing +x, the robot)."""
    return Motion("root", (x, y, yaw), speed, start)


def sit_down(start: float = 0.0, duration: float = 1.5) -> Motion:
    """Sit down on the chair behind (the partner sits next to Table 1, thesis §4.3)."""
    return Motion("seat", (1.0,), 1.0 / duration, start)


def stand_up(start: float = 0.0, duration: float = 1.2) -> Motion:
    """Stand up from the chair."""
    return Motion("seat", (0.0,), 1.0 / duration, start)


def move_hand(
    side: Literal["right", "left"], target: Point, speed: float = 0.4, start: float = 0.0
) -> Motion:
    """Move one hand's centre to ``target`` [m]."""
    if side not in ("right", "left"):
        raise MotionError(f"hand side {side!r} must be 'right' or 'left'")
    return Motion(f"{side}_hand", tuple(target), speed, start)  # type: ignore[arg-type]


def rest_hand(side: Literal["right", "left"], speed: float = 0.4, start: float = 0.0) -> Motion:
    """Let one arm hang again."""
    if side not in ("right", "left"):
        raise MotionError(f"hand side {side!r} must be 'right' or 'left'")
    return Motion(f"{side}_hand", None, speed, start)  # type: ignore[arg-type]


def lean_head(target: Point, speed: float = 0.3, start: float = 0.0) -> Motion:
    """Lean the trunk so that the head centre moves towards ``target`` [m]."""
    return Motion("head", tuple(target), speed, start)


def upright(speed: float = 0.3, start: float = 0.0) -> Motion:
    """Stand upright again."""
    return Motion("head", None, speed, start)


def grab(prop: str, side: Literal["right", "left"] = "right", time: float = 0.0) -> PropEvent:
    """Hold ``prop`` in a hand from ``time`` on (it must be touching or near the hand)."""
    return PropEvent("grab", prop, side, time)


def release(prop: str, side: Literal["right", "left"] = "right", time: float = 0.0) -> PropEvent:
    """Let go of ``prop`` at ``time``."""
    return PropEvent("release", prop, side, time)


def offer(target: Point, start: float = 0.0, speed: float = 0.35) -> list[Motion]:
    """Offer the object held in the right hand at ``target`` [m] (the handover point)."""
    return [move_hand("right", target, speed, start)]


def reach_out(
    target: Point,
    start: float = 0.0,
    speed: float = 0.35,
    side: Literal["right", "left"] = "right",
) -> list[Motion]:
    """Reach out to take an object at ``target`` [m] (e.g. in the robot's hand)."""
    return [move_hand(side, target, speed, start)]


def block_with_left_hand(
    target: Point, start: float = 0.0, speed: float = 0.5, hold: float = 2.0
) -> list[Motion]:
    """Put the left hand in the robot's way at ``target`` for ``hold`` s, then withdraw."""
    return [move_hand("left", target, speed, start), rest_hand("left", speed, start + hold + 1.0)]


def lean_head_in(
    target: Point, start: float = 0.0, speed: float = 0.25, hold: float = 2.0
) -> list[Motion]:
    """Lean the head towards ``target`` for ``hold`` s, then stand up again."""
    return [lean_head(target, speed, start), upright(speed, start + hold + 1.5)]


def walk_to_table(
    start: float = 0.0,
    x: float = -0.95,
    y: float = 0.0,
    speed: float = 0.8,
    sit_at: float | None = None,
) -> list[Motion]:
    """Walk up to the partner's seat by the tables, facing the robot, and sit down.

    ``sit_at`` [s] defaults to 3 s after the start (enough for ~2 m at 0.8 m/s).
    """
    sit = start + 3.0 if sit_at is None else sit_at
    return [walk_to(x, y, 0.0, speed, start), sit_down(sit)]


def walk_away(
    start: float = 0.0, x: float = -2.6, y: float = 0.8, speed: float = 0.8
) -> list[Motion]:
    """Walk away from the tables."""
    return [
        rest_hand("right", 0.5, start),
        rest_hand("left", 0.5, start),
        upright(0.3, start),
        stand_up(start),
        walk_to(x, y, 0.0, speed, start + 1.5),
    ]


def jitter(
    motions: Iterable[Motion],
    rng: np.random.Generator,
    position_sd: float = 0.02,
    speed_rel_sd: float = 0.1,
    time_sd: float = 0.2,
) -> list[Motion]:
    """Randomise targets [m], speeds (relative) and start times [s] of motions by seed."""
    out = []
    for m in motions:
        target = m.target
        if target is not None:
            if m.channel != "seat":
                noise = rng.normal(0.0, position_sd, 3)
                if m.channel == "root":
                    noise[2] = 0.0
                target = tuple(np.asarray(target) + noise)
        speed = m.speed * float(np.clip(1.0 + rng.normal(0.0, speed_rel_sd), 0.5, 1.5))
        start = max(0.0, m.start + float(rng.normal(0.0, time_sd)))
        out.append(replace(m, target=target, speed=speed, start=start))
    return out


def _unit3(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.zeros(3)


@dataclass
class Pursuit:
    """A head or hand that pursues a moving point, one control period at a time.

    Each :meth:`step` moves the part's centre ``speed_m_s * dt`` toward the goal (the
    robot's nearest point): a hand straight at it, a head along the sphere it can lean on
    about the hip (``pivot``), no more than ``max_lean_rad`` from vertical. The part holds
    still in a period where it would come within ``stop_gap_m`` of the robot (surface to
    surface) and pursues again once the robot has moved away. The pursuit starts counting
    travel once the gap is at most ``engage_m`` and ends after ``max_travel_m`` of it, or
    when the part cannot get any closer (the goal is behind the lean limit or the pivot).

    Attributes:
        speed_m_s: speed of the part's centre [m/s] (> 0).
        max_travel_m: path length of the pursuit once engaged [m].
        stop_gap_m: the part never steps to a gap below this [m] (it "would touch").
        engage_m: gap from which travel counts [m].
        max_lean_rad: a head's largest lean from vertical about the pivot [rad].
        travelled_m: path length covered since engaging [m].
        held_steps: periods spent holding because a step would have touched.
        stopped: why the pursuit ended (``"travel"``, ``"reach"``) or None while it runs.
    """

    speed_m_s: float
    max_travel_m: float = 0.30
    stop_gap_m: float = 0.01
    engage_m: float = 0.35
    max_lean_rad: float = float(np.deg2rad(60.0))
    travelled_m: float = 0.0
    held_steps: int = 0
    stopped: str | None = field(default=None)

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "max_travel_m", "engage_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise MotionError(f"pursuit {name}={v} must be > 0")
        if not (np.isfinite(self.stop_gap_m) and self.stop_gap_m >= 0):
            raise MotionError(f"pursuit stop_gap_m={self.stop_gap_m} must be >= 0 [m]")

    def step(
        self,
        p_part: np.ndarray,
        p_goal: np.ndarray,
        gap_m: float,
        dt: float,
        pivot: np.ndarray | None = None,
    ) -> np.ndarray:
        """The part's centre for the next period [m] (``p_part`` when it holds or is done).

        Args:
            p_part: the part's centre now [m].
            p_goal: the point pursued (the robot's nearest point) [m].
            gap_m: surface distance from the part to the robot now [m].
            dt: period [s].
            pivot: for a head, the hip centre it leans about [m]; None: a hand.
        """
        p = np.asarray(p_part, dtype=float)
        if self.stopped is not None:
            return p
        engaged = gap_m <= self.engage_m
        step = self.speed_m_s * dt
        if engaged:
            step = min(step, self.max_travel_m - self.travelled_m)
        if gap_m - step < self.stop_gap_m:
            self.held_steps += 1
            return p
        u = _unit3(np.asarray(p_goal, dtype=float) - p)
        if pivot is None:
            new = p + step * u
        else:
            r = p - pivot
            radius = float(np.linalg.norm(r))
            r_hat = r / radius
            ut = u - float(u @ r_hat) * r_hat
            if float(np.linalg.norm(ut)) < 0.05:
                self.stopped = "reach"  # the goal lies along the trunk: leaning gets no closer
                return p
            new = pivot + radius * _unit3(r + step * _unit3(ut))
            if float(_unit3(new - pivot)[2]) < np.cos(self.max_lean_rad):
                self.stopped = "reach"
                return p
        if engaged:
            self.travelled_m += float(np.linalg.norm(new - p))
            if self.travelled_m >= self.max_travel_m - 1e-9:
                self.stopped = "travel"
        return np.asarray(new, dtype=float)
