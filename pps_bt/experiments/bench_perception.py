"""``pps-bt bench perception``: people perception, per stage and end to end, and its accuracy.

Seeded scenes in the simulated world (the partner sitting, standing 0.9-1.5 m away,
offering, interfering with the left hand and leaning in), the robot looking at the
partner's chest. At every vision frame the perception node runs on the robot's eyes
(the stand-in keypoint detector on the ground truth, lifted on the renderer's depth) and
writes the OPC; what the OPC then holds is compared with the ground truth of that
instant:

* 3D error per body part (median, p95) [m];
* joint-angle RMSE of the shoulders and elbows (thesis §3.3.1: the relative angle of two
  successive limbs) [rad; degrees in ``config``];
* recall of the visible parts (in the image 8 px or more from its edge, not hidden
  behind something nearer) and false parts (a part written while clearly hidden or out
  of view, or more than 20 cm from the truth);
* time per stage at 320 x 240 (rendering apart) and end-to-end frames per second.

Each depth source has its own node on the same frames (:class:`SharedFrames` renders each
eye once per instant for all of them): the renderer's depth (the unprefixed metrics, the
lifting's own accuracy), the depth camera (``rgbd_*``, :class:`DepthCamera`) and stereo
(``stereo_*``, :class:`StereoDepth` on both eyes). Baselines in the same process on the
same frames: the published recipe (plain window mean, no surface offset) and the oracle
source (the fast mode). The depth maps' own errors
(``perception_depth_eval.measure_depth``), the objects
(``perception_objects_eval.measure_objects``) and the learned detector and recogniser on
held-out data (``learned_perception_eval.measure_learned``, ``learned_*``) are merged in.
"""

from __future__ import annotations

import importlib
import os
import time
from collections import Counter
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pps_bt.knowledge import OPC, Agent
from pps_bt.perception import (
    DepthCamera,
    DepthCameraConfig,
    DepthSource,
    KeypointDetector,
    KeypointSkeletons,
    NodeConfig,
    OracleSkeletons,
    PerceptionNode,
    ProjectedKeypoints,
    RendererDepth,
    SkeletonConfig,
    SkeletonLifter,
    StereoDepth,
    VisionInputs,
)
from pps_bt.perception.learned.detector import LearnedKeypoints
from pps_bt.pps import Stimulus
from pps_bt.robot.backend import CameraFrame

__all__ = [
    "WRIST_FRACTION",
    "SCENES",
    "keypoint_truth",
    "part_truth",
    "visibility",
    "joint_angles",
    "agent_parts",
    "world_clock",
    "evaluate_scenes",
    "gaze_point",
    "script_scene",
    "SharedFrames",
    "DEPTH_SOURCES",
    "PERCEPTION_MODES",
    "partner_perception",
    "LookAtHead",
    "partner_stimuli",
    "run",
]

WRIST_FRACTION = 0.8
"""The wrist keypoint lies this far from the elbow to the hand centre (the lifting's
``hand_extrapolation`` of 0.25 puts the hand back at the centre)."""

_ARM_PARTS = ("shoulder", "elbow", "hand")
SCENES: tuple[str, ...] = ("sitting", "standing", "offering", "interfering", "far")


def _rgbd(seed: int) -> DepthSource:
    return DepthCamera(DepthCameraConfig(seed=seed))


DEPTH_SOURCES: dict[str, tuple[Callable[[int], DepthSource], bool]] = {
    "renderer": (lambda seed: RendererDepth(), False),
    "rgbd": (_rgbd, False),
    "stereo": (lambda seed: StereoDepth(), True),
}
"""name -> (seed -> depth source, whether it needs the right eye)."""


