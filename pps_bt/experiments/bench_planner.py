"""``pps-bt bench planner``: the experiments of §5.3 on seeded tabletop scenes.

* **Batch** (§5.3.1, Fig. 5.9): the proposed planner in its default mode (``proposed_*``)
  and in real-arm mode (``realarm_*``, ``MultiPointConfig(real_arm=True)``) on the same
  ``trials`` scenes (1000 by default, 20 with ``--quick``), one after the other per scene
  so both see the same load. ``*_success_pct`` counts plans that are SOLVED **and** pass
  the independent check (:func:`~pps_bt.planning.trajectory_check.check_trajectory`: the
  arm's capsules along the joint trajectory the controller would follow, against the
  boxes); ``*_solved_pct`` what the planner itself claims; ``proposed_check_fail_pct``
  and ``proposed_check_penetrate_pct`` the share of default-mode SOLVED plans that fail
  the check (a link within the radius of a box) and that pass a link axis through one.
  For each real-arm failure, ``goal_postures`` searches for any collision-free arm posture
  at the goal (200 IK restarts, 50 with ``--quick``): ``realarm_no_goal_posture_count``.
  Plan time mean/median/p95, the thesis' time bins, EE and elbow cost (Eq. 5.3, on the
  plans that pass), the machine's load average at the start and end.
* **C-space** (§5.3.3, Tables 5.1–5.3): OMPL RRTConnect over the 10 torso and arm joints
  on every scene of the batch, RRT* and PRM* on the first scenes (10 s each as in the
  thesis; 1 s and 4 scenes with ``--quick``), with the real-arm capsules, the 0.02 rad
  motion resolution and a goal region of IK solutions (:class:`CSpacePlanner`); time to
  the first solution (``*_first_time_*``), IK time apart (``*_ik_time_*``), cost at the
  limit; the proposed planner's numbers on the same scenes and the time ratio.
* **Timeout sweep** (§5.3.2, Fig. 5.10): one fixed scene, the modular planners' time
  limit stepped up, RRT* refining for the whole limit; EE and elbow cost per step.

Metrics are the proposed planner's; the C-space planners measured in this run and the
thesis' published numbers are the baselines. Pictures go to ``runs/bench/``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run"]

_THESIS = {
    "thesis_proposed_time_mean_s": 0.454,
    "thesis_proposed_success_pct": 100.0,
    "thesis_proposed_cost_hand_m": 0.492,
    "thesis_proposed_cost_elbow_m": 0.463,
    "thesis_proposed_under_500ms_pct": 73.5,
    "thesis_rrtstar_success_pct": 11.93,
    "thesis_prmstar_success_pct": 9.17,
    "thesis_rrtconnect_success_pct": 8.26,
    "thesis_rrtstar_time_mean_s": 10.012,
    "thesis_prmstar_time_mean_s": 10.059,
    "thesis_rrtconnect_time_mean_s": 3.989,
    "thesis_rrtstar_cost_hand_m": 0.772,
    "thesis_prmstar_cost_hand_m": 0.837,
    "thesis_rrtconnect_cost_hand_m": 1.839,
}

_TIME_BINS_S = (0.0, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, np.inf)


def _stats(prefix: str, times_s: list[float]) -> dict[str, float]:
    t = np.asarray(times_s) * 1000.0
    if len(t) == 0:
        return {}
    return {
        f"{prefix}_time_mean_ms": float(t.mean()),
        f"{prefix}_time_median_ms": float(np.median(t)),
        f"{prefix}_time_p95_ms": float(np.percentile(t, 95)),
        f"{prefix}_time_max_ms": float(t.max()),
    }


def _costs(prefix: str, hand: list[float], elbow: list[float]) -> dict[str, float]:
    if not hand:
        return {}
    return {
        f"{prefix}_cost_hand_mean_m": float(np.mean(hand)),
        f"{prefix}_cost_hand_std_m": float(np.std(hand)),
        f"{prefix}_cost_elbow_mean_m": float(np.mean(elbow)),
        f"{prefix}_cost_elbow_std_m": float(np.std(elbow)),
    }


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the planner benchmark; see the module docstring for what runs."""
    from pps_bt.planning.arm_model import goal_postures
    from pps_bt.planning.cspace import CSPACE_PLANNERS, CSpacePlanner
    from pps_bt.planning.multipoint_planner import MultiPointConfig, MultiPointPlanner
    from pps_bt.planning.ompl_rrtstar import seed_ompl
    from pps_bt.planning.scene import tabletop_scene
    from pps_bt.planning.workspace import estimate_workspace

    seed_ompl(seed)
    n_scenes = trials if trials is not None else (20 if quick else 1000)
    n_cspace = 4 if quick else max(10, min(n_scenes, n_scenes // 50))
    cspace_limit_s = 1.0 if quick else 10.0
    sweep_limits_s = (0.02, 0.05, 0.1, 0.2) if quick else (0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5)
    sweep_trials = 2 if quick else 10
    goal_evidence_tries = 50 if quick else 200

    t_ws = time.perf_counter()
    ws = estimate_workspace()
    ws_load_s = time.perf_counter() - t_ws
    config = MultiPointConfig()
    modes = {"proposed": config, "realarm": MultiPointConfig(real_arm=True)}
    planners = {m: MultiPointPlanner(ws, c, seed=seed) for m, c in modes.items()}
    scenes = [tabletop_scene(seed * 100_003 + i) for i in range(n_scenes)]
    load_start = _load()

    # -- batch (§5.3.1): both modes on every scene, one after the other (same load), each
    # plan held to the independent check (the arm's capsules along the followed trajectory)
    rows: dict[str, list[dict[str, Any]]] = {m: [] for m in modes}
    plans: dict[str, list[Any]] = {m: [] for m in modes}
    for scene in scenes:
        for mode, planner in planners.items():
            r = planner.plan(scene)
            plans[mode].append(r)
            rows[mode].append(_verify(r, scene, planner))
    metrics: dict[str, float] = {}
    for mode in modes:
        metrics.update(_batch_metrics(mode, plans[mode], rows[mode]))
    results = plans["proposed"]
    metrics.update({
        "proposed_straight_hand_pct": 100.0 * float(np.mean([_straight(r) for r in results])),
        "proposed_obstacles_mean_count": float(np.mean([len(s.obstacles) - 1 for s in scenes])),
        "workspace_load_ms": ws_load_s * 1000.0,
    })
    solved = [row for row in rows["proposed"] if row["solved"]]
    if solved:
        metrics["proposed_check_fail_pct"] = 100.0 * float(
            np.mean([not row["clear"] for row in solved]))
        metrics["proposed_check_penetrate_pct"] = 100.0 * float(
            np.mean([row["penetrates"] for row in solved]))
        metrics["proposed_check_upper_arm_pct"] = 100.0 * float(
            np.mean([row["first_hit"].startswith("upper arm") for row in solved]))
    # evidence for the real-arm failures: is there any collision-free arm posture at the goal?
    no_goal = []
    for i, (scene, r) in enumerate(zip(scenes, plans["realarm"], strict=True)):
        if not r.success:
            found = goal_postures(planners["realarm"].model, scene, q_start=None,
                                  clearance_m=config.margin_m + config.arm_clearance_m,
                                  tries=goal_evidence_tries, seed=seed + i)
            if not found:
                no_goal.append(i)
    metrics["realarm_no_goal_posture_count"] = float(len(no_goal))
    metrics["realarm_goal_evidence_tries_count"] = float(goal_evidence_tries)
    t_arr = np.asarray([r.plan_time_s for r in results])
    for lo, hi in zip(_TIME_BINS_S[:-1], _TIME_BINS_S[1:], strict=True):
        name = (
            f"proposed_time_{int(lo * 1000)}_to_{'inf' if np.isinf(hi) else int(hi * 1000)}ms_pct"
        )
        metrics[name] = 100.0 * float(np.mean((t_arr >= lo) & (t_arr < hi)))
    metrics["proposed_under_500ms_pct"] = 100.0 * float(np.mean(t_arr < 0.5))
    times = [r.plan_time_s for r in results]

    # -- C-space baselines on the first scenes (§5.3.3)
    baseline: dict[str, float] = dict(_THESIS)
    for name in CSPACE_PLANNERS:
        cs = CSpacePlanner(name, seed=seed)
        c_times, c_hand, c_elbow, p_hand, p_elbow, p_times, solved_times = (
            [],
            [],
            [],
            [],
            [],
            [],
            [],
        )
        n_run = n_scenes if name == "rrtconnect" else n_cspace
        firsts, iks = [], []
        for scene, prop in zip(scenes[:n_run], results[:n_run], strict=True):
            c = cs.plan(scene, time_limit_s=cspace_limit_s)
            c_times.append(c.plan_time_s)
            iks.append(c.ik_time_s)
            if c.success:
                firsts.append(c.first_solution_s)
            p_times.append(prop.plan_time_s)
            if c.success:
                solved_times.append(c.plan_time_s)
                c_hand.append(c.cost_hand_m)
                c_elbow.append(c.cost_elbow_m)
                if prop.success:
                    p_hand.append(prop.cost_hand_m)
                    p_elbow.append(prop.cost_elbow_m)
        baseline[f"{name}_success_pct"] = 100.0 * len(solved_times) / n_run
        baseline[f"{name}_scenes_count"] = float(n_run)
        baseline.update(_stats(f"{name}_first", firsts))
        baseline.update(_stats(f"{name}_ik", iks))
        baseline[f"{name}_time_limit_s"] = cspace_limit_s
        baseline.update(_stats(name, c_times))
        baseline.update(_costs(name, c_hand, c_elbow))
        if p_hand:
            metrics[f"proposed_cost_hand_on_{name}_solved_m"] = float(np.mean(p_hand))
            metrics[f"proposed_cost_elbow_on_{name}_solved_m"] = float(np.mean(p_elbow))
        metrics[f"speedup_vs_{name}_x"] = float(np.mean(c_times)) / max(
            float(np.mean(p_times)), 1e-9
        )

    # -- timeout sweep on one fixed scene (§5.3.2)
    sweep_scene = scenes[_sweep_scene_index(results)]
    sweep_rows = []
    for limit in sweep_limits_s:
        cfg = MultiPointConfig(
            modular_time_s=limit, total_time_s=max(20 * limit, 2.0), refine_ratio=1e9
        )
        sp = MultiPointPlanner(ws, cfg, seed=seed)
        sh, se, st = [], [], []
        for _ in range(sweep_trials):
            r = sp.plan(sweep_scene)
            st.append(r.plan_time_s)
            if r.success:
                sh.append(r.cost_hand_m)
                se.append(r.cost_elbow_m)
        tag = f"sweep_{int(round(limit * 1000))}ms"
        if sh:
            metrics[f"{tag}_cost_hand_mean_m"] = float(np.mean(sh))
            metrics[f"{tag}_cost_elbow_mean_m"] = float(np.mean(se))
        metrics[f"{tag}_time_mean_ms"] = 1000.0 * float(np.mean(st))
        sweep_rows.append((limit, sh, se))

    pictures = _pictures(times, sweep_rows)
    config_out = {
        "scenes": n_scenes,
        "seed": seed,
        "cspace_scenes": n_cspace,
        "cspace_time_limit_s": cspace_limit_s,
        "modular_time_s": config.modular_time_s,
        "total_time_s": config.total_time_s,
        "margin_m": config.margin_m,
        "dilation_m": config.dilation_m,
        "sweep_limits_s": list(sweep_limits_s),
        "sweep_trials": sweep_trials,
        "workspace": {
            "samples": ws.samples,
            "resolution_m": ws.resolution_m,
            "with_torso": ws.with_torso,
            "side": ws.side,
        },
        "pictures": pictures,
        "failures": [f"{i}: {r.message}" for i, r in enumerate(results) if not r.success][:10],
        "realarm_failures": [f"{i}: {r.status.value}: {r.message}"
                             for i, r in enumerate(plans["realarm"]) if not r.success][:20],
        "realarm_no_goal_posture_scenes": no_goal,
        "proposed_check_failures": [f"{i}: {row['first_hit']}" for i, row
                                    in enumerate(rows["proposed"])
                                    if row["solved"] and not row["clear"]][:20],
        "load_avg_1min_start": load_start,
        "load_avg_1min_end": _load(),
    }
    return {"bench": "planner", "metrics": metrics, "baseline": baseline, "config": config_out}


def _load() -> float:
    """The machine's 1-minute load average (other jobs move plan times)."""
    try:
        return float(os.getloadavg()[0])
    except OSError:  # pragma: no cover - not on every platform
        return float("nan")


def _verify(plan: Any, scene: Any, planner: Any) -> dict[str, Any]:
    """A plan held to the independent check (:func:`check_trajectory`)."""
    from pps_bt.planning.supervisor import trajectory_from_plan
    from pps_bt.planning.trajectory_check import check_trajectory

    row: dict[str, Any] = {"solved": plan.success, "clear": False, "penetrates": False,
                           "first_hit": "", "hand_error_m": float("nan")}
    if plan.success:
        c = check_trajectory(trajectory_from_plan(plan), scene, planner.arm.home(),
                             radius_m=planner.config.margin_m, model=planner.model,
                             points=planner.arm)
        row.update(clear=c.clear, penetrates=c.penetrates, first_hit=c.first_hit,
                   hand_error_m=c.max_hand_error_m)
    return row


def _batch_metrics(mode: str, plans: list[Any], rows: list[dict[str, Any]]) -> dict[str, float]:
    n = len(plans)
    ok = [row["solved"] and row["clear"] for row in rows]
    good = [p for p, k in zip(plans, ok, strict=True) if k]
    out: dict[str, float] = {
        f"{mode}_solved_pct": 100.0 * float(np.mean([p.success for p in plans])),
        f"{mode}_success_pct": 100.0 * float(np.mean(ok)),
        f"{mode}_scenes_count": float(n),
        **_stats(mode, [p.plan_time_s for p in plans]),
        **_costs(mode, [p.cost_hand_m for p in good], [p.cost_elbow_m for p in good]),
        f"{mode}_replans_mean_count": float(np.mean([p.replans for p in plans])),
        f"{mode}_via_points_mean_count": float(np.mean([len(p.hand_m) for p in good]))
        if good else 0.0,
    }
    for status in sorted({p.status.value for p in plans if not p.success}):
        out[f"{mode}_{status}_count"] = float(sum(p.status.value == status for p in plans))
    return out


def _straight(plan: Any) -> bool:
    """Whether the hand's path is the straight start-goal segment (no sampling was needed)."""
    if not plan.success:
        return False
    direct = float(np.linalg.norm(plan.hand_m[-1] - plan.hand_m[0]))
    return bool(plan.cost_hand_m - direct < 1e-6)


def _sweep_scene_index(results: list[Any]) -> int:
    """First scene whose hand path needed more than a straight line (else scene 0)."""
    for i, r in enumerate(results):
        if r.success and len(r.hand_m) > 2:
            return i
    return 0


def _pictures(
    times_s: list[float], sweep_rows: list[tuple[float, list[float], list[float]]]
) -> list[str]:
    """Fig. 5.9 (time histogram) and Fig. 5.10 (cost vs modular time) under runs/bench/."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return []
    out = Path("runs") / "bench"
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(times_s)
    labels, pct = [], []
    for lo, hi in zip(_TIME_BINS_S[:-1], _TIME_BINS_S[1:], strict=True):
        labels.append(f"{lo:g}–{hi:g}" if np.isfinite(hi) else f">{lo:g}")
        pct.append(100.0 * float(np.mean((t >= lo) & (t < hi))))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(labels, pct, color="tab:blue")
    for i, p in enumerate(pct):
        ax.text(i, p + 1, f"{p:.1f}%", ha="center", fontsize=8)
    ax.set_xlabel("total planning time [s]")
    ax.set_ylabel("trials [%]")
    ax.set_title(f"multiple-Cartesian-point planner, {len(t)} scenes (cf. Fig. 5.9)")
    fig.tight_layout()
    hist = out / "planner_time_hist.png"
    fig.savefig(hist, dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    for ax, k, name in ((axes[0], 1, "end-effector"), (axes[1], 2, "elbow")):
        xs = [row[0] for row in sweep_rows if row[k]]
        mean = [float(np.mean(row[k])) for row in sweep_rows if row[k]]
        std = [float(np.std(row[k])) for row in sweep_rows if row[k]]
        ax.errorbar(xs, mean, yerr=std, fmt="*", capsize=3)
        ax.set_ylabel(f"{name} cost [m]")
    axes[1].set_xlabel("modular planner time limit [s]")
    axes[0].set_title("cost vs planning time (cf. Fig. 5.10)")
    fig.tight_layout()
    sweep = out / "planner_timeout_sweep.png"
    fig.savefig(sweep, dpi=120)
    plt.close(fig)
    return [str(hist), str(sweep)]
