"""``pps-bt bench control``: the cost of one control step, QP (DAQP) vs IPOPT.

One control step is what the reactive path does every period: evaluate the PPS
(forward kinematics of the skin links, visual receptive fields, tactile super-contacts),
build the QP (mink tasks and limits, PPS-reshaped bounds) and solve it. The benchmark
times it on seeded random states for 7 and 10 DoF with 0, 2 and 10 active PPS points,
solves the *same* problems with IPOPT (the thesis' solver) in the same process, and
reports percentiles, the speed ratio and the largest difference between the two solutions.
It also integrates the controller on the model along a circle (no interference) and
reports the hand's RMS tracking error.

Points: 0 = stimuli out of reach; 2 = a stimulus in front of the palm and one above the
forearm (visual hand + forearm points); 10 = those 2 plus 8 tactile super-contacts
(pressure on 8 mutually non-adjacent taxels of the right forearm and palm).
"""

from __future__ import annotations

import gc
import time
from typing import Any

import numpy as np

from pps_bt.control import ControlStatus

__all__ = ["run", "HOME"]

HOME: dict[str, float] = {
    "r_shoulder_pitch": -0.5, "r_shoulder_roll": 0.35, "r_shoulder_yaw": 0.2, "r_elbow": 1.2,
    "r_wrist_prosup": 0.0, "r_wrist_pitch": 0.0, "r_wrist_yaw": 0.0,
    "torso_pitch": 0.0, "torso_roll": 0.0, "torso_yaw": 0.0,
}
"""The start posture of the benchmark and the experiments [rad] (the planner's home)."""


def _pct(x: list[float] | np.ndarray, q: float) -> float:
    return float(np.percentile(np.asarray(x), q))


def _load() -> float:
    try:
        import os

        return float(os.getloadavg()[0])
    except OSError:  # pragma: no cover - platform without getloadavg
        return float("nan")


def _separated_taxels(pps: Any, k: int) -> list[str]:
    """Names of ``k`` right-arm taxels no two of which are adjacent (one super-contact each)."""
    layout = pps.layout
    neighbours = layout.neighbours(pps.touch_adjacency_m)
    chosen: list[int] = []
    for i, name in enumerate(layout.names):
        if not name.startswith("r_"):
            continue
        if all(not neighbours[i, j] for j in chosen):
            chosen.append(i)
        if len(chosen) == k:
            break
    return [layout.names[i] for i in chosen]


def _circle_rms(with_torso: bool, seconds: float) -> float:
    from pps_bt.control import CircleTrajectory, ControllerConfig, ReactiveController

    c = ReactiveController(ControllerConfig(with_torso=with_torso))
    c.reset(HOME)
    circle = CircleTrajectory(c.hand_position(), 0.05, 8.0, R_root_hand=c.hand_pose()[:3, :3])
    q = dict(HOME)
    errs = []
    steps = int(seconds / c.config.dt)
    for k in range(steps):
        t = k * c.config.dt
        cmd = c.step(q, circle.sample(t))
        q.update(cmd.joint_references())
        if t >= 2.0:  # after the approach to the moving reference
            errs.append(cmd.hand_error_m)
    return float(np.sqrt(np.mean(np.square(errs))))


def _step(c: Any, pps: Any, rows: np.ndarray, q: dict[str, float], stimuli: list[Any],
          pressures: dict[str, float], target: Any) -> tuple[Any, Any, list[float]]:
    """One control step: forward kinematics, the PPS on the controller's frames (visual
    points and super-contacts packed), the QP build and the DAQP solve.

    Returns ``(problem, (velocity or None), [t0, t1, t2, t3, c0, c2, c3])``: start, PPS
    done, built, solved (perf_counter) and thread CPU time at start, built and solved.
    """
    c0 = time.thread_time()
    t0 = time.perf_counter()
    data = c.kinematics(q)
    _, points = pps.evaluate_frames_points(data.xpos, data.xmat, rows, stimuli, pressures,
                                           c.config.side)
    t1 = time.perf_counter()
    problem = c.build(q, target, points)
    t2 = time.perf_counter()
    c2 = time.thread_time()
    v, status, _ = c.solve(problem)
    t3 = time.perf_counter()
    c3 = time.thread_time()
    return problem, (v if status is ControlStatus.OK else None), [t0, t1, t2, t3, c0, c2, c3]