class SharedFrames:
    """A world seen by several nodes: each eye rendered once per instant for all of them.

    Everything but :meth:`camera` is the world's own; a frame with depth also serves a
    request without it.
    """

    def __init__(self, world: Any) -> None:
        self._world = world
        self._time = float("nan")
        self._frames: dict[str, CameraFrame] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self._world, name)

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        t = float(self._world.time)
        if t != self._time:
            self._time, self._frames = t, {}
        got = self._frames.get(name)
        if got is None or (depth and got.depth is None):
            got = self._frames[name] = self._world.camera(name, depth=depth)
        return got


def part_truth(parts: Mapping[str, tuple[np.ndarray, float]]) -> dict[str, np.ndarray]:
    """The sim's ground truth (``world.human.parts()``) as ``part -> p_root`` for the OPC's
    body-part names (``hip_center`` is not one)."""
    from pps_bt.knowledge import BODY_PART_NAMES

    return {n: np.asarray(p, dtype=float) for n, (p, _) in parts.items() if n in BODY_PART_NAMES}


def keypoint_truth(parts: Mapping[str, tuple[np.ndarray, float]]) -> dict[str, np.ndarray]:
    """The sim's ground truth as the 2D detector's keypoints: hands become wrists."""
    out = part_truth(parts)
    for side in ("left", "right"):
        hand, elbow = out.pop(f"{side}_hand"), out[f"{side}_elbow"]
        out[f"{side}_wrist"] = elbow + WRIST_FRACTION * (hand - elbow)
    return out


def _keypoint_of(part: str) -> str:
    return part.replace("_hand", "_wrist")


def visibility(frame: CameraFrame, keypoints: Mapping[str, np.ndarray],
               human_pixels: np.ndarray, border_px: float = 8.0, margin_m: float = 0.10,
               hidden_m: float = 0.25) -> dict[str, str]:
    """``keypoint -> "visible" | "hidden" | "ambiguous"`` in a frame with depth.

    Visible: in the image at least ``border_px`` from its edge, the pixel is the person
    (``human_pixels`` (H, W) bool, from segmentation) and its depth is not nearer than the
    keypoint by more than ``margin_m``. Hidden: out of the image or behind something nearer
    by more than ``hidden_m``. Anything else is ambiguous (counted in neither).
    """
    assert frame.depth is not None
    h, w = frame.depth.shape
    T = frame.T_root_camera
    out = {}
    for name, p in keypoints.items():
        uv = frame.project(p)
        z = float((p - T[:3, 3]) @ T[:3, 2])
        if not np.isfinite(uv).all() or not (0 <= uv[0] < w and 0 <= uv[1] < h):
            out[name] = "hidden"
            continue
        u, v = int(round(uv[0])), int(round(uv[1]))
        u, v = min(max(u, 0), w - 1), min(max(v, 0), h - 1)
        d = float(frame.depth[v, u])
        inner = border_px <= uv[0] <= w - 1 - border_px and border_px <= uv[1] <= h - 1 - border_px
        if d < z - hidden_m:
            out[name] = "hidden"
        elif inner and human_pixels[v, u] and d >= z - margin_m:
            out[name] = "visible"
        else:
            out[name] = "ambiguous"
    return out


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def joint_angles(parts: Mapping[str, Any]) -> dict[str, float]:
    """Shoulder and elbow angles [rad] between successive limbs (thesis §3.3.1): shoulder
    = (shoulder centre -> shoulder) vs (shoulder -> elbow); elbow = upper arm vs forearm.
    Only the angles whose three points are all in ``parts`` (name -> (3,) point)."""
    p = {k: np.asarray(v, dtype=float) for k, v in parts.items()}
    out = {}
    for side in ("left", "right"):
        s, e, h = (p.get(f"{side}_{k}") for k in _ARM_PARTS)
        c = p.get("shoulder_center")
        if c is not None and s is not None and e is not None:
            out[f"{side}_shoulder"] = _angle(s - c, e - s)
        if s is not None and e is not None and h is not None:
            out[f"{side}_elbow"] = _angle(e - s, h - e)
    return out


