"""Objects that keep their identity across frames, kept true in the OPC.

:class:`ObjectTracker` associates each frame's labelled :class:`ObjectObservation` values
with its tracks (greedy, nearest first, within ``gate_m``, labels compatible: equal, or
one of them unknown; a lost track of a known label is found again wherever that label
reappears). A track is written to the OPC once it was seen ``min_hits`` times, as an
:class:`~pps_bt.knowledge.Object` named after its label (``duck``; ``duck_2`` for a second
duck, ``object_3`` for an unknown thing) with:

* ``position``, ``dimensions``, ``colour`` (a colour word), ``label``,
  ``label_confidence``;
* ``present``: seen within ``lifetime_s``, or hidden behind something nearer (the robot's
  arm over it) within ``lifetime_s`` and seen within ``occlusion_s`` (an object out of
  view, fallen, or taken away stops being present; after ``forget_s`` unseen it is
  deleted);
* ``visibility`` (a free property): ``seen``, ``occluded``, ``out_of_view`` or
  ``missing`` (in view, uncovered, not found) in the latest frame with a depth map;
  :meth:`ObjectStage.not_seen` lists the tracks that were not seen, for a gaze;
* ``area``: from the :class:`AreaMap` (plain data: boxes naming ``human``, ``robot``,
  ``shared`` or ``unreachable`` space, first match wins);
* the holder: a free property ``holder`` (``"partner/right_hand"`` or absent) and, when
  the agent is stored, the relation ``partner holds duck`` (removed when the object is
  seen elsewhere or stops being present); free properties ``table`` (the table it rests
  on) and ``points`` (the size of its cloud).

The point cloud itself does not go into the OPC (properties are bounded, DESIGN.md §3):
:meth:`ObjectTracker.point_cloud` (and :meth:`ObjectStage.point_cloud`) returns the latest
cloud of the track the OPC calls ``name``, a read-only (N, 3) float32 array [m], robot
root frame, at most ``max_points`` points (the visible surface), for the grasp planner
(``pps_bt.grasping.fit_superquadric(points)``); the OPC's ``points`` property is N.

:class:`ObjectStage` runs the whole chain on one camera frame: the in-hand and table
extractors, the recogniser and the tracker.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import AREAS, OPC, Area, Object, Relation
from pps_bt.knowledge.properties import PropertyValue
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.objects import (
    Capsule,
    HandKeypoint,
    InHandExtractor,
    ObjectObservation,
    Plane,
    TableObjectExtractor,
    Volume,
)
from pps_bt.perception.recognition import UNKNOWN, Recogniser, colour_name
from pps_bt.robot.icub import Side

if TYPE_CHECKING:
    from pps_bt.perception.node import VisionInputs

__all__ = ["AreaMap", "AreaRegion", "ObjectFrame", "ObjectStage", "ObjectTracker",
           "TrackedObject", "TrackerConfig", "Visibility"]


@dataclass(frozen=True)
class AreaRegion:
    """A box of space [m], root frame, and the OPC area it is (``human``, ``robot``,
    ``shared``, ``unreachable``)."""

    area: Area
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self) -> None:
        if self.area not in AREAS:
            raise ConfigurationError(f"area {self.area!r} is not one of {AREAS}")
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (lo < hi).all():
            raise ConfigurationError(
                f"area {self.area!r}: lo and hi must be (x, y, z) [m] with lo < hi, got "
                f"{self.lo}, {self.hi}")
        object.__setattr__(self, "lo", tuple(float(v) for v in lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in hi))

    def contains(self, p: np.ndarray) -> bool:
        """Whether point ``p`` (3,) [m] lies in the box."""
        return bool((p >= np.asarray(self.lo)).all() and (p <= np.asarray(self.hi)).all())


@dataclass(frozen=True)
class AreaMap:
    """Regions in order (the first that contains a point names its area) and the area of
    everywhere else."""

    regions: tuple[AreaRegion, ...] = ()
    default: Area = "unreachable"

    def __post_init__(self) -> None:
        object.__setattr__(self, "regions", tuple(self.regions))
        if not all(isinstance(r, AreaRegion) for r in self.regions):
            raise ConfigurationError("AreaMap regions must be AreaRegion values")
        if self.default not in AREAS:
            raise ConfigurationError(f"default area {self.default!r} is not one of {AREAS}")

    def area_of(self, p_root: npt.ArrayLike) -> Area:
        """The area of a point [m]."""
        p = np.asarray(p_root, float)
        for region in self.regions:
            if region.contains(p):
                return region.area
        return self.default


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`ObjectTracker`.

    Attributes:
        gate_m: an observation continues a track within this distance [m].
        lifetime_s: a track unseen this long stops being present [s].
        forget_s: a track unseen this long is deleted (tracker and OPC) [s].
        min_hits: observations before a track is written to the OPC.
        smoothing: weight of a new observation in the track's position and size (1: no
            smoothing).
        label_memory: how much of a track's label votes carries over per observation.
        max_points: the most points kept of a track's cloud.
        occlusion_s: a track hidden behind something nearer (the robot's arm reaching
            over it) stays present while it was seen within this [s]: it does not
            flicker out of the OPC during a grasp, and something taken away while hidden
            still expires.
        occluder_m: a track is hidden when the depth map is nearer than its near side
            by more than this [m] over at least half of its image box.
        release_m: a holder's hand seen this far from a track it no longer sees holds
            it no more [m].
    """

    gate_m: float = 0.10
    lifetime_s: float = 1.0
    forget_s: float = 30.0
    min_hits: int = 2
    smoothing: float = 0.6
    label_memory: float = 0.8
    max_points: int = 2000
    occlusion_s: float = 5.0
    occluder_m: float = 0.03
    release_m: float = 0.15

    def __post_init__(self) -> None:
        for name in ("gate_m", "lifetime_s", "forget_s", "occlusion_s", "occluder_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"{name} must be > 0, got {v}")
        if self.forget_s < self.lifetime_s:
            raise ConfigurationError("forget_s must be at least lifetime_s")
        if self.min_hits < 1 or self.max_points < 1:
            raise ConfigurationError("min_hits and max_points must be >= 1")
        if not (0 < self.smoothing <= 1 and 0 <= self.label_memory < 1):
            raise ConfigurationError("smoothing must be in (0, 1], label_memory in [0, 1)")


@dataclass(frozen=True)
class TrackedObject:
    """What the tracker believes about one object.

    Attributes:
        name: its OPC name (stable for the track's life).
        label: its label (``"unknown"`` if none fits), label_confidence in [0, 1].
        position: (3,) [m], root frame; dimensions (3,) [m].
        colour: a colour word; rgb (3,) in [0, 1].
        area: the OPC area of its position.
        holder: ``agent/hand`` holding it, or None.
        table: the table it rests on, or None.
        present: seen within the lifetime, or hidden behind something nearer within
            the lifetime and seen within ``occlusion_s``.
        hits: how many frames saw it; first_seen_s, last_seen_s [s].
        visibility: in the latest frame with a depth map: ``"seen"``; ``"occluded"``
            (something nearer covers it); ``"out_of_view"`` (it projects outside the
            image or behind the camera: a gaze could bring it in); ``"missing"`` (in
            view and uncovered, yet not found: taken away, or a perception miss).
    """

    name: str
    label: str
    label_confidence: float
    position: np.ndarray
    dimensions: np.ndarray
    colour: str
    rgb: np.ndarray
    area: Area
    holder: str | None
    table: str | None
    present: bool
    hits: int
    first_seen_s: float
    last_seen_s: float
    visibility: Visibility = "seen"


Visibility = Literal["seen", "occluded", "out_of_view", "missing"]
"""Where a track stands in the latest frame (:attr:`TrackedObject.visibility`)."""


@dataclass
class _Track:
    id: int
    name: str | None
    position: np.ndarray
    dimensions: np.ndarray
    rgb: np.ndarray
    votes: dict[str, float]
    holder: str | None
    table: str | None
    points: np.ndarray
    hits: int
    first_seen: float
    last_seen: float
    last_hidden: float = -math.inf
    visibility: Visibility = "seen"

    @property
    def label(self) -> str:
        known = {k: v for k, v in self.votes.items() if k != UNKNOWN}
        if known and max(known.values()) >= self.votes.get(UNKNOWN, 0.0) * 0.5:
            return max(known, key=known.__getitem__)
        return UNKNOWN

    @property
    def confidence(self) -> float:
        total = sum(self.votes.values())
        return min(1.0, self.votes.get(self.label, 0.0) / total) if total > 0 else 0.0


class ObjectTracker:
    """Tracks of objects across frames, and their OPC entries (module docstring)."""

    def __init__(self, areas: AreaMap | None = None, config: TrackerConfig | None = None,
                 source: str = "perception.objects") -> None:
        self.areas = areas or AreaMap()
        if not isinstance(self.areas, AreaMap):
            raise ConfigurationError(f"areas must be an AreaMap, got {type(areas).__name__}")
        self.config = config or TrackerConfig()
        self.source = source
        self._tracks: dict[int, _Track] = {}
        self._next_id = 1
        self._time = -math.inf
        self._forgotten: list[str] = []
        self._rng = np.random.default_rng(0)

    # ------------------------------------------------------------------ tracking
    def update(self, observations: Sequence[ObjectObservation], time: float,
               depth: DepthMap | None = None, hidden: Sequence[Volume] = (),
               hands: Mapping[str, np.ndarray] | None = None) -> tuple[TrackedObject, ...]:
        """Take one frame's observations (labelled, any cameras) at ``time`` [s].

        Args:
            observations: this frame's objects.
            time: the frame's time [s].
            depth: the depth map they were found in; with it every track not seen is
                classed ``occluded``, ``out_of_view`` or ``missing``
                (:attr:`TrackedObject.visibility`), and an occluded one stays present
                (``occlusion_s``).
            hidden: volumes kept out of the frame that cover what lies in them (the
                robot's own hands): a track not seen whose position is inside one is
                ``occluded`` (a hand closing on an object hides it).
            hands: ``"agent/hand" -> (3,)`` the people's hands seen in this frame [m]: a
                track not seen whose holder's hand is seen more than ``release_m`` from
                it is no longer held (the hand withdrew without it).

        Returns:
            The confirmed tracks (present or not) after the update.
        """
        if not math.isfinite(time):
            raise ConfigurationError(f"time must be finite, got {time}")
        if time < self._time:
            raise ConfigurationError(
                f"time {time} s is before the last update at {self._time} s")
        self._time = float(time)
        cfg = self.config
        obs = list(observations)
        for o in obs:
            if not isinstance(o, ObjectObservation):
                raise ConfigurationError(
                    f"observations must be ObjectObservation values, got {type(o).__name__}")
        pairs = []
        for i, o in enumerate(obs):
            label = o.label or UNKNOWN
            for t in self._tracks.values():
                d = float(np.linalg.norm(t.position - o.position))
                compatible = label == UNKNOWN or t.label == UNKNOWN or t.label == label
                if not compatible:
                    continue
                lost = not self._present(t) if t.name is not None else (
                    time - t.last_seen > cfg.lifetime_s)
                same_known = label != UNKNOWN and t.label == label
                if d <= cfg.gate_m and not lost:
                    pairs.append((d, i, t.id))
                elif same_known and (lost or d <= 2 * cfg.gate_m):
                    pairs.append((d + 10.0, i, t.id))  # found again: after every near match
        pairs.sort()
        used_obs: set[int] = set()
        used_tracks: set[int] = set()
        for _, i, tid in pairs:
            if i in used_obs or tid in used_tracks:
                continue
            used_obs.add(i)
            used_tracks.add(tid)
            self._continue(self._tracks[tid], obs[i])
        for i, o in enumerate(obs):
            if i not in used_obs:
                self._start(o)
        if depth is not None:
            for t in self._tracks.values():
                t.visibility = "seen" if t.last_seen >= time else self._visibility(t, depth)
                if t.visibility != "seen" and any(
                        float(v.distance(t.position[None, :])[0]) <= 0.0 for v in hidden):
                    t.visibility = "occluded"
                if t.visibility == "occluded":
                    t.last_hidden = time
        for t in self._tracks.values():
            hand = None if t.holder is None or hands is None else hands.get(t.holder)
            if (hand is not None and t.last_seen < time and float(np.linalg.norm(
                    np.asarray(hand, dtype=float) - t.position)) > cfg.release_m):
                t.holder = None
        for tid in [t.id for t in self._tracks.values() if time - t.last_seen > cfg.forget_s]:
            track = self._tracks.pop(tid)
            if track.name is not None:
                self._forgotten.append(track.name)
        for t in self._tracks.values():
            if t.name is None and t.hits >= cfg.min_hits:
                t.name = self._name_for(t.label)
        return self.tracks

    def _visibility(self, t: _Track, depth: DepthMap) -> Visibility:
        """Whether a track not seen in ``depth`` is out of its view, covered by
        something nearer, or in plain view (missing)."""
        T = depth.T_root_camera
        p_c = T[:3, :3].T @ (t.position - T[:3, 3])
        if p_c[2] <= 0.05:
            return "out_of_view"
        K = depth.K
        h, w = depth.shape
        u = K[0, 0] * p_c[0] / p_c[2] + K[0, 2]
        v = K[1, 1] * p_c[1] / p_c[2] + K[1, 2]
        if not (0.0 <= u < w and 0.0 <= v < h):
            return "out_of_view"
        half = max(1.0, K[0, 0] * 0.35 * float(np.max(t.dimensions)) / p_c[2])
        box = (slice(max(int(v - half), 0), min(int(v + half) + 1, h)),
               slice(max(int(u - half), 0), min(int(u + half) + 1, w)))
        z = depth.depth_m[box][depth.valid[box]]
        near_side = p_c[2] - 0.5 * float(np.max(t.dimensions))
        if len(z) and float(np.mean(z < near_side - self.config.occluder_m)) >= 0.5:
            return "occluded"
        return "missing"

    def _cloud(self, points: np.ndarray) -> np.ndarray:
        if len(points) > self.config.max_points:
            points = points[self._rng.choice(len(points), self.config.max_points,
                                             replace=False)]
        return readonly(points, np.float32)

    def _vote(self, votes: dict[str, float], o: ObjectObservation) -> dict[str, float]:
        keep = self.config.label_memory
        out = {k: v * keep for k, v in votes.items()}
        label = o.label or UNKNOWN
        out[label] = out.get(label, 0.0) + max(o.label_confidence, 0.05)
        return out

    def _start(self, o: ObjectObservation) -> None:
        t = _Track(self._next_id, None, o.position.copy(), o.dimensions.copy(),
                   o.colour.copy(), self._vote({}, o), o.in_hand_of, o.table,
                   self._cloud(o.points), 1, o.time, o.time)
        self._next_id += 1
        self._tracks[t.id] = t

    def _continue(self, t: _Track, o: ObjectObservation) -> None:
        a = self.config.smoothing
        moved = float(np.linalg.norm(o.position - t.position)) > self.config.gate_m
        a = 1.0 if moved or (o.in_hand_of != t.holder) else a
        t.position = (1 - a) * t.position + a * o.position
        t.dimensions = (1 - a) * t.dimensions + a * o.dimensions
        t.rgb = (1 - a) * t.rgb + a * o.colour
        t.votes = self._vote(t.votes, o)
        t.holder, t.table = o.in_hand_of, o.table
        t.points = self._cloud(o.points)
        t.hits += 1
        t.last_seen = max(t.last_seen, o.time)
        t.visibility = "seen"

    def _name_for(self, label: str) -> str:
        taken = {t.name for t in self._tracks.values()} | set(self._forgotten)
        base = "object" if label == UNKNOWN else label
        if base != "object" and base not in taken:
            return base
        k = 2
        while f"{base}_{k}" in taken:
            k += 1
        return f"{base}_{k}"

    @property
    def time(self) -> float:
        """The time of the last update [s] (-inf before the first)."""
        return self._time

    @property
    def tracks(self) -> tuple[TrackedObject, ...]:
        """The confirmed tracks, oldest first."""
        out = []
        for t in sorted(self._tracks.values(), key=lambda t: t.id):
            if t.name is None:
                continue
            present = self._present(t)
            out.append(TrackedObject(
                t.name, t.label, t.confidence, readonly(t.position), readonly(t.dimensions),
                colour_name(t.rgb.tolist()), readonly(np.clip(t.rgb, 0, 1)),
                self.areas.area_of(t.position), t.holder if present else None, t.table,
                present, t.hits, t.first_seen, t.last_seen, t.visibility))
        return tuple(out)

    def _present(self, t: _Track) -> bool:
        cfg = self.config
        seen = self._time - t.last_seen
        return seen <= cfg.lifetime_s or (
            self._time - t.last_hidden <= cfg.lifetime_s and seen <= cfg.occlusion_s)

    def point_cloud(self, name: str) -> np.ndarray:
        """The latest (N, 3) cloud [m], root frame, of the track called ``name``.

        Raises:
            ConfigurationError: no confirmed track has that name (the message lists them).
        """
        for t in self._tracks.values():
            if t.name == name:
                return t.points
        names = sorted(t.name for t in self._tracks.values() if t.name)
        raise ConfigurationError(f"no tracked object {name!r}; tracked: {names}")

    # ------------------------------------------------------------------ the OPC
    def write(self, opc: OPC) -> None:
        """Make the OPC say what the tracks say (one transaction)."""
        if not isinstance(opc, OPC):
            raise ConfigurationError(f"write needs an OPC, got {type(opc).__name__}")
        tracks = self.tracks
        with opc.transaction():
            for name in self._forgotten:
                if name in opc:
                    opc.delete(name, source=self.source)
            self._forgotten.clear()
            for t in tracks:
                self._write_one(opc, t)

    def _write_one(self, opc: OPC, t: TrackedObject) -> None:
        x, y, z = (float(v) for v in t.position)
        dx, dy, dz = (float(v) for v in t.dimensions)
        position, dimensions = (x, y, z), (dx, dy, dz)
        props: dict[str, PropertyValue] = {"holder": t.holder, "table": t.table,
                                           "points": len(self.point_cloud(t.name)),
                                           "visibility": t.visibility}
        if t.name not in opc:
            opc.add(Object(name=t.name, position=position, dimensions=dimensions,
                           colour=t.colour, label=t.label,
                           label_confidence=float(t.label_confidence), present=t.present,
                           area=t.area,
                           properties={k: v for k, v in props.items() if v is not None}),
                    source=self.source)
        else:
            opc.set(t.name, source=self.source, position=position, dimensions=dimensions,
                    colour=t.colour, label=t.label,
                    label_confidence=float(t.label_confidence), present=t.present,
                    area=t.area, **props)
        agent = None if t.holder is None else t.holder.split("/")[0]
        for r in opc.relations(verb="holds", object=t.name):
            if r.subject != agent:
                opc.delete(r.name, source=self.source)
        if agent is not None and agent in opc and not opc.relations(agent, "holds", t.name):
            opc.add(Relation(subject=agent, verb="holds", object=t.name, time_s=t.last_seen_s),
                    source=self.source)


@dataclass(frozen=True)
class ObjectFrame:
    """What :meth:`ObjectStage.process` found in one frame.

    Attributes:
        observations: this frame's labelled objects (in hand first, then on the tables).
        tracks: the confirmed tracks after it.
        planes: the table planes in view, by table name.
        time: the frame's time [s].
    """

    observations: tuple[ObjectObservation, ...]
    tracks: tuple[TrackedObject, ...]
    planes: dict[str, Plane] = field(default_factory=dict)
    time: float = 0.0


class ObjectStage:
    """In-hand and table extraction, recognition and tracking on one camera's frames.

    ``run(depth, image, hands, exclude)`` is the plain typed call (an :class:`ObjectFrame`);
    ``process(inputs)`` is the :class:`~pps_bt.perception.node.PerceptionStage` call the
    perception node makes each vision frame: the hands come from the skeletons (with
    their elbow where it was seen, so that the forearm is known and kept out; what a
    hand without it holds must be a known object, not ``"unknown"``), the robot's hands
    (from ``robot.hand_pose``), what the OPC says an agent holds (``holding``: the
    robot's own grip) and the people's other body parts are kept out of the tables, and
    the tracks are written to ``inputs.opc``.
    ``point_cloud(name)`` serves the grasp planner.

    Args:
        table: the table extractor (its tables are plain data).
        recogniser: labels the objects.
        in_hand: the in-hand extractor (default settings if None).
        tracker: the tracker (no areas if None).
        fixtures: volumes always kept out (the basket).
        robot_hand_radius_m: radius of the capsule kept out along each robot hand.
        held_margin_m: an object an OPC agent notes it holds (``holding``) is kept out
            as a sphere at its position, half its diagonal plus this [m] (it sits this
            far off the palm the position is written at).
    """

    def __init__(self, table: TableObjectExtractor, recogniser: Recogniser,
                 in_hand: InHandExtractor | None = None, tracker: ObjectTracker | None = None,
                 fixtures: Sequence[Volume] = (), robot_hand_radius_m: float = 0.06,
                 held_margin_m: float = 0.05) -> None:
        if not isinstance(table, TableObjectExtractor):
            raise ConfigurationError("ObjectStage needs a TableObjectExtractor")
        if not isinstance(recogniser, Recogniser):
            raise ConfigurationError("ObjectStage needs a Recogniser (a recognise method)")
        self.table = table
        self.recogniser = recogniser
        self.in_hand = in_hand or InHandExtractor()
        self.tracker = tracker or ObjectTracker()
        self.fixtures = tuple(fixtures)
        self.robot_hand_radius_m = float(robot_hand_radius_m)
        self.held_margin_m = float(held_margin_m)
        self.last: ObjectFrame | None = None

    def run(self, depth: DepthMap, image: np.ndarray, hands: Sequence[HandKeypoint] = (),
            exclude: Sequence[Volume] = (), hidden: Sequence[Volume] = ()) -> ObjectFrame:
        """One frame: objects in ``hands`` and on the tables, labelled and tracked.

        Args:
            depth: the camera's depth map.
            image: (H, W, 3) uint8 RGB of the same camera and instant.
            hands: the partners' hands (skeleton keypoints).
            exclude: volumes to keep out (robot hands, the partner's body parts); the
                stage's fixtures are added.
            hidden: those of ``exclude`` that hide what lies in them (the robot's hands:
                :meth:`ObjectTracker.update`).
        """
        volumes = (*exclude, *self.fixtures)
        # a hand whose elbow was not seen: its forearm is not known to be skin, so what
        # it holds must be something the recogniser knows
        armless = {h.holder for h in hands if h.elbow_root is None}
        held = tuple(o for o in (self._label(o, image) for o in self.in_hand.process(
                     depth, image, hands, volumes))
                     if o.in_hand_of not in armless or o.label != UNKNOWN)
        scene = self.table.process(depth, image, volumes)
        on_table = [o for o in scene.objects  # an object set down but still held: in hand
                    if all(np.linalg.norm(o.position - h.position) >= 0.05 for h in held)]
        observations = (*held, *(self._label(o, image) for o in on_table))
        tracks = self.tracker.update(observations, depth.time, depth, hidden,
                                     {f"{h.agent}/{h.hand}": h.p_root for h in hands})
        self.last = ObjectFrame(observations, tracks, scene.planes, depth.time)
        return self.last

    def _label(self, o: ObjectObservation, image: np.ndarray) -> ObjectObservation:
        r = self.recogniser.recognise(o, image)
        return replace(o, label=r.label, label_confidence=r.confidence)

    def process(self, inputs: VisionInputs) -> None:
        """The node's call: run on the inputs' left frame and depth, write the OPC.

        Without a fresh frame with depth only the tracks' lifetimes advance.
        """
        if not inputs.fresh or inputs.depth is None or inputs.left is None:
            if math.isfinite(inputs.now):
                self.tracker.update((), max(inputs.now, self.tracker.time))
                self.tracker.write(inputs.opc)
            return
        hands, exclude = [], []
        for sk in inputs.skeletons:
            agent = (inputs.agents.get(sk.person) or _agent_of(inputs.opc, sk.parts)
                     or sk.person)
            for side in ("right", "left"):
                hand = sk.parts.get(f"{side}_hand")
                if hand is None:
                    continue
                elbow = sk.parts.get(f"{side}_elbow")  # None: out of view (see run)
                hands.append(HandKeypoint(agent, f"{side}_hand", hand[0],
                                          None if elbow is None else elbow[0]))
            exclude += [Capsule.sphere(p, 0.12 if name == "head" else 0.07)
                        for name, (p, _) in sk.parts.items() if not name.endswith("_hand")]
            # the limbs between the joints too: a hand resting on a thigh does not hold it
            exclude += [Capsule(sk.parts[a][0], sk.parts[b][0], r) for a, b, r in _LIMBS
                        if a in sk.parts and b in sk.parts]
        robot_sides: tuple[Side, ...] = ("right", "left")
        robot_hands = []
        for robot_side in robot_sides:
            T = inputs.robot.hand_pose(robot_side)
            robot_hands.append(Capsule(T[:3, 3] - 0.02 * T[:3, 0], T[:3, 3] + 0.09 * T[:3, 0],
                                       self.robot_hand_radius_m))
            exclude.append(robot_hands[-1])
        # what an agent notes it holds (``holding``: the robot's own grip) sticks out of
        # its hand's capsule: a sliver of it beside the palm is no new object
        for holder in inputs.opc.agents():
            held = holder.properties.get("holding")
            thing = inputs.opc.get(held) if isinstance(held, str) and held in inputs.opc \
                else None
            if isinstance(thing, Object) and thing.position is not None:
                p = np.asarray(thing.position, dtype=float)
                size = 0.5 * float(np.linalg.norm(thing.dimensions or (0.08, 0.08, 0.08)))
                exclude.append(Capsule.sphere(p, size + self.held_margin_m))
        self.run(inputs.depth, inputs.left.image, hands, exclude, robot_hands)
        self.tracker.write(inputs.opc)

    def write(self, opc: OPC) -> None:
        """Write the tracks to the OPC (:meth:`ObjectTracker.write`)."""
        self.tracker.write(opc)

    def point_cloud(self, name: str) -> np.ndarray:
        """The latest cloud of a tracked object (:meth:`ObjectTracker.point_cloud`)."""
        return self.tracker.point_cloud(name)

    def not_seen(self) -> tuple[TrackedObject, ...]:
        """The confirmed tracks the latest frame did not see, most recently seen first,
        each with its :attr:`TrackedObject.visibility`: ``out_of_view`` (a gaze at its
        ``position`` brings it in), ``missing`` (in view, uncovered, not found: look
        again or take it as gone), ``occluded`` (wait, or look from elsewhere)."""
        unseen = [t for t in self.tracker.tracks if t.visibility != "seen"]
        return tuple(sorted(unseen, key=lambda t: -t.last_seen_s))


# (joint, joint, radius [m]) of the limbs kept out of the objects: the partner's limb
# radius (thigh and shank 0.07 m, upper arm 0.045 m) and 2 cm
_LIMBS: tuple[tuple[str, str, float], ...] = (
    ("left_hip", "left_knee", 0.09), ("right_hip", "right_knee", 0.09),
    ("left_knee", "left_ankle", 0.09), ("right_knee", "right_ankle", 0.09),
    ("left_shoulder", "left_elbow", 0.065), ("right_shoulder", "right_elbow", 0.065),
)


def _agent_of(opc: OPC, parts: Mapping[str, tuple[np.ndarray, float]]) -> str | None:
    """The stored agent whose hand is where this skeleton's hand is (the skeleton writer
    names people; this finds the name it gave)."""
    for side in ("right_hand", "left_hand"):
        if side not in parts:
            continue
        p = parts[side][0]
        for agent in opc.agents():
            bp = agent.body_parts.get(side)
            if bp is not None and np.linalg.norm(np.asarray(bp.position) - p) < 0.02:
                return agent.name
    return None
