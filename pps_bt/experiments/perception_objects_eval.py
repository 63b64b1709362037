"""Objects in the sim: the plain data the object stages need, and their measurement.

The library (:mod:`pps_bt.perception`) never sees the simulator; this module turns the
sim's props, tables, basket and areas into that plain data (:func:`catalogue`,
:func:`table_regions`, :func:`fixtures`, :func:`area_map`), builds the volumes the stage
keeps out from the sim's ground truth (:func:`robot_volumes`, :func:`partner_volumes`),
and measures the stages on seeded scenes (:func:`measure_objects`, which
``pps-bt bench perception`` calls).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import cv2
import numpy as np

from pps_bt.perception.depth_map import DepthMap, DepthSource
from pps_bt.perception.object_tracker import AreaMap, AreaRegion, ObjectStage, ObjectTracker
from pps_bt.perception.objects import (
    Box,
    Capsule,
    HandKeypoint,
    InHandConfig,
    InHandExtractor,
    TableConfig,
    TableObjectExtractor,
    TableRegion,
    Volume,
)
from pps_bt.perception.recognition import CatalogueRecogniser, KnownObject
from pps_bt.perception.rgbd import DepthCamera
from pps_bt.perception.stereo import StereoDepth
from pps_bt.sim import BASKET, PROPS, TABLE_TOP_Z, TABLES, World, WorldConfig, motion

__all__ = ["area_map", "catalogue", "fixtures", "hand_keypoint", "measure_objects",
           "object_stage", "oracle_depth", "partner_volumes", "robot_volumes",
           "table_regions"]

TABLE_GAZE = (-0.33, 0.10, -0.10)
"""Where the robot looks to see Table 2 and its props [m]."""


def catalogue(props: Sequence[str] | None = None) -> tuple[KnownObject, ...]:
    """The sim's props as known objects (name, colour, size)."""
    names = list(PROPS) if props is None else list(props)
    return tuple(KnownObject(n, PROPS[n].rgba[:3], PROPS[n].dimensions) for n in names)


def table_regions() -> tuple[TableRegion, ...]:
    """The sim's tables as plain data."""
    return tuple(TableRegion(t.name, t.center, t.half, TABLE_TOP_Z) for t in TABLES.values())


def fixtures(margin_m: float = 0.01) -> tuple[Box, ...]:
    """The basket on Table 2, kept out of the objects."""
    (bx, by), (hx, hy, hz) = BASKET["center"], BASKET["half"]
    return (Box(np.array([bx, by, TABLE_TOP_Z + hz]),
                np.array([hx, hy, hz]) + margin_m),)


def area_map() -> AreaMap:
    """Areas of the scene: the far strip of Table 2 and the space above it where hands
    meet is ``shared``, the rest of Table 2 the robot's, Table 1 the partner's."""
    t2, t1 = TABLES["table2"], TABLES["table1"]
    x_far = t2.center[0] - t2.half[0]  # the partner's edge of Table 2
    return AreaMap((
        AreaRegion("shared", (x_far - 0.25, -0.45, TABLE_TOP_Z - 0.05),
                   (x_far + 0.08, 0.55, 0.60)),
        AreaRegion("robot", (x_far, t2.center[1] - t2.half[1], TABLE_TOP_Z - 0.05),
                   (t2.center[0] + t2.half[0], t2.center[1] + t2.half[1], 0.60)),
        AreaRegion("human", (t1.center[0] - t1.half[0], t1.center[1] - t1.half[1],
                             TABLE_TOP_Z - 0.05),
                   (t1.center[0] + t1.half[0], t1.center[1] + t1.half[1], 0.60)),
    ))


def object_stage(stride: int = 2) -> ObjectStage:
    """The object stage for the sim's scene."""
    return ObjectStage(TableObjectExtractor(table_regions(), TableConfig(stride=stride)),
                       CatalogueRecogniser(catalogue()),
                       InHandExtractor(InHandConfig(stride=stride)),
                       ObjectTracker(area_map()), fixtures())