def _timed_ipopt(ipopt: Any, problem: Any, wall: list[float], cpu: list[float]) -> Any:
    """``ipopt.solve(problem)``, its wall and thread CPU time appended to ``wall``/``cpu``."""
    c0 = time.thread_time()
    t0 = time.perf_counter()
    result = ipopt.solve(problem)
    wall.append(time.perf_counter() - t0)
    cpu.append(time.thread_time() - c0)
    return result


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; ``trials`` states per (DoF, points) case (200 quick, 1000 full)."""
    from pps_bt.control import (
        ControllerConfig,
        IpoptStepSolver,
        ReactiveController,
        StaticTarget,
        UnreachableTargetError,
    )
    from pps_bt.pps import PeripersonalSpace, Stimulus

    n_states = trials if trials is not None else (200 if quick else 1000)
    load_start = _load()
    rng = np.random.default_rng(seed)
    pps = PeripersonalSpace()
    ipopt = IpoptStepSolver()
    taxels = _separated_taxels(pps, 8)
    metrics: dict[str, float] = {}
    baseline: dict[str, float] = {}
    worst_diff = 0.0
    compared = 0
    us = 1e6
    for with_torso in (False, True):
        dof = 10 if with_torso else 7
        c = ReactiveController(ControllerConfig(with_torso=with_torso))
        c.reset(HOME)
        rows = np.array([c.model.body(link).id for link in pps.layout.links], dtype=np.int64)
        rows.setflags(write=False)
        for k in (0, 2, 10):
            marks: list[list[float]] = []
            t_ip: list[float] = []
            cpu_ip: list[float] = []
            counts = []
            inputs: list[tuple[Any, ...]] = []
            gc.collect()
            gc.disable()
            try:
                for _ in range(n_states):
                    q = dict(HOME)
                    for name, lo, up in zip(c.joint_names, c.q_lower, c.q_upper, strict=True):
                        q[name] = float(np.clip(HOME[name] + rng.uniform(-0.25, 0.25), lo, up))
                    c.kinematics(q)
                    T = c.hand_pose()
                    hand, R, mp = T[:3, 3], T[:3, :3], c.point_position("mp")
                    if k == 0:
                        stimuli = [Stimulus("head", hand + [-1.5, 0.0, 0.5], 0.1, 1.0, False)]
                    else:
                        stimuli = [Stimulus("hand", hand + 0.12 * R[:, 2], 0.035, 0.0, False),
                                   Stimulus("head", mp + [0.0, 0.0, 0.14], 0.1, 1.0, False)]
                    pressures = {name: 0.5 for name in taxels} if k == 10 else {}
                    target = StaticTarget(hand + rng.normal(0.0, 0.03, 3)).sample(0.0)
                    try:
                        c.check_target(target)
                    except UnreachableTargetError:  # keep it reachable
                        target = StaticTarget(hand).sample(0.0)
                    inputs.append((q, stimuli, pressures, target))
                    # the step right after an IPOPT solve (its caches as cold as they get)
                    problem, v, m = _step(c, pps, rows, q, stimuli, pressures, target)
                    marks.append(m)
                    counts.append(c.pps_limit.n_points)
                    ip = _timed_ipopt(ipopt, problem, t_ip, cpu_ip)
                    if v is not None and ip.found:
                        assert ip.velocity is not None
                        worst_diff = max(worst_diff, float(np.abs(v - ip.velocity).max()))
                        compared += 1
                # warm: the step over all states in one loop (as a control thread runs
                # on its own), then IPOPT over the same problems in a loop of its own
                warm: list[list[float]] = []
                warm_problems = []
                for q, stimuli, pressures, target in inputs:
                    problem, _, m = _step(c, pps, rows, q, stimuli, pressures, target)
                    warm.append(m)
                    warm_problems.append(problem)
                warm_ip = []
                for problem in warm_problems:
                    t3 = time.perf_counter()
                    ipopt.solve(problem)
                    warm_ip.append(time.perf_counter() - t3)
            finally:
                gc.enable()
            case = f"{dof}dof_{k}pts"
            wk = np.asarray(warm)
            w_step = wk[:, 3] - wk[:, 0]
            w_ip_step = (wk[:, 2] - wk[:, 0]) + np.asarray(warm_ip)
            metrics[f"warm_step_p50_{case}_us"] = _pct(w_step, 50) * us
            metrics[f"warm_step_p99_{case}_us"] = _pct(w_step, 99) * us
            metrics[f"warm_speedup_step_p50_{case}_x"] = _pct(w_ip_step, 50) / _pct(w_step, 50)
            metrics[f"warm_speedup_step_p99_{case}_x"] = _pct(w_ip_step, 99) / _pct(w_step, 99)
            baseline[f"warm_ipopt_step_p50_{case}_us"] = _pct(w_ip_step, 50) * us
            baseline[f"warm_ipopt_solve_p50_{case}_us"] = _pct(warm_ip, 50) * us
            mk = np.asarray(marks)
            t_pps, t_build = mk[:, 1] - mk[:, 0], mk[:, 2] - mk[:, 1]
            t_solve = mk[:, 3] - mk[:, 2]
            t_step = mk[:, 3] - mk[:, 0]
            cpu_step = mk[:, 6] - mk[:, 4]
            ip_w, ip_c = np.asarray(t_ip), np.asarray(cpu_ip)
            t_ip_step = (mk[:, 2] - mk[:, 0]) + ip_w  # the same shared part + IPOPT
            cpu_ip_step = (mk[:, 5] - mk[:, 4]) + ip_c
            metrics[f"step_p50_{case}_us"] = _pct(t_step, 50) * us
            metrics[f"step_p90_{case}_us"] = _pct(t_step, 90) * us
            metrics[f"step_p99_{case}_us"] = _pct(t_step, 99) * us
            metrics[f"step_max_{case}_us"] = float(np.max(t_step)) * us
            metrics[f"step_cpu_p50_{case}_us"] = _pct(cpu_step, 50) * us
            metrics[f"step_cpu_p99_{case}_us"] = _pct(cpu_step, 99) * us
            metrics[f"pps_eval_p50_{case}_us"] = _pct(t_pps, 50) * us
            metrics[f"qp_build_p50_{case}_us"] = _pct(t_build, 50) * us
            metrics[f"qp_solve_p50_{case}_us"] = _pct(t_solve, 50) * us
            metrics[f"speedup_step_p50_{case}_x"] = _pct(t_ip_step, 50) / _pct(t_step, 50)
            metrics[f"speedup_step_p99_{case}_x"] = _pct(t_ip_step, 99) / _pct(t_step, 99)
            metrics[f"speedup_step_cpu_p50_{case}_x"] = _pct(cpu_ip_step, 50) / _pct(cpu_step, 50)
            metrics[f"speedup_solve_p50_{case}_x"] = _pct(ip_w, 50) / _pct(t_solve, 50)
            baseline[f"ipopt_solve_p50_{case}_us"] = _pct(ip_w, 50) * us
            baseline[f"ipopt_solve_cpu_p50_{case}_us"] = _pct(ip_c, 50) * us
            baseline[f"ipopt_step_p50_{case}_us"] = _pct(t_ip_step, 50) * us
            baseline[f"ipopt_step_p99_{case}_us"] = _pct(t_ip_step, 99) * us
            baseline[f"ipopt_step_cpu_p50_{case}_us"] = _pct(cpu_ip_step, 50) * us
            metrics[f"active_points_mean_{case}_count"] = float(np.mean(counts))
    metrics["step_p99_worst_us"] = max(v for n, v in metrics.items() if n.startswith("step_p99_"))
    metrics["step_cpu_p99_worst_us"] = max(
        v for n, v in metrics.items() if n.startswith("step_cpu_p99_"))
    metrics["speedup_step_p50_min_x"] = min(
        v for n, v in metrics.items() if n.startswith("speedup_step_p50_"))
    metrics["warm_speedup_step_p50_min_x"] = min(
        v for n, v in metrics.items() if n.startswith("warm_speedup_step_p50_"))
    metrics["speedup_solve_p50_min_x"] = min(
        v for n, v in metrics.items() if n.startswith("speedup_solve_p50_"))
    metrics["step_p99_goal_us"] = 1000.0
    metrics["speedup_goal_x"] = 20.0
    metrics["step_p99_cases_meeting_goal_count"] = float(sum(
        v <= 1000.0 for n, v in metrics.items()
        if n.startswith("step_p99_") and n[len("step_p99_"):-len("_us")][0].isdigit()))
    metrics["qp_vs_ipopt_max_abs_diff_rad_s"] = worst_diff
    metrics["qp_vs_ipopt_compared_count"] = float(compared)
    circle_s = 12.0 if quick else 24.0
    metrics["circle_rms_error_7dof_mm"] = 1e3 * _circle_rms(False, circle_s)
    metrics["circle_rms_error_10dof_mm"] = 1e3 * _circle_rms(True, circle_s)
    return {
        "bench": "control",
        "metrics": metrics,
        "baseline": baseline,
        "config": {
            "states_per_case": n_states, "seed": seed, "quick": quick, "dt_s": 0.02,
            "qp_solver": "DAQP (DaqpSolver: preallocated arrays)",
            "baseline_solver": "IPOPT (casadi), tol 1e-9",
            "max_joint_speed_deg_s": 25.0,
            "avoidance": "ControllerConfig defaults: normalised rule, retreat speed 3 m/s; "
                         "PPS: 58 taxels, threshold 0.2",
            "step": "ReactiveController.kinematics + PeripersonalSpace.evaluate_frames_points "
                    "(visual points and tactile super-contacts, packed) + "
                    "ReactiveController.build + ReactiveController.solve",
            "gc": "disabled during the timed loops (as a real-time loop would)",
            "timing": "wall clock (perf_counter) and this thread's CPU time (thread_time; "
                      "excludes time the OS ran other processes on a shared machine)",
            "load_average_1min": _load(),
            "load_average_1min_start": load_start,
            "ipopt_comparison": (
                "two ratios, both in the same run on the same states: 'solve' = IPOPT solve "
                "time / QP solve time (speedup_solve_*); 'step' = the whole IPOPT step / the "
                "whole QP step (speedup_step_*), where the IPOPT step is the same FK + PPS "
                "evaluation + problem build as the QP step (shared, measured once) plus "
                "IpoptStepSolver.solve (its own NLP build from the problem + IPOPT solve). "
                "The step is timed right after an IPOPT solve (its caches as cold as they "
                "get); 'warm_*': the same states again, the step over all of them in one "
                "loop and IPOPT over the same problems in a loop of its own. "
                "Goal: >= 20x for the step."),
            "circle": "r = 5 cm, 8 s period, kinematic integration (ideal servos), RMS after 2 s",
        },
    }