@dataclass
class _Accuracy:
    errors: dict[str, list[float]]
    angle_errors: list[float]
    visible: int = 0
    recalled: int = 0
    false_parts: int = 0
    ambiguous: int = 0
    reported: int = 0

    @classmethod
    def new(cls) -> _Accuracy:
        return cls({}, [])

    def add(self, reported: Mapping[str, np.ndarray], truth: Mapping[str, np.ndarray],
            vis: Mapping[str, str]) -> None:
        for part, p_true in truth.items():
            state = vis.get(_keypoint_of(part), "hidden")
            got = reported.get(part)
            if state == "visible":
                self.visible += 1
                self.recalled += int(got is not None)
            elif state == "ambiguous":
                self.ambiguous += 1
            if got is None:
                continue
            self.reported += 1
            err = float(np.linalg.norm(got - p_true))
            if state == "hidden" or err > 0.20:
                self.false_parts += 1
            if state != "hidden":
                self.errors.setdefault(part, []).append(err)
        a_true, a_got = joint_angles(truth), joint_angles(reported)
        self.angle_errors.extend(a_got[k] - a_true[k] for k in a_got if k in a_true)

    def metrics(self, prefix: str = "") -> dict[str, float]:
        every = [e for v in self.errors.values() for e in v]
        out: dict[str, float] = {}
        if every:
            out[f"{prefix}keypoint_median_m"] = float(np.median(every))
            out[f"{prefix}keypoint_p95_m"] = float(np.percentile(every, 95))
        if self.angle_errors:
            out[f"{prefix}joint_angle_rmse_rad"] = float(
                np.sqrt(np.mean(np.square(self.angle_errors))))
        out[f"{prefix}recall_pct"] = 100.0 * self.recalled / max(self.visible, 1)
        out[f"{prefix}false_parts_count"] = float(self.false_parts)
        out[f"{prefix}visible_parts_count"] = float(self.visible)
        if not prefix:
            out["ambiguous_parts_count"] = float(self.ambiguous)
            for part, errs in sorted(self.errors.items()):
                out[f"{part}_median_m"] = float(np.median(errs))
                out[f"{part}_p95_m"] = float(np.percentile(errs, 95))
        return out


def script_scene(world: Any, scene: str, rng: np.random.Generator) -> float:
    """Script one scene on a freshly reset world; returns its duration [s]."""
    from pps_bt.sim import motion

    h = world.human
    if scene == "standing":
        x, y = float(rng.uniform(-1.5, -0.9)), float(rng.uniform(-0.2, 0.2))
        h.play(motion.walk_to(x, y, 0.0, speed=3.0, start=0.0))
        h.play(motion.move_hand("right", (x + 0.35, y - 0.15, 0.25), start=0.8))
        return 2.2
    if scene == "offering":
        target = (float(rng.uniform(-0.50, -0.40)), float(rng.uniform(0.0, 0.2)),
                  float(rng.uniform(0.05, 0.15)))
        h.play(motion.offer(target, start=0.2, speed=0.4))
        return 2.5
    if scene == "far":
        x, y = float(rng.uniform(-1.9, -1.6)), float(rng.uniform(-0.25, 0.25))
        h.play(motion.walk_to(x, y, 0.0, speed=3.0, start=0.0))
        return 2.0
    if scene == "interfering":
        target = (float(rng.uniform(-0.40, -0.32)), float(rng.uniform(0.10, 0.20)),
                  float(rng.uniform(0.10, 0.16)))
        h.play(motion.block_with_left_hand(target, start=0.2, hold=1.0))
        h.play(motion.lean_head_in((-0.62, float(rng.uniform(-0.1, 0.1)), 0.35), start=0.5))
        return 2.5
    return 1.5  # sitting: the partner rests at the table


def gaze_point(world: Any) -> np.ndarray:
    """Where the robot looks: 10 cm below the partner's shoulder centre (head, hands and
    hips of a seated partner in view)."""
    return np.asarray(world.human.parts()["shoulder_center"][0] - (0.0, 0.0, 0.10))