def robot_volumes(world: World, radius_m: float = 0.06) -> list[Capsule]:
    """The robot's hands (palm to fingertips) as volumes to keep out."""
    out = []
    sides: tuple[Literal["right", "left"], ...] = ("right", "left")
    for side in sides:
        T = world.hand_pose(side)
        out.append(Capsule(T[:3, 3] - 0.02 * T[:3, 0], T[:3, 3] + 0.09 * T[:3, 0], radius_m))
    return out


def partner_volumes(world: World, margin_m: float = 0.03) -> list[Capsule]:
    """The partner's body parts other than the hands (ground truth) as spheres."""
    return [Capsule.sphere(p, r + margin_m) for name, (p, r) in world.human.parts().items()
            if not name.endswith("_hand")]


def hand_keypoint(world: World, side: str = "right", agent: str = "partner") -> HandKeypoint:
    """The partner's hand and elbow from the ground truth (what the skeleton gives)."""
    parts = world.human.parts()
    return HandKeypoint(agent, f"{side}_hand", parts[f"{side}_hand"][0],
                        parts[f"{side}_elbow"][0])


def oracle_depth(world: World, camera: str = "left_eye") -> tuple[DepthMap, np.ndarray]:
    """The renderer's depth of a camera as a depth map, and its image."""
    f = world.camera(camera, depth=True)
    assert f.depth is not None
    return DepthMap.from_depth(f, f.depth, np.isfinite(f.depth), "oracle"), np.asarray(f.image)


def _settle(world: World, steps: int) -> None:
    for _ in range(steps):
        world.step()


_MIN_VISIBLE_PX = 150
"""A prop is a target when at least this many of its pixels show in the left eye (at
320 x 240: a sixth of a ladybug 0.6 m away)."""

_MATCH_M = 0.05
"""An object within this of a prop's true centre [m] is that prop found."""

PLACES = ("table", "hand")
DEPTH_SOURCES = ("oracle", "rgbd", "stereo")
MISS_CAUSES = ("merged", "position_off", "no_depth", "image_edge", "occluded_by_robot",
               "small", "hand_out_of_view", "not_extracted")
"""Why a target was missed, the first that applies: its pixels went into an object
matched to another prop (``merged``) or into one more than 5 cm off (``position_off``);
the depth source left under a quarter of its pixels valid (``no_depth``); its
silhouette touches the image's edge; the robot's own body borders it; fewer than 400 of
its pixels show; the hand holding it projects out of the image; none of these."""


def _owners(world: World) -> dict[int, str]:
    """Geom id -> ``prop name``, ``"robot"`` or ``"human"`` (ground truth)."""
    m = world.model
    out: dict[int, str] = {}
    props = set(world.prop_names)
    for g in range(m.ngeom):
        body = m.body(int(m.geom_bodyid[g])).name
        root = body.split("/")[0]
        if root in props:
            out[g] = root
        elif body.startswith("icub/"):
            out[g] = "robot"
        elif body.startswith("human_"):
            out[g] = "human"
    return out


def _masks(world: World, owners: dict[int, str]) -> dict[str, np.ndarray]:
    """(H, W) bool pixel mask of each prop and of the robot in the left eye."""
    seg = world.render("icub/left_eye", segmentation=True)
    geom = np.where(seg[..., 1] == 5, seg[..., 0], -1)  # mjOBJ_GEOM
    out: dict[str, np.ndarray] = {}
    for name in (*world.prop_names, "robot"):
        ids = [g for g, o in owners.items() if o == name]
        out[name] = np.isin(geom, ids)
    return out


