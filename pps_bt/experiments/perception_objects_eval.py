"""Objects in the sim: the plain data the object stages need, and their measurement.

The library (:mod:`pps_bt.perception`) never sees the simulator; this module turns the
sim's props, tables, basket and areas into that plain data (:func:`catalogue`,
:func:`table_regions`, :func:`fixtures`, :func:`area_map`), builds the volumes the stage
keeps out from the sim's ground truth (:func:`robot_volumes`, :func:`partner_volumes`),
and measures the stages on seeded scenes (:func:`measure_objects`, which
``pps-bt bench perception`` calls).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np

from pps_bt.perception.depth_map import DepthMap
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


def _visible_props(world: World, depth: DepthMap, min_pixels: int = 150) -> list[str]:
    """Props on the tables whose surface is in the depth map, seen unoccluded (its
    pixels' points lie within 1 cm of its geometry's bounding sphere, counted)."""
    out = []
    pts = depth.points_root[depth.valid]
    for name in world.prop_names:
        p = world.prop_pose(name)[:3, 3]
        r = 0.5 * float(np.linalg.norm(PROPS[name].dimensions))
        if int((np.linalg.norm(pts - p, axis=1) < r).sum()) >= min_pixels:
            out.append(name)
    return out


def measure_objects(quick: bool = True, seed: int = 0
                    ) -> tuple[dict[str, float], dict[str, float]]:
    """Object extraction on seeded sim scenes, with the oracle depth.

    Table scenes: ``World(WorldConfig(seed=s))``, the robot looking at Table 2; every
    prop resting on the table and in view (unoccluded) is a target. In-hand scenes: the
    partner holds each prop (``partner_holds``) and offers it at a seeded point
    (``motion.offer``); the robot looks at the hand; the hand keypoint is the ground
    truth's. Errors are to the props' true bounding-box centres.

    Returns:
        (metrics, baseline): the stage as configured (stride 2) and the same stage at
        full resolution (stride 1), flat ``name -> number`` with units in the names.
    """
    rng = np.random.default_rng(seed)
    n_table = 3 if quick else 10
    held_props = ["duck", "ladybug"] if quick else list(PROPS)
    results: dict[int, dict[str, Any]] = {
        stride: {"table_err": [], "hand_err": [], "labels": [], "time": [], "missed": 0,
                 "false": 0, "table_targets": 0, "hand_targets": 0}
        for stride in (2, 1)}
    stages = {s: (TableObjectExtractor(table_regions(), TableConfig(stride=s)),
                  InHandExtractor(InHandConfig(stride=s))) for s in (2, 1)}
    recogniser = CatalogueRecogniser(catalogue())
    repeat = 3 if quick else 5

    def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
        times, out = [], None
        for _ in range(repeat):
            t0 = time.process_time()
            out = fn()
            times.append(time.process_time() - t0)
        return out, float(np.median(times))

    world = World(WorldConfig(seed=seed))
    for k in range(n_table):
        world.reset(seed=seed + k)
        world.set_gaze(TABLE_GAZE)
        _settle(world, 25)
        depth, image = oracle_depth(world)
        targets = _visible_props(world, depth)
        excl: list[Volume] = [*robot_volumes(world), *partner_volumes(world), *fixtures()]
        for s, (table, _) in stages.items():
            r = results[s]
            scene, dt = timed(lambda: table.process(depth, image, excl))  # noqa: B023
            r["time"].append(dt)
            r["table_targets"] += len(targets)
            matched = set()
            for o in scene.objects:
                truth = {n: float(np.linalg.norm(world.prop_pose(n)[:3, 3] - o.position))
                         for n in targets}
                best = min(truth, key=truth.__getitem__) if truth else None
                if best is None or truth[best] > 0.05 or best in matched:
                    r["false"] += 1
                    continue
                matched.add(best)
                r["table_err"].append(truth[best])
                r["labels"].append(recogniser.recognise(o).label == best)
            r["missed"] += len(set(targets) - matched)
    world.close()
    for prop in held_props:
        world = World(WorldConfig(seed=seed, partner_holds=prop))
        target = (float(rng.uniform(-0.50, -0.42)), float(rng.uniform(-0.05, 0.20)),
                  float(rng.uniform(0.02, 0.15)))
        world.human.play(motion.offer(target, start=0.1, speed=0.4))
        _settle(world, 60)
        world.set_gaze(world.human.parts()["right_hand"][0])
        _settle(world, 40)
        depth, image = oracle_depth(world)
        hand = hand_keypoint(world)
        truth_p = world.prop_pose(prop)[:3, 3]
        for s, (_, in_hand) in stages.items():
            r = results[s]
            held, dt = timed(lambda: in_hand.process(  # noqa: B023
                depth, image, [hand], robot_volumes(world)))  # noqa: B023
            r["time"].append(dt)
            r["hand_targets"] += 1
            if not held:
                r["missed"] += 1
                continue
            err = float(np.linalg.norm(held[0].position - truth_p))
            if err > 0.05:
                r["false"] += 1
                r["missed"] += 1
                continue
            r["hand_err"].append(err)
            r["labels"].append(recogniser.recognise(held[0]).label == prop)
        world.close()

    def summary(r: dict[str, Any]) -> dict[str, float]:
        table, hand = np.asarray(r["table_err"]), np.asarray(r["hand_err"])
        targets = r["table_targets"] + r["hand_targets"]

        def stat(a: np.ndarray, q: float | None = None) -> float:
            if not len(a):
                return float("nan")
            return float(np.median(a) if q is None else np.percentile(a, q))

        return {
            "extraction_ms": 1e3 * float(np.median(r["time"])),
            "extraction_p95_ms": 1e3 * float(np.percentile(r["time"], 95)),
            "table_position_error_median_m": stat(table),
            "table_position_error_p95_m": stat(table, 95),
            "table_position_error_max_m": float(table.max()) if len(table) else float("nan"),
            "hand_position_error_median_m": stat(hand),
            "hand_position_error_max_m": float(hand.max()) if len(hand) else float("nan"),
            "label_accuracy_pct": 100.0 * float(np.mean(r["labels"])) if r["labels"] else 0.0,
            "recall_pct": 100.0 * (1.0 - r["missed"] / targets) if targets else 0.0,
            "false_objects_count": float(r["false"]),
            "table_targets_count": float(r["table_targets"]),
            "hand_targets_count": float(r["hand_targets"]),
        }

    metrics, baseline = summary(results[2]), summary(results[1])
    metrics["load_average_1min"] = float(os.getloadavg()[0])
    return metrics, baseline
