"""Depth measured: stereo and the depth camera against the renderer's depth buffer.

:func:`measure_depth` stages seeded scenes (the partner seated, offering, leaning in or
standing at 0.5-1.5 m from the eyes), looks at the partner, and runs
:class:`~pps_bt.perception.StereoDepth` and :class:`~pps_bt.perception.DepthCamera` on the
eye frames. Errors are absolute depth errors [m] on the pixels each source calls valid and
where the renderer sees a surface within 5 m; valid percentages are of the whole image.
The baseline is the renderer's depth read (what an oracle depth costs).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["measure_depth", "stage_scene"]


def stage_scene(world: Any, k: int, rng: np.random.Generator) -> None:
    """Scene ``k``: the partner at 0.5-1.5 m from the eyes, looked at (resets the world)."""
    from pps_bt.sim import motion

    world.reset(seed=int(rng.integers(1 << 30)))
    kind = k % 4
    if kind == 0:  # seated, offering
        world.human.play(motion.offer((-0.45, float(rng.uniform(-0.1, 0.15)), 0.1),
                                      start=0.0, speed=0.5))
    elif kind == 1:  # leaning in
        world.human.play(motion.lean_head_in((-0.6, float(rng.uniform(-0.1, 0.1)), 0.3),
                                             start=0.0, hold=3.0))
    elif kind == 2:  # hand in the way
        world.human.play(motion.block_with_left_hand((-0.4, 0.12, 0.12), start=0.0, hold=3.0))
    else:  # standing up, further away
        world.human.play(motion.stand_up(start=0.0))
    for _ in range(60):
        head, _ = world.human.parts()["head"]
        world.set_gaze(0.5 * head + 0.5 * world.human.parts()["hip_center"][0])
        world.step()


def measure_depth(quick: bool, seed: int) -> tuple[dict[str, float], dict[str, float]]:
    """(metrics, baseline) of stereo and RGB-D depth at 320 x 240 (module docstring)."""
    from pps_bt.perception import DepthCamera, DepthCameraConfig, StereoDepth
    from pps_bt.sim import World, WorldConfig

    scenes = 4 if quick else 12
    rng = np.random.default_rng(seed)
    world = World(WorldConfig(seed=seed, partner_holds="duck"))
    stereo, rgbd = StereoDepth(), DepthCamera(DepthCameraConfig(seed=seed))
    err: dict[str, list[np.ndarray]] = {"stereo": [], "rgbd": []}
    valid: dict[str, list[float]] = {"stereo": [], "rgbd": []}
    ms: dict[str, list[float]] = {"stereo": [], "rgbd": [], "render_depth": []}
    dist: list[float] = []
    try:
        for k in range(scenes):
            stage_scene(world, k, rng)
            t0 = time.perf_counter()
            left = world.camera("left_eye", depth=True)
            ms["render_depth"].append((time.perf_counter() - t0) * 1e3)
            right = world.camera("right_eye")
            assert left.depth is not None
            truth = left.depth
            dist.append(float(np.linalg.norm(
                world.human.parts()["head"][0] - left.T_root_camera[:3, 3])))
            for name, src in (("stereo", stereo), ("rgbd", rgbd)):
                src.process(left, right)  # warm (rectification, first allocation)
                t0 = time.perf_counter()
                dm = src.process(left, right)
                ms[name].append((time.perf_counter() - t0) * 1e3)
                ok = dm.valid & (truth < 5.0)
                err[name].append(np.abs(dm.depth_m[ok] - truth[ok]))
                valid[name].append(100.0 * float(dm.valid.mean()))
    finally:
        world.close()
    metrics: dict[str, float] = {}
    for name in ("stereo", "rgbd"):
        e = np.concatenate(err[name]) if err[name] else np.zeros(1)
        metrics[f"{name}_time_median_ms"] = float(np.median(ms[name]))
        metrics[f"{name}_fps"] = float(1e3 / max(np.median(ms[name]), 1e-6))
        metrics[f"{name}_error_median_m"] = float(np.median(e))
        metrics[f"{name}_error_p95_m"] = float(np.percentile(e, 95))
        metrics[f"{name}_outliers_over_10cm_pct"] = float(100.0 * (e > 0.1).mean())
        metrics[f"{name}_valid_pct"] = float(np.mean(valid[name]))
    metrics["partner_head_distance_min_m"] = float(min(dist))
    metrics["partner_head_distance_max_m"] = float(max(dist))
    baseline = {"render_depth_time_median_ms": float(np.median(ms["render_depth"]))}
    return metrics, baseline
