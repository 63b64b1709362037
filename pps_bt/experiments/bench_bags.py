"""``pps-bt bench bags``: what recording a run costs, how fast a bag replays, how big it is.

One dialogue (``give_octopus``, oracle perception, seeded) runs in the sim twice on the
same seeded steps, recorded as ``pps-bt run`` records it
(:func:`~pps_bt.experiments.run_bag.default_config`: joints, skin and TF every 20 ms
period, the scene at 10 Hz): without images, and with both eyes at 10 Hz. The control
thread's CPU time (thread time) of every entry point of the recorder is counted, only the
outermost call: the whole period callback of :func:`~pps_bt.experiments.run_bag.
attach_recorder` (the partner's ground truth it reads included), OPC events, tree ticks,
hand, gaze and cloud commands. The writer thread's CPU time (serialising and writing,
:attr:`~pps_bt.bags.BagRecorder.writer_cpu_s`) is reported beside it, and the sum:

* ``record_us`` / ``record_pct``: the control thread's cost per period without images,
  and its share of the 20 ms period (goal <= 1 %); ``record_writer_us`` the writer
  thread's, ``record_total_us`` / ``record_total_pct`` both;
  ``run_without_recorder_us``: the same seeded run's CPU time per period with no recorder
  (sim, perception, arms, tree), and ``record_of_run_pct`` the recorder's share of it;
* ``record_images_us`` / ``record_images_pct`` (goal <= 5 %), ``record_images_writer_us``,
  ``record_images_total_us`` / ``_pct``: the same with the eyes at 10 Hz, the image copies
  and their serialisation included, their rendering not (``render_images_us``: the sim's
  rendering the recorder asked for, which a perception run pays anyway);
* ``bag_per_min_mb`` and ``bag_images_per_min_mb``: bag size per minute of sim time [MB];
* ``replay_opc_x``: replay at OPC level (the recorded tree, skills and both arms'
  controllers, every control period, run again over the playback) in x real time (goal
  >= 50; the wall time of the runtime, building the trees and arms not counted);
  ``replay_sensor_x`` at sensor level (people perceived again from the frames);
  ``playback_opc_x``: the playback and the OPC feed alone (no tree, no arms);
  ``replay_opc_arms_ms``, ``_feed_ms``, ``_tree_ms``, ``_skills_ms``: the OPC-level
  replay's CPU time per replayed period of both arms' steps, the OPC feed, the tree's ticks
  and the skills' steps [ms]; ``replay_opc_jobs_ms``: the CPU time of the worker jobs it
  ran again (the grasp search, the plans; on the worker's thread) per replayed period,
  and ``replay_opc_jobs_wait_ms`` the wall time the loop waited for them at their due
  time [ms].

Wall-clock figures depend on the machine's load (``config.loadavg``).
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["run"]

_TIMED = ("on_period", "record_arms", "record_line", "record_truth", "record_task",
          "record_opc_event", "on_tick", "record_hand", "record_gaze", "record_cloud")


class _Meter:
    """CPU time of the outermost recorder calls (thread time) [s]."""

    def __init__(self) -> None:
        self.cpu_s = 0.0
        self.render_s = 0.0
        self.depth = 0

    def wrap(self, fn: Any) -> Any:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            if self.depth:
                return fn(*args, **kwargs)
            self.depth += 1
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu_s += time.thread_time() - t0
                self.depth -= 1
        return timed


def _record(out: Path, seed: int, time_limit_s: float, camera_hz: float) -> dict[str, float]:
    import dataclasses

    from pps_bt.bags import BagRecorder
    from pps_bt.experiments.handover import HandoverRun, RunSettings, find_script
    from pps_bt.experiments.run_bag import attach_recorder, default_config

    meter = _Meter()
    saved = {name: getattr(BagRecorder, name) for name in _TIMED}
    for name, fn in saved.items():
        setattr(BagRecorder, name, meter.wrap(fn))
    run = HandoverRun(find_script("give_octopus"), RunSettings(
        seed=seed, perception="oracle", time_limit_s=time_limit_s, record=False))
    world = run.world
    camera = world.camera
    runtime = run.runtime
    add_reactive = runtime.add_reactive

    def timed_camera(name: str, depth: bool = False) -> Any:
        t0 = time.thread_time()
        try:
            return camera(name, depth)
        finally:
            meter.render_s += time.thread_time() - t0

    def timed_reactive(step: Any, *, name: str, on_stop: Any = None) -> None:
        # the recorder's whole period callback (the partner's ground truth included)
        add_reactive(meter.wrap(step) if name == "bag" else step, name=name, on_stop=on_stop)

    config = dataclasses.replace(default_config(float(world.control_dt)), camera_hz=camera_hz)
    try:
        runtime.add_reactive = timed_reactive  # type: ignore[method-assign]
        run.bag = attach_recorder(run, out, config=config if camera_hz else None)
        runtime.add_reactive = add_reactive  # type: ignore[method-assign]
        world.camera = timed_camera  # type: ignore[method-assign]
        report = run.run()
    finally:
        for name, fn in saved.items():
            setattr(BagRecorder, name, fn)
        run.close()  # closes the bag: the writer thread's last batch is counted
    writer_s = run.bag.writer_cpu_s if run.bag is not None else 0.0
    periods = max(round(report.sim_s / 0.02), 1)
    size = sum(p.stat().st_size for p in out.iterdir())
    return {"record_us": (meter.cpu_s - meter.render_s) / periods * 1e6,
            "writer_us": writer_s / periods * 1e6,
            "render_us": meter.render_s / periods * 1e6,
            "mb_per_min": size / 1e6 / report.sim_s * 60.0, "sim_s": report.sim_s,
            "tf_hz": config.tf_hz if camera_hz else default_config(
                float(world.control_dt)).tf_hz}


def _run_cpu_us(seed: int, time_limit_s: float) -> float:
    """CPU time per control period of the same run without a recorder [us]."""
    from pps_bt.experiments.handover import HandoverRun, RunSettings, find_script

    run = HandoverRun(find_script("give_octopus"), RunSettings(
        seed=seed, perception="oracle", time_limit_s=time_limit_s, record=False))
    try:
        t0 = time.thread_time()
        report = run.run()
        cpu = time.thread_time() - t0
    finally:
        run.close()
    return cpu / max(round(report.sim_s / 0.02), 1) * 1e6


def _replay_opc(bag: Path, out: Path) -> tuple[Any, dict[str, float]]:
    """The OPC-level replay, with the CPU time per replayed period [ms] of its parts: both
    arms' steps (PPS and QP), the OPC feed, the tree's ticks, the skills' steps; the worker
    jobs' CPU time (grasp search, plans: on their own thread) and the wall time the loop
    waited for them at their due time, per replayed period [ms]."""
    import py_trees

    from pps_bt.bags.playback import OpcFeed, replay
    from pps_bt.behaviors import SkillSet
    from pps_bt.skills import ReactiveArm
    from pps_bt.skills.worker import Job, Worker

    parts = {"arms": (ReactiveArm, "step"), "feed": (OpcFeed, "apply_until"),
             "tree": (py_trees.trees.BehaviourTree, "tick"), "skills": (SkillSet, "step")}
    meters = {name: _Meter() for name in parts}
    saved = {name: getattr(owner, attr) for name, (owner, attr) in parts.items()}
    submit, join = Worker.submit, Job._join
    jobs = {"cpu_s": 0.0, "wait_s": 0.0}

    def timed_submit(self: Any, fn: Any, *args: Any, **kwargs: Any) -> Any:
        def job() -> Any:
            t0 = time.thread_time()
            try:
                return fn()
            finally:
                jobs["cpu_s"] += time.thread_time() - t0
        return submit(self, job, *args, **kwargs)

    def timed_join(self: Any) -> None:
        t0 = time.perf_counter()
        try:
            join(self)
        finally:
            jobs["wait_s"] += time.perf_counter() - t0

    try:
        for name, (owner, attr) in parts.items():
            setattr(owner, attr, meters[name].wrap(saved[name]))
        Worker.submit, Job._join = timed_submit, timed_join  # type: ignore[method-assign]
        report = replay(bag, out=out).report
    finally:
        for name, (owner, attr) in parts.items():
            setattr(owner, attr, saved[name])
        Worker.submit, Job._join = submit, join  # type: ignore[method-assign]
    periods = max(report.sim_s / 0.02, 1.0)
    out_ms = {name: m.cpu_s / periods * 1e3 for name, m in meters.items()}
    out_ms.update(jobs=jobs["cpu_s"] / periods * 1e3, wait=jobs["wait_s"] / periods * 1e3)
    return report, out_ms


def _playback_x(bag: Path) -> float:
    from pps_bt.bags import BagReader
    from pps_bt.bags.playback import BagPlayback, OpcFeed
    from pps_bt.knowledge import OPC

    reader = BagReader(bag)
    t0 = time.perf_counter()
    robot = BagPlayback(reader)
    opc = OPC(clock=lambda: robot.time)
    feed = OpcFeed(reader)
    while not robot.finished:
        feed.apply_until(opc, robot.time)
        robot.joint_positions()
        robot.link_poses()
        robot.skin_pressures()
        robot.step()
    return (robot.end_s - robot.start_s) / (time.perf_counter() - t0)


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """The measurements of the module docstring (``quick``: 3 s of sim time, else 10 s)."""
    from pps_bt.bags.playback import replay

    sim_s = 3.0 if quick else 10.0
    root = Path(tempfile.mkdtemp(prefix="pps-bt-bench-bags-"))
    try:
        plain = _record(root / "plain", seed, sim_s, 0.0)
        bare_us = _run_cpu_us(seed, sim_s)
        images = _record(root / "images", seed, sim_s, 10.0)
        opc, opc_parts = _replay_opc(root / "plain", root / "replay_opc")
        sensor = replay(root / "images", level="sensor", out=root / "replay_sensor").report
        playback = _playback_x(root / "plain")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    period_us = 20_000.0
    metrics = {
        "record_us": plain["record_us"],
        "record_pct": 100.0 * plain["record_us"] / period_us,
        "record_writer_us": plain["writer_us"],
        "record_total_us": plain["record_us"] + plain["writer_us"],
        "record_total_pct": 100.0 * (plain["record_us"] + plain["writer_us"]) / period_us,
        "run_without_recorder_us": bare_us,
        "record_of_run_pct": 100.0 * plain["record_us"] / bare_us,
        "record_images_us": images["record_us"],
        "record_images_pct": 100.0 * images["record_us"] / period_us,
        "record_images_writer_us": images["writer_us"],
        "record_images_total_us": images["record_us"] + images["writer_us"],
        "record_images_total_pct": 100.0 * (images["record_us"] + images["writer_us"])
        / period_us,
        "render_images_us": images["render_us"],
        "bag_per_min_mb": plain["mb_per_min"],
        "bag_images_per_min_mb": images["mb_per_min"],
        "replay_opc_x": opc.speed_x,
        "replay_opc_arms_ms": opc_parts["arms"],
        "replay_opc_feed_ms": opc_parts["feed"],
        "replay_opc_tree_ms": opc_parts["tree"],
        "replay_opc_skills_ms": opc_parts["skills"],
        "replay_opc_jobs_ms": opc_parts["jobs"],
        "replay_opc_jobs_wait_ms": opc_parts["wait"],
        "replay_sensor_x": sensor.speed_x,
        "playback_opc_x": playback,
        "replay_opc_max_ref_diff_rad": max((j.max_abs for j in opc.joints
                                            if not j.name.startswith("hand")), default=0.0),
    }
    return {"bench": "bags", "metrics": metrics,
            "baseline": {"record_goal_pct": 1.0, "record_images_goal_pct": 5.0,
                         "replay_opc_goal_x": 50.0},
            "config": {"dialogue": "give_octopus", "perception": "oracle", "seed": seed,
                       "sim_s": sim_s, "camera_hz": 10.0, "tf_hz": plain["tf_hz"],
                       "recorder": "attach_recorder's default_config (what pps-bt run "
                                   "records); images: the same with camera_hz",
                       "loadavg": os.getloadavg()[0], "quick": quick}}
