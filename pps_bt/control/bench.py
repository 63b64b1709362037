"""``pps-bt bench control``: the cost of one control step, QP (mink + DAQP) vs IPOPT.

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

__all__ = ["run", "HOME"]

HOME: dict[str, float] = {
    "r_shoulder_pitch": -0.5, "r_shoulder_roll": 0.35, "r_shoulder_yaw": 0.2, "r_elbow": 1.2,
    "r_wrist_prosup": 0.0, "r_wrist_pitch": 0.0, "r_wrist_yaw": 0.0,
    "torso_pitch": 0.0, "torso_roll": 0.0, "torso_yaw": 0.0,
}
"""The start posture of the benchmark and the experiments [rad] (the planner's home)."""


def _pct(x: list[float], q: float) -> float:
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
    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.control.targets import CircleTrajectory

    c = ReactiveController(ControllerConfig(with_torso=with_torso))
    c.reset(HOME)
    R0 = c.configuration.data.site_xmat[c._hand_sites[0]].reshape(3, 3).copy()
    circle = CircleTrajectory(c.hand_position(), 0.05, 8.0, R_root_hand=R0)
    q = dict(HOME)
    errs = []
    steps = int(seconds / c.config.dt)
    for k in range(steps):
        t = k * c.config.dt
        cmd = c.step(q, circle.sample(t))
        q.update(cmd.position_targets())
        if t >= 2.0:  # after the approach to the moving reference
            errs.append(cmd.hand_error_m)
    return float(np.sqrt(np.mean(np.square(errs))))


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; ``trials`` states per (DoF, points) case (200 quick, 1000 full)."""
    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.control.ipopt_baseline import IpoptStepSolver
    from pps_bt.control.problem import solve_qp
    from pps_bt.control.targets import StaticTarget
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
    for with_torso in (False, True):
        dof = 10 if with_torso else 7
        c = ReactiveController(ControllerConfig(with_torso=with_torso))
        c.reset(HOME)
        for k in (0, 2, 10):
            t_pps, t_build, t_solve, t_step, t_ip, t_ip_step, counts = [], [], [], [], [], [], []
            cpu_step: list[float] = []
            cpu_ip: list[float] = []
            cpu_ip_step: list[float] = []
            gc.collect()
            gc.disable()
            try:
                for _ in range(n_states):
                    q = dict(HOME)
                    for name, lo, up in zip(c.joint_names, c.q_lower, c.q_upper, strict=True):
                        q[name] = float(np.clip(HOME[name] + rng.uniform(-0.25, 0.25), lo, up))
                    c.configuration.update(c._full_q(q))
                    hand, mp = c.hand_position(), c.point_position("mp")
                    R = c.configuration.data.site_xmat[c._hand_sites[0]].reshape(3, 3)
                    if k == 0:
                        stimuli = [Stimulus("head", hand + [-1.5, 0.0, 0.5], 0.1, 1.0, False)]
                    else:
                        stimuli = [Stimulus("hand", hand + 0.12 * R[:, 2], 0.035, 0.0, False),
                                   Stimulus("head", mp + [0.0, 0.0, 0.14], 0.1, 1.0, False)]
                    pressures = {name: 0.5 for name in taxels} if k == 10 else {}
                    goal = hand + rng.normal(0.0, 0.03, 3)
                    origin = c.configuration.data.xanchor[c._reach_origin_id]
                    d = goal - origin
                    if np.linalg.norm(d) > 0.98 * c.reach_m:  # keep it reachable
                        goal = origin + d * (0.98 * c.reach_m / np.linalg.norm(d))
                    target = StaticTarget(goal).sample(0.0)
                    c0 = time.thread_time()
                    t0 = time.perf_counter()
                    c.configuration.update(c._full_q(q))
                    poses = c.link_poses()
                    state = pps.evaluate(poses, stimuli)
                    points = [p for p in state.points if p.side == c.config.side]
                    if pressures:  # on the skin the visual evaluation just posed
                        points += [p for p in pps.tactile_points_skin(state.skin, pressures)
                                   if p.side == c.config.side]
                    t1 = time.perf_counter()
                    problem, _ = c.build(q, target, points)
                    t2 = time.perf_counter()
                    c2 = time.thread_time()
                    result = solve_qp(problem, c.config.solver)
                    t3 = time.perf_counter()
                    c3 = time.thread_time()
                    ip = ipopt.solve(problem)
                    t4 = time.perf_counter()
                    c4 = time.thread_time()
                    counts.append(len(c.pps_limit.points))
                    t_pps.append(t1 - t0)
                    t_build.append(t2 - t1)
                    t_solve.append(t3 - t2)
                    t_step.append(t3 - t0)
                    t_ip.append(t4 - t3)
                    t_ip_step.append((t2 - t0) + (t4 - t3))
                    cpu_step.append(c3 - c0)
                    cpu_ip.append(c4 - c3)
                    cpu_ip_step.append((c2 - c0) + (c4 - c3))
                    if result.found and ip.found:
                        assert result.velocity is not None and ip.velocity is not None
                        diff = float(np.abs(result.velocity - ip.velocity).max())
                        worst_diff = max(worst_diff, diff)
                        compared += 1
            finally:
                gc.enable()
            case = f"{dof}dof_{k}pts"
            us = 1e6
            metrics[f"step_p50_{case}_us"] = _pct(t_step, 50) * us
            metrics[f"step_p90_{case}_us"] = _pct(t_step, 90) * us
            metrics[f"step_p99_{case}_us"] = _pct(t_step, 99) * us
            metrics[f"step_max_{case}_us"] = float(np.max(t_step)) * us
            metrics[f"step_cpu_p50_{case}_us"] = _pct(cpu_step, 50) * us
            metrics[f"step_cpu_p99_{case}_us"] = _pct(cpu_step, 99) * us
            baseline[f"ipopt_solve_cpu_p50_{case}_us"] = _pct(cpu_ip, 50) * us
            baseline[f"ipopt_step_cpu_p50_{case}_us"] = _pct(cpu_ip_step, 50) * us
            metrics[f"speedup_step_cpu_p50_{case}_x"] = _pct(cpu_ip_step, 50) / _pct(cpu_step, 50)
            metrics[f"pps_eval_p50_{case}_us"] = _pct(t_pps, 50) * us
            metrics[f"qp_build_p50_{case}_us"] = _pct(t_build, 50) * us
            metrics[f"qp_solve_p50_{case}_us"] = _pct(t_solve, 50) * us
            metrics[f"active_points_mean_{case}_count"] = float(np.mean(counts))
            baseline[f"ipopt_solve_p50_{case}_us"] = _pct(t_ip, 50) * us
            baseline[f"ipopt_step_p50_{case}_us"] = _pct(t_ip_step, 50) * us
            baseline[f"ipopt_step_p99_{case}_us"] = _pct(t_ip_step, 99) * us
            metrics[f"speedup_step_p50_{case}_x"] = _pct(t_ip_step, 50) / _pct(t_step, 50)
            metrics[f"speedup_solve_p50_{case}_x"] = _pct(t_ip, 50) / _pct(t_solve, 50)
            metrics[f"speedup_step_p99_{case}_x"] = _pct(t_ip_step, 99) / _pct(t_step, 99)
    metrics["step_p99_worst_us"] = max(v for n, v in metrics.items() if n.startswith("step_p99_"))
    metrics["step_cpu_p99_worst_us"] = max(
        v for n, v in metrics.items() if n.startswith("step_cpu_p99_"))
    metrics["speedup_step_p50_min_x"] = min(
        v for n, v in metrics.items() if n.startswith("speedup_step_p50_"))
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
            "qp_solver": "daqp via qpsolvers", "baseline_solver": "IPOPT (casadi), tol 1e-9",
            "max_joint_speed_deg_s": 25.0, "avoidance_speed_deg_s": 50.0,
            "step": "FK of skin links + PPS evaluate (+ tactile super-contacts on the skin "
                    "the evaluation posed) + mink QP build + DAQP solve",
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
                "Goal: >= 20x for the step."),
            "circle": "r = 5 cm, 8 s period, kinematic integration (ideal servos), RMS after 2 s",
        },
    }
