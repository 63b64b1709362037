"""``pps-bt bench sim``: how fast the world runs.

One episode (10 s, or 3 s with ``--quick``) with the partner walking in, sitting, offering
the duck and putting its left hand in the robot's way while both arms track sinusoidal
joint trajectories. Measured three ways on the same script: without rendering, with both
eye cameras rendering at 30 Hz, and the bare ``mj_step`` of the same model (the floor any
Python loop stands on). The baseline is the robot as ``icub-models`` imports raw into
MuJoCo (meshes colliding with each other, 118 self-contacts at rest), stepped in the same
process: the reason the sim collides through hulls that never touch each other. The eyes'
renderer (:mod:`pps_bt.sim.eyes`) is also timed against MuJoCo's default renderer on the
same states, interleaved in the same process, so the ratio holds whatever the machine's
load (the absolute figures do not: the config records the load average).
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

# mujoco is imported in the functions, after pps_bt.sim has chosen the headless GL backend
# (MUJOCO_GL is read once, when mujoco loads).

__all__ = ["run"]


def _script(world: Any) -> None:
    from pps_bt.sim import motion

    world.human.play(motion.offer((-0.55, 0.02, 0.18), start=0.5, speed=0.4))
    world.human.play(motion.block_with_left_hand((-0.42, 0.12, 0.12), start=3.0, hold=2.0))
    world.human.play(motion.lean_head_in((-0.55, 0.0, 0.35), start=6.0, hold=1.5))


def _episode(world: Any, seconds: float, render_eyes: bool) -> dict[str, Any]:
    world.reset()
    _script(world)
    q0 = np.array(world.action_spec().minimum + world.action_spec().maximum) / 2
    home = np.array([world.joint_references()[j] for j in world.joint_names])
    arm = np.array([("shoulder" in j or "elbow" in j) for j in world.joint_names])
    steps = round(seconds / world.control_dt)
    step_ms = np.empty(steps)
    frame_ms: list[float] = []
    vision_period = world.config.vision_dt
    next_frame = 0.0
    t_start = time.perf_counter()
    for k in range(steps):
        t = k * world.control_dt
        q = home.copy()
        q[arm] = home[arm] + 0.25 * np.sin(2 * np.pi * 0.25 * t) * np.sign(
            q0[arm] - home[arm] + 1e-9
        )
        t0 = time.perf_counter()
        world.step(q)
        if render_eyes:
            while world.time + 1e-9 >= next_frame:
                f0 = time.perf_counter()
                world.camera("left_eye")
                world.camera("right_eye")
                frame_ms.append((time.perf_counter() - f0) * 1e3 / 2)
                next_frame += vision_period
        step_ms[k] = (time.perf_counter() - t0) * 1e3
    wall = time.perf_counter() - t_start
    return {"wall_s": wall, "rtf": seconds / wall, "step_ms": step_ms, "frame_ms": frame_ms}


def _raw_import_step_us(n: int) -> tuple[float, int]:
    """Mean mj_step [us] of the URDF imported as is (meshes collide), and its contacts."""
    import mujoco

    from pps_bt.robot.icub import urdf_text

    header = (
        '<robot name="iCub"><mujoco><compiler strippath="false" discardvisual="false"/></mujoco>'
    )
    model = mujoco.MjModel.from_xml_string(urdf_text().replace('<robot name="iCub">', header, 1))
    model.opt.gravity[:] = 0.0  # fixed base floating in space: only self-contacts act
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    contacts = int(data.ncon)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - t0) / n * 1e6, contacts


def _eyes_vs_default(world: Any, pairs: int) -> tuple[float, float]:
    """Mean time [ms] of one eye frame (both eyes drawn, divided by two) with the eyes'
    renderer and with MuJoCo's default one (same geom groups), interleaved pair by pair on
    moving states."""
    import mujoco

    world.reset()
    _script(world)
    names = world.camera_names
    cams = [world.model.camera(f"icub/{n}").id for n in names]
    default = mujoco.Renderer(world.model, 240, 320)
    option = mujoco.MjvOption()  # what the eyes draw: not the robot's meshes (group 1)
    option.geomgroup[1] = int(world.config.eyes_see_robot_meshes)
    ours, theirs = [], []
    try:
        for _ in range(pairs):
            for _ in range(2):
                world.step()
            t0 = time.perf_counter()
            for n in names:
                world.camera(n)
            t1 = time.perf_counter()
            for cam in cams:
                default.update_scene(world.data, camera=cam, scene_option=option)
                default.render()
            t2 = time.perf_counter()
            ours.append((t1 - t0) / 2)
            theirs.append((t2 - t1) / 2)
    finally:
        default.close()
    return float(np.mean(ours) * 1e3), float(np.mean(theirs) * 1e3)


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; see the module docstring."""
    from pps_bt.sim import World, WorldConfig

    seconds = 3.0 if quick else 10.0
    import mujoco  # after pps_bt.sim, which chooses the headless GL backend
    world = World(WorldConfig(seed=seed, partner_holds="duck"))
    plain = _episode(world, seconds, render_eyes=False)
    # The eyes' GL context is made once per world (the first frame): timed apart, so the
    # episode measures the frames a running sim pays for.
    t0 = time.perf_counter()
    world.camera(world.camera_names[0])
    setup_ms = (time.perf_counter() - t0) * 1e3
    eyes = _episode(world, seconds, render_eyes=True)
    # Bare physics on the same model: replay the plain episode's physics only.
    world.reset()
    _script(world)
    n = 2000 if quick else 5000
    for _ in range(20):
        world.step()
    m, d = world.model, world.data
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    bare_us = (time.perf_counter() - t0) / n * 1e6
    raw_us, raw_contacts = _raw_import_step_us(500 if quick else 2000)
    ours_ms, default_ms = _eyes_vs_default(world, 30 if quick else 90)
    world.close()
    p = np.percentile(plain["step_ms"], [50, 90, 99])
    frame = np.array(eyes["frame_ms"]) if eyes["frame_ms"] else np.zeros(1)
    metrics = {
        "rtf_no_render_x": float(plain["rtf"]),
        "rtf_eyes_30hz_x": float(eyes["rtf"]),
        "eye_frame_mean_ms": float(frame.mean()),
        "eye_frame_p95_ms": float(np.percentile(frame, 95)),
        "control_step_p50_ms": float(p[0]),
        "control_step_p90_ms": float(p[1]),
        "control_step_p99_ms": float(p[2]),
        "physics_step_bare_us": float(bare_us),
        "physics_tick_in_loop_us": float(
            plain["wall_s"] / (seconds / world.config.physics_dt) * 1e6
        ),
        "speedup_vs_raw_import_x": float(raw_us / bare_us),
        "eye_frame_interleaved_ms": ours_ms,
        "eye_speedup_vs_default_renderer_x": default_ms / ours_ms,
    }
    baseline = {
        "raw_urdf_import_step_us": float(raw_us),
        "raw_urdf_self_contacts_count": float(raw_contacts),
        "raw_urdf_rtf_x": float(world.config.physics_dt * 1e6 / raw_us),
        "default_renderer_eye_frame_ms": default_ms,
    }
    metrics["eye_context_setup_ms"] = setup_ms
    config = {
        "episode_s": seconds,
        "physics_dt_s": world.config.physics_dt,
        "control_dt_s": world.config.control_dt,
        "eye_resolution": "320x240",
        "seed": seed,
        "load_average_1min": os.getloadavg()[0],
        "script": "offer duck, left hand in the way, head lean; arms on 0.25 Hz sinusoids",
    }
    return {"bench": "sim", "metrics": metrics, "baseline": baseline, "config": config}