def world_clock(world: Any) -> Callable[[], float]:
    """The world's simulated clock, for an OPC."""
    return lambda: float(world.time)


def agent_parts(opc: OPC, name: str) -> dict[str, np.ndarray]:
    """``part -> position`` of an agent in the OPC (empty when it is not there)."""
    if name not in opc:
        return {}
    agent = opc.get(name)
    assert isinstance(agent, Agent)
    return {n: np.asarray(bp.position) for n, bp in agent.body_parts.items()}


def _human_geoms(world: Any) -> np.ndarray:
    m = world.model
    return np.array([i for i in range(m.ngeom) if m.geom(i).name.startswith("human_")])


def evaluate_scenes(quick: bool, seed: int, trials: int | None = None,
                    config: SkeletonConfig | None = None,
                    variants: Mapping[str, SkeletonConfig] | None = None,
                    depths: tuple[str, ...] = ("renderer",),
                    detector: str = "stand-in") -> dict[str, Any]:
    """Run the scenes, one node per depth source (:data:`DEPTH_SOURCES`, the first is the
    main one) on every vision frame; accuracy and stage timings per source.

    ``detector``: ``"stand-in"`` (:class:`ProjectedKeypoints` on the ground truth) or
    ``"learned"`` (the shipped network, :class:`LearnedKeypoints`, on the eye image).
    """
    if detector not in ("stand-in", "learned"):
        raise ValueError(f"detector {detector!r}: 'stand-in' or 'learned'")
    from pps_bt.sim import World, WorldConfig

    unknown = [d for d in depths if d not in DEPTH_SOURCES]
    if unknown or not depths:
        raise ValueError(f"depth sources {list(depths)}: known {sorted(DEPTH_SOURCES)}")
    reps = trials if trials is not None else (1 if quick else 3)
    rng = np.random.default_rng(seed)
    worlds = {
        "seated": World(WorldConfig(seed=seed)),
        "standing": World(WorldConfig(seed=seed, partner_seated=False,
                                      partner_start=(-1.3, 0.0, 0.0))),
    }
    accs = {d: _Accuracy.new() for d in depths}
    extra = {name: _Accuracy.new() for name in (variants or {})}
    oracle_acc = _Accuracy.new()
    timings: dict[str, dict[str, list[float]]] = {d: {} for d in depths}
    failures: dict[str, Counter[str]] = {d: Counter() for d in depths}
    parts_failures: dict[str, Counter[str]] = {d: Counter() for d in depths}
    distances: list[float] = []
    frames = 0
    main = depths[0]
    for rep in range(reps):
        for k, scene in enumerate(SCENES):
            world = worlds["standing" if scene in ("standing", "far") else "seated"]
            world.reset(seed=seed + 100 * rep + k)
            duration = script_scene(world, scene, rng)
            human = _human_geoms(world)
            shared = SharedFrames(world)

            def truth(t: float, w: Any = world) -> dict[str, dict[str, np.ndarray]]:
                return {"partner": keypoint_truth(w.human.parts(t))}

            def parts_now(t: float, w: Any = world) -> dict[str, dict[str, np.ndarray]]:
                return {"partner": part_truth(w.human.parts(t))}

            opcs, nodes = {}, {}
            for d in depths:
                make, stereo = DEPTH_SOURCES[d]
                opcs[d] = OPC(clock=world_clock(world))
                # the same detector seed for every source: the same keypoints
                det: KeypointDetector = (
                    ProjectedKeypoints(truth=truth, seed=seed + rep * 10 + k)
                    if detector == "stand-in" else LearnedKeypoints())
                nodes[d] = PerceptionNode(
                    shared, opcs[d], KeypointSkeletons(det, SkeletonLifter(config)),
                    make(seed + rep * 10 + k),
                    NodeConfig(right_camera="right_eye" if stereo else None))
            lifters = {name: SkeletonLifter(cfg) for name, cfg in (variants or {}).items()}
            oracle = OracleSkeletons(parts_now, camera="left_eye")
            world.set_gaze(gaze_point(world))
            for _ in range(round(0.4 / world.control_dt)):   # settle the gaze
                world.step()
            t_end = world.time + duration
            while world.time < t_end:
                world.step()
                ran = [d for d in depths if "vision" in nodes[d].tick()]
                last = nodes[main].last
                if main not in ran or last is None or last.left is None or last.depth is None:
                    continue
                frames += 1
                t0 = time.perf_counter()
                seg = world.render("icub/left_eye", segmentation=True)
                timings[main].setdefault("segmentation_truth", []).append(
                    time.perf_counter() - t0)
                human_px = (seg[..., 1] == 5) & np.isin(seg[..., 0], human)
                truth_now = world.human.parts(last.time)
                p_true = part_truth(truth_now)
                vis = visibility(last.left, keypoint_truth(truth_now), human_px)
                for d in depths:
                    accs[d].add(agent_parts(opcs[d], "partner"), p_true, vis)
                eye = last.left.T_root_camera[:3, 3]
                distances.extend(float(np.linalg.norm(p_true[n] - eye))
                                 for n, s in vis.items() if s == "visible" and n in p_true)
                people = nodes[main].people
                kps = people.last_keypoints if isinstance(people, KeypointSkeletons) else []
                for name, lifter in lifters.items():
                    sks = lifter.process(kps, last.depth)
                    got = {n: p for n, (p, _) in sks[0].parts.items()} if sks else {}
                    extra[name].add(got, p_true, vis)
                t0 = time.perf_counter()
                osk = oracle.process(last.left, last.depth)
                timings[main].setdefault("oracle", []).append(time.perf_counter() - t0)
                oracle_acc.add({n: p for n, (p, _) in osk[0].parts.items()} if osk else {},
                               p_true, vis)
            for d in depths:
                for key, values in nodes[d].timings.items():
                    timings[d].setdefault(key, []).extend(values)
                failures[d].update(nodes[d].frame_failures)
                parts_failures[d].update(nodes[d].part_failures)
                opcs[d].close()
    for w in worlds.values():
        w.close()
    return {
        "accuracy": accs[main], "variants": extra, "oracle": oracle_acc,
        "timings": timings[main], "frames": frames, "frame_failures": dict(failures[main]),
        "part_failures": dict(parts_failures[main]),
        "distance_range_m": (min(distances), max(distances)) if distances else (0.0, 0.0),
        "reps": reps,
        "sources": {d: {"accuracy": accs[d], "timings": timings[d],
                        "frame_failures": dict(failures[d]),
                        "part_failures": dict(parts_failures[d])} for d in depths},
    }