def _cause(mask: np.ndarray, robot: np.ndarray, valid: np.ndarray,
           objects: Sequence[Any], matched_to: dict[int, str], name: str,
           points_root: np.ndarray) -> str:
    """Why the target ``name`` (its pixel ``mask``, its pixels' points ``pts``) was
    missed (:data:`MISS_CAUSES`)."""
    from scipy.spatial import cKDTree

    pts = points_root[mask & valid]
    sample = pts[:: max(1, len(pts) // 200)]
    for k, o in enumerate(objects):
        if len(sample) and len(o.points):
            d, _ = cKDTree(o.points).query(sample, k=1, distance_upper_bound=0.01)
            if float(np.isfinite(d).mean()) >= 0.3:
                return "merged" if matched_to.get(k, name) != name else "position_off"
    if int((mask & valid).sum()) < 0.25 * int(mask.sum()):
        return "no_depth"
    v, u = np.nonzero(mask)
    h, w = mask.shape
    if len(u) and (u.min() <= 1 or v.min() <= 1 or u.max() >= w - 2 or v.max() >= h - 2):
        return "image_edge"
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    if (grown & robot).any():
        return "occluded_by_robot"
    if int(mask.sum()) < 400:
        return "small"
    return "not_extracted"


class _Tally:
    """Counts and errors per (prop, place) of one configuration."""

    def __init__(self) -> None:
        self.targets: dict[tuple[str, str], int] = {}
        self.found: dict[tuple[str, str], int] = {}
        self.errors: dict[str, list[float]] = {p: [] for p in PLACES}
        self.labels: dict[str, list[bool]] = {p: [] for p in PLACES}
        self.detections: dict[str, int] = {p: 0 for p in PLACES}
        self.false: dict[str, int] = {p: 0 for p in PLACES}
        self.causes: dict[str, int] = {c: 0 for c in MISS_CAUSES}
        self.time: list[float] = []

    def target(self, prop: str, place: str, found: bool) -> None:
        key = (prop, place)
        self.targets[key] = self.targets.get(key, 0) + 1
        self.found[key] = self.found.get(key, 0) + int(found)

    def summary(self, timing: bool) -> dict[str, float]:
        """Flat metrics (units in the names): recall, precision, label accuracy and
        position error overall and per place, recall per prop and place, the miss
        causes; ``timing`` adds the extraction times. Only finite figures."""
        out: dict[str, float] = {}

        def pct(num: float, den: float) -> float:
            return 100.0 * num / den if den else float("nan")

        def stat(a: list[float], q: float) -> float:
            return float(np.percentile(a, q)) if a else float("nan")

        all_t = sum(self.targets.values())
        all_f = sum(self.found.values())
        out["recall_pct"] = pct(all_f, all_t)
        dets = sum(self.detections.values())
        out["precision_pct"] = pct(dets - sum(self.false.values()), dets)
        out["false_objects_count"] = float(sum(self.false.values()))
        labels = [x for p in PLACES for x in self.labels[p]]
        out["label_accuracy_pct"] = pct(sum(labels), len(labels))
        for place in PLACES:
            t = sum(v for (_, pl), v in self.targets.items() if pl == place)
            f = sum(v for (_, pl), v in self.found.items() if pl == place)
            out[f"{place}_recall_pct"] = pct(f, t)
            out[f"{place}_precision_pct"] = pct(self.detections[place] - self.false[place],
                                                self.detections[place])
            out[f"{place}_label_accuracy_pct"] = pct(sum(self.labels[place]),
                                                     len(self.labels[place]))
            out[f"{place}_targets_count"] = float(t)
            e = self.errors[place]
            out[f"{place}_position_error_median_m"] = stat(e, 50)
            out[f"{place}_position_error_p95_m"] = stat(e, 95)
            out[f"{place}_position_error_max_m"] = max(e) if e else float("nan")
        for (prop, place), t in sorted(self.targets.items()):
            out[f"{place}_{prop}_recall_pct"] = pct(self.found[(prop, place)], t)
        for cause, n in self.causes.items():
            out[f"missed_{cause}_count"] = float(n)
        if timing:
            out["extraction_ms"] = 1e3 * float(np.median(self.time)) if self.time else 0.0
            out["extraction_p95_ms"] = (1e3 * float(np.percentile(self.time, 95))
                                        if self.time else 0.0)
        # a figure with nothing to measure (no target in the hand found) is left out:
        # the bench's numbers are finite
        return {k: v for k, v in out.items() if np.isfinite(v)}


def _hold(world: World, prop: str) -> None:
    """Put ``prop`` upright on the partner's right palm and weld it there, as
    ``WorldConfig(partner_holds=prop)`` does at reset (one world serves every prop)."""
    hand, radius = world.human.parts()["right_hand"]
    lift = 0.7 * radius + PROPS[prop].dimensions[2] / 2 + 0.002
    world.set_prop_pose(prop, np.asarray(hand) + np.array([0.0, 0.0, lift]))
    world.partner_grab(prop, "right")


def _frames(world: World, sources: dict[str, DepthSource]
            ) -> dict[str, tuple[DepthMap, np.ndarray]]:
    """Each depth source's map of this instant (the renderer's own for ``oracle``)."""
    left = world.camera("left_eye", depth=True)
    right = world.camera("right_eye")
    assert left.depth is not None
    out = {"oracle": (DepthMap.from_depth(left, left.depth, np.isfinite(left.depth),
                                          "oracle"), np.asarray(left.image))}
    for name, source in sources.items():
        out[name] = (source.process(left, right), np.asarray(left.image))
    return out


def _match(objects: Sequence[Any], world: World, targets: Sequence[str]
           ) -> tuple[dict[str, int], dict[int, str], list[int]]:
    """Greedy nearest matching of objects to target props within :data:`_MATCH_M`:
    (prop -> object index, object index -> prop, indices of the false objects: matched
    to no target, a second object of one prop included, and near no prop that is not a
    target)."""
    truth = {n: world.prop_pose(n)[:3, 3] for n in world.prop_names}
    pairs = sorted((float(np.linalg.norm(truth[n] - o.position)), k, n)
                   for k, o in enumerate(objects) for n in targets)
    found: dict[str, int] = {}
    matched: dict[int, str] = {}
    for d, k, n in pairs:
        if d <= _MATCH_M and n not in found and k not in matched:
            found[n], matched[k] = k, n
    others = [p for n, p in truth.items() if n not in targets]  # too little of them shows
    false = [k for k, o in enumerate(objects) if k not in matched
             and all(float(np.linalg.norm(p - o.position)) > _MATCH_M for p in others)]
    return found, matched, false


def measure_objects(quick: bool = True, seed: int = 0
                    ) -> tuple[dict[str, float], dict[str, float]]:
    """Object extraction on seeded sim scenes, with the renderer's depth, a depth camera
    and stereo.

    Table scenes: ``World(WorldConfig(seed=s))`` for ``s = seed, seed + 1, ...``, the
    robot looking at Table 2 (:data:`TABLE_GAZE`); every prop with at least 150 pixels in
    the left eye (segmentation, ground truth) is a target. In-hand scenes: the partner
    holds each prop (placed on the palm as ``partner_holds`` does) and offers it at a seeded point
    (``motion.offer``); the robot looks at the hand; the hand keypoint is the ground
    truth's. An object within 5 cm of a target's true bounding-box centre finds it
    (greedy, nearest first); one within 5 cm of no prop is false. Each missed target is
    given its cause (:data:`MISS_CAUSES`).

    Returns:
        (metrics, baseline): the stage as configured (stride 2) on the renderer's depth,
        with ``rgbd_`` and ``stereo_`` copies of the headline figures; the baseline is
        the same stage at full resolution (stride 1) on the renderer's depth. Flat
        ``name -> number`` with units in the names.
    """
    rng = np.random.default_rng(seed)
    n_table = 4 if quick else 12
    offers = 1 if quick else 3
    configs = [("oracle", 2), ("rgbd", 2), ("stereo", 2), ("oracle", 1)]
    tallies = {c: _Tally() for c in configs}
    stages = {s: (TableObjectExtractor(table_regions(), TableConfig(stride=s)),
                  InHandExtractor(InHandConfig(stride=s))) for s in (2, 1)}
    sources: dict[str, DepthSource] = {"rgbd": DepthCamera(), "stereo": StereoDepth()}
    recogniser = CatalogueRecogniser(catalogue())

    def timed(fn: Callable[[], Any], tally: _Tally, times: bool) -> Any:
        t0 = time.process_time()
        out = fn()
        if times:
            tally.time.append(time.process_time() - t0)
        return out

    world = World(WorldConfig(seed=seed))
    owners = _owners(world)
    for k in range(n_table):
        world.reset(seed=seed + k)
        world.set_gaze(TABLE_GAZE)
        _settle(world, 25)
        masks = _masks(world, owners)
        targets = [n for n in world.prop_names if int(masks[n].sum()) >= _MIN_VISIBLE_PX]
        excl: list[Volume] = [*robot_volumes(world), *partner_volumes(world), *fixtures()]
        frames = _frames(world, sources)
        for (source, s), r in tallies.items():
            depth, image = frames[source]
            table, _ = stages[s]
            scene = timed(lambda: table.process(depth, image, excl),  # noqa: B023
                          r, source == "oracle")
            objects = scene.objects
            found, matched, false = _match(objects, world, targets)
            r.detections["table"] += len(objects)
            r.false["table"] += len(false)
            for n in targets:
                r.target(n, "table", n in found)
                if n in found:
                    o = objects[found[n]]
                    r.errors["table"].append(
                        float(np.linalg.norm(world.prop_pose(n)[:3, 3] - o.position)))
                    r.labels["table"].append(recogniser.recognise(o).label == n)
                else:
                    r.causes[_cause(masks[n], masks["robot"], depth.valid, objects, matched,
                                    n, depth.points_root)] += 1
    for prop in PROPS:
        world.reset(seed=seed)
        _hold(world, prop)
        for _ in range(offers):
            target = (float(rng.uniform(-0.50, -0.42)), float(rng.uniform(-0.05, 0.20)),
                      float(rng.uniform(0.02, 0.15)))
            world.human.play(motion.offer(target, start=world.time + 0.1, speed=0.4))
            _settle(world, 60)
            world.set_gaze(world.human.parts()["right_hand"][0])
            _settle(world, 40)
            masks = _masks(world, owners)
            if int(masks[prop].sum()) < _MIN_VISIBLE_PX:
                continue
            hand = hand_keypoint(world)
            frames = _frames(world, sources)
            for (source, s), r in tallies.items():
                depth, image = frames[source]
                _, in_hand = stages[s]
                held = timed(lambda: in_hand.process(  # noqa: B023
                    depth, image, [hand], robot_volumes(world)),  # noqa: B023
                    r, source == "oracle")
                found, matched, false = _match(held, world, [prop])
                r.detections["hand"] += len(held)
                r.false["hand"] += len(false)
                r.target(prop, "hand", prop in found)
                if prop in found:
                    o = held[found[prop]]
                    r.errors["hand"].append(
                        float(np.linalg.norm(world.prop_pose(prop)[:3, 3] - o.position)))
                    r.labels["hand"].append(recogniser.recognise(o).label == prop)
                elif in_hand.box(depth, hand) is None:
                    r.causes["hand_out_of_view"] += 1
                else:
                    r.causes[_cause(masks[prop], masks["robot"], depth.valid, held,
                                    matched, prop, depth.points_root)] += 1
        world.partner_release(prop, "right")
    world.close()

    metrics = tallies[("oracle", 2)].summary(timing=True)
    for source in ("rgbd", "stereo"):
        metrics.update({f"{source}_{k}": v
                        for k, v in tallies[(source, 2)].summary(timing=False).items()})
    baseline = tallies[("oracle", 1)].summary(timing=True)
    return metrics, baseline