def _ms(values: list[float]) -> float:
    return 1e3 * float(np.mean(values)) if values else 0.0


def _merge(module: str, function: str, quick: bool, seed: int,
           metrics: dict[str, float], baseline: dict[str, float],
           config: dict[str, Any], prefix: str = "") -> None:
    """Merge another evaluation's ``(metrics, baseline)`` (or a dict with ``metrics``),
    its keys prefixed by ``prefix``."""
    fn: Callable[..., Any] = getattr(importlib.import_module(f"pps_bt.experiments.{module}"),
                                     function)
    result = fn(quick=quick, seed=seed)
    if isinstance(result, tuple):
        got, base = result
    else:
        got, base = result.get("metrics", result), result.get("baseline", {})
    for into, values in ((metrics, got), (baseline, base)):
        for key, value in values.items():
            if key.startswith("load_average"):  # the bench's config records the load
                continue
            if isinstance(value, int | float) and not isinstance(value, bool):
                into[prefix + key] = float(value)
    config[module] = "merged"


def _source_metrics(name: str, acc: _Accuracy, tm: Mapping[str, list[float]]
                    ) -> dict[str, float]:
    """The headline accuracy and end-to-end time of one depth source, prefixed by name."""
    out = {k: v for k, v in acc.metrics(f"{name}_").items()}
    for part, errs in sorted(acc.errors.items()):
        out[f"{name}_{part}_median_m"] = float(np.median(errs))
        out[f"{name}_{part}_p95_m"] = float(np.percentile(errs, 95))
    stage = {k: _ms(list(tm.get(k, []))) for k in ("depth", "people", "opc")}
    total = sum(stage.values())
    out[f"{name}_depth_map_ms"] = stage["depth"]
    out[f"{name}_end_to_end_ms"] = total
    out[f"{name}_end_to_end_fps"] = 1e3 / total if total > 0 else 0.0
    return out


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """The benchmark (see the module docstring); ``trials``: repetitions of the scenes."""
    published = SkeletonConfig(depth_band_m=100.0, surface_offset_m={})
    out = evaluate_scenes(quick, seed, trials, variants={"published": published},
                          depths=tuple(DEPTH_SOURCES))
    acc: _Accuracy = out["accuracy"]
    tm = out["timings"]
    metrics = acc.metrics()
    stage_ms = {k: _ms(tm.get(k, [])) for k in ("depth", "people", "opc")}
    end_to_end_ms = sum(stage_ms.values())
    metrics.update({
        "depth_map_ms": stage_ms["depth"],
        "keypoints_and_lifting_ms": stage_ms["people"],
        "opc_write_ms": stage_ms["opc"],
        "end_to_end_ms": end_to_end_ms,
        "end_to_end_fps": 1e3 / end_to_end_ms if end_to_end_ms > 0 else 0.0,
        "render_eye_ms": _ms(tm.get("camera", [])),
        "frames_count": float(out["frames"]),
    })
    for name, got in out["sources"].items():
        if name != "renderer":
            metrics.update(_source_metrics(name, got["accuracy"], got["timings"]))
    baseline = {f"published_{k}": v for k, v in out["variants"]["published"].metrics().items()}
    baseline.update({f"oracle_{k}": v for k, v in out["oracle"].metrics("").items()
                     if k.startswith(("keypoint", "recall", "false", "joint"))})
    oracle_ms = _ms(tm.get("oracle", [])) + stage_ms["opc"]
    baseline["oracle_end_to_end_ms"] = oracle_ms
    baseline["oracle_end_to_end_fps"] = 1e3 / oracle_ms if oracle_ms > 0 else 0.0
    angles = {k.removesuffix("_rad"): float(np.degrees(v))
              for k, v in {**metrics, **baseline}.items() if k.endswith("_rad")}
    config: dict[str, Any] = {
        "quick": quick, "seed": seed, "scenes": list(SCENES), "repetitions": out["reps"],
        "image": "320x240",
        "depth": "unprefixed: the renderer's depth; rgbd_*: DepthCamera; stereo_*: StereoDepth",
        "detector": "ProjectedKeypoints (ground truth + noise, misses, occlusion)",
        "distance_range_m": [round(d, 3) for d in out["distance_range_m"]],
        "frame_failures": {k: v["frame_failures"] for k, v in out["sources"].items()},
        "part_failures": {k: v["part_failures"] for k, v in out["sources"].items()},
        "joint_angle_rmse_deg": {k: round(v, 2) for k, v in angles.items()},
        "goals": {"end_to_end_fps": ">= 30", "keypoint_median_m": "<= 0.03",
                  "keypoint_p95_m": "<= 0.08", "joint_angle_rmse_deg": "<= 5",
                  "recall_pct": ">= 99", "false_parts_count": "0"},
        "load_average": list(os.getloadavg()),
    }
    _merge("perception_depth_eval", "measure_depth", quick, seed, metrics, baseline, config)
    _merge("perception_objects_eval", "measure_objects", quick, seed, metrics, baseline, config,
           "objects_")
    _merge("learned_perception_eval", "measure_learned", quick, seed, metrics, baseline, config,
           "learned_")
    return {"bench": "perception", "metrics": metrics, "baseline": baseline, "config": config}


PERCEPTION_MODES: tuple[str, ...] = ("oracle", "rgbd", "stereo")
"""What ``pps-bt experiment ... --perception`` may feed the PPS from."""


def partner_perception(world: Any, mode: str, seed: int = 0, detector: str = "learned"
                       ) -> tuple[PerceptionNode, OPC]:
    """A perception node on ``world`` that fills a new OPC with the partner.

    ``mode``: ``"oracle"`` (the ground truth through the node and the OPC: what the
    OPC path itself adds), ``"rgbd"`` (2D keypoints lifted on :class:`DepthCamera`
    depth) or ``"stereo"`` (the same on :class:`StereoDepth`); the eyes follow the
    perceived head (:class:`LookAtHead`). ``detector``: the 2D keypoints' source,
    ``"learned"`` (the shipped network on the eye image) or ``"stand-in"`` (the ground
    truth projected with a detector's noise). The caller points the eyes first
    (``world.set_gaze``) and ticks the node every period.
    """
    if mode not in PERCEPTION_MODES:
        raise ValueError(f"perception {mode!r}: one of {list(PERCEPTION_MODES)}")
    if detector not in ("learned", "stand-in"):
        raise ValueError(f"detector {detector!r}: 'learned' or 'stand-in'")
    opc = OPC(clock=world_clock(world))
    if mode == "oracle":
        def parts_now(t: float) -> dict[str, dict[str, np.ndarray]]:
            return {"partner": part_truth(world.human.parts(t))}

        node = PerceptionNode(world, opc, OracleSkeletons(parts_now, camera="left_eye"),
                              None, NodeConfig(left_depth=False))
        node.add_stage(LookAtHead())
        return node, opc

    def truth(t: float) -> dict[str, dict[str, np.ndarray]]:
        return {"partner": keypoint_truth(world.human.parts(t))}

    make, stereo = DEPTH_SOURCES[mode]
    det: KeypointDetector = (LearnedKeypoints() if detector == "learned"
                             else ProjectedKeypoints(truth=truth, seed=seed))
    people = KeypointSkeletons(det, SkeletonLifter())
    node = PerceptionNode(world, opc, people, make(seed),
                          NodeConfig(right_camera="right_eye" if stereo else None))
    node.add_stage(LookAtHead())
    return node, opc


class LookAtHead:
    """A :class:`~pps_bt.perception.PerceptionStage` that keeps the eyes on the partner's
    perceived head (the OPC's), as the iCub's gaze follows a face: a head leaning in to
    0.3 m of the eyes leaves a fixed view."""

    def __init__(self, agent: str = "partner") -> None:
        self.agent = agent

    def process(self, inputs: VisionInputs) -> None:
        head = agent_parts(inputs.opc, self.agent).get("head")
        if head is not None:
            inputs.robot.set_gaze(head)


def partner_stimuli(opc: OPC, valence: Mapping[str, float],
                    contactable: Collection[str]) -> list[Stimulus]:
    """The PPS stimuli of the partner's parts named in ``valence`` as the OPC holds them
    (:func:`pps_bt.pps.opc_stimuli.stimuli_from_opc`, default radii), named by part and
    with the experiment's valence and contactable flag per part."""
    from pps_bt.pps.opc_stimuli import stimuli_from_opc

    out = []
    for s in stimuli_from_opc(opc, default_agent_valence=0.0):
        agent, _, part = s.name.partition("/")
        if agent == "partner" and part in valence:
            out.append(Stimulus(part, s.p_root, s.radius, valence[part], part in contactable))
    return out
