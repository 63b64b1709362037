"""``pps-bt bench planner``: the experiments of §5.3 on seeded tabletop scenes.

Every plan counts as a success only when it is SOLVED **and** passes the independent check
(:func:`~pps_bt.planning.trajectory_check.check_trajectory`: the arm's capsules, by forward
kinematics of the full model, along the joint trajectory the controller would follow,
against the boxes; never the planner's own points).

* **Batch** (§5.3.1, Fig. 5.9): the proposed planner as it ships (``proposed_*``:
  ``MultiPointConfig()``, held to the real arm) on ``trials`` scenes (1000 by default, 20
  with ``--quick``); on the same scenes, one after the other so they see the same load,
  the baselines: the thesis' Cartesian plan of points alone (``points_*``,
  ``real_arm=False``, followed by differential IK in the check) and OMPL RRTConnect over
  the 10 torso and arm joints (``rrtconnect_*``) on the same capsules, motion resolution
  and goal postures (:class:`CSpacePlanner`). ``*_success_pct`` under the check,
  ``*_solved_pct`` what the planner claims, ``*_check_fail_pct`` the share of SOLVED plans
  that fail the check; plan time p50/p95/mean/max (wall clock) and the planning thread's
  CPU time (``proposed_cpu_*``, ``points_cpu_*``: the cost apart from waiting for the
  cores of a loaded machine); the time ratios
  ``time_p50_vs_<baseline>_x`` (baseline p50 / proposed p50; > 1: the proposed is
  faster). For every proposed failure, ``goal_postures`` searches for any collision-free
  arm posture at the goal (200 IK runs, 50 with ``--quick``):
  ``proposed_no_goal_posture_count``. The thesis' time bins, EE and elbow cost (Eq. 5.3,
  on the plans that pass), the share of plans found without a Cartesian search
  (``proposed_shortcut_pct``), and the plans the safety-net wall time ended
  (``proposed_wall_capped_count``; the budgets are counts, so normally 0); the plans
  whose hand's goal was raised above the goal box's centre (``proposed_goal_raised_count``,
  the scenes and heights in ``config.goal_raised_scenes``).
* **C-space RRT*, PRM*** (§5.3.3, Tables 5.1–5.3) on the first scenes (10 s each as in
  the thesis; 1 s and 4 scenes with ``--quick``): success under the check, time to the
  first solution (``*_first_time_*``), IK time apart (``*_ik_time_*``), cost at the limit.
* **Budget sweep** (§5.3.2, Fig. 5.10): the Cartesian RRT*s of the points mode on one
  fixed scene, the modular budget (RRT* iterations; the thesis steps a time limit)
  stepped up, RRT* refining for the whole budget; EE and elbow cost and the mean plan
  time per step. Each trial plans with its own seed (the planner is deterministic by
  seed).

Metrics are the proposed planner's; the baselines measured in this run and the thesis'
published numbers go under ``baseline``. Pictures go to ``runs/bench/``.

The batch's scenes run through the campaign runner (:func:`pps_bt.campaigns.run_trials`),
one trial per scene (:func:`scene_trial`: the three planners on it, one after the other),
on one worker process, so the scenes run one at a time as the timings assume; the C-space
RRT*/PRM* rows and the sweep run in this process. The same trials make a campaign
(``kind: pps_bt.experiments.bench_planner:scene_trial``) on more workers or on Ray.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from pps_bt.campaigns import Trial, TrialOutcome, TrialResult, run_trials

__all__ = ["MODES", "SCENE_KIND", "rows_of", "run", "scene_seed", "scene_trial",
           "scene_trials"]

MODES = ("proposed", "points", "rrtconnect")
"""The planners of the batch, in the order each scene runs them."""

SCENE_KIND = "pps_bt.experiments.bench_planner:scene_trial"
"""The campaign trial kind of one batch scene (:func:`scene_trial`)."""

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
    t = np.asarray(times_s, dtype=float) * 1000.0
    t = t[np.isfinite(t)]  # a crashed scene's CPU time is unknown
    if len(t) == 0:
        return {}
    return {
        f"{prefix}_time_mean_ms": float(t.mean()),
        f"{prefix}_time_p50_ms": float(np.median(t)),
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
    from pps_bt.planning.cspace import CSpacePlanner
    from pps_bt.planning.multipoint_planner import MultiPointConfig, MultiPointPlanner
    from pps_bt.planning.ompl_rrtstar import seed_ompl
    from pps_bt.planning.scene import tabletop_scene

    seed_ompl(seed)
    n_scenes = trials if trials is not None else (20 if quick else 1000)
    n_cspace = min(n_scenes, 4 if quick else 5)
    cspace_limit_s = 1.0 if quick else 10.0
    sweep_iterations = (200, 500, 1000, 2000) if quick else (1000, 5000, 10000, 15000)
    sweep_trials = 2 if quick else 5
    goal_evidence_tries = 50 if quick else 200

    t_ws = time.perf_counter()
    ws = _workspace()
    ws_load_s = time.perf_counter() - t_ws
    config = MultiPointConfig()
    planner = _planners(seed)[0]
    slack_m = config.margin_m + config.arm_clearance_m  # the links as the planner holds them
    scenes = [tabletop_scene(scene_seed(seed, i)) for i in range(n_scenes)]

    # -- batch (§5.3.1): the planner and its two baselines on every scene, one after the
    # other (same load), each plan held to the independent check; one trial per scene
    # through the campaign runner, on one worker
    results = run_trials(scene_trials(seed, n_scenes, cspace_limit_s, goal_evidence_tries),
                         workers=1, on_result=_show)
    runs = rows_of(results)
    baseline: dict[str, float] = dict(_THESIS)
    metrics = _batch_metrics("proposed", runs["proposed"])
    metrics.update(_stats("proposed_cpu", [row["cpu_s"] for row in runs["proposed"]]))
    baseline.update(_stats("points_cpu", [row["cpu_s"] for row in runs["points"]]))
    for name in ("points", "rrtconnect"):
        baseline.update(_batch_metrics(name, runs[name]))
        metrics[f"time_p50_vs_{name}_x"] = baseline[f"{name}_time_p50_ms"] / max(
            metrics["proposed_time_p50_ms"], 1e-9)
        metrics[f"time_p95_vs_{name}_x"] = baseline[f"{name}_time_p95_ms"] / max(
            metrics["proposed_time_p95_ms"], 1e-9)
    baseline.update(_stats("rrtconnect_ik", [row["ik_time_s"] for row in runs["rrtconnect"]]))
    proposed = runs["proposed"]
    metrics.update({
        "proposed_shortcut_pct": 100.0 * float(np.mean([row["shortcut"] for row in proposed])),
        "proposed_wall_capped_count": float(sum(row["wall_capped"] for row in proposed)),
        "proposed_goal_raised_count": float(sum(row["solved"] and row["goal_raise_m"] > 0
                                                for row in proposed)),
        "proposed_obstacles_mean_count": float(np.mean([len(s.obstacles) - 1 for s in scenes])),
        "workspace_load_ms": ws_load_s * 1000.0,
    })
    # evidence for the failures (searched in each failed scene's trial): is there any
    # collision-free arm posture at the goal?
    no_goal = [i for i, row in enumerate(proposed) if row["no_goal_posture"]]
    metrics["proposed_no_goal_posture_count"] = float(len(no_goal))
    metrics["proposed_goal_evidence_tries_count"] = float(goal_evidence_tries)
    t_arr = np.asarray([row["time_s"] for row in proposed])
    for lo, hi in zip(_TIME_BINS_S[:-1], _TIME_BINS_S[1:], strict=True):
        name = (
            f"proposed_time_{int(lo * 1000)}_to_{'inf' if np.isinf(hi) else int(hi * 1000)}ms_pct"
        )
        metrics[name] = 100.0 * float(np.mean((t_arr >= lo) & (t_arr < hi)))
    metrics["proposed_under_500ms_pct"] = 100.0 * float(np.mean(t_arr < 0.5))

    # -- C-space RRT* and PRM* on the first scenes (§5.3.3)
    for name in ("rrtstar", "prmstar"):
        cs = CSpacePlanner(name, margin_m=slack_m)
        rows = [_verify_cspace(cs.plan(scene, time_limit_s=cspace_limit_s), scene, planner)
                for scene in scenes[:n_cspace]]
        baseline.update(_batch_metrics(name, rows))
        baseline.update(_stats(f"{name}_first", [row["first_s"] for row in rows
                                                 if row["solved"]]))
        baseline.update(_stats(f"{name}_ik", [row["ik_time_s"] for row in rows]))
        baseline[f"{name}_time_limit_s"] = cspace_limit_s

    # -- budget sweep of the Cartesian RRT*s on one fixed scene (§5.3.2)
    sweep_scene = scenes[_sweep_scene_index(runs["points"])]
    sweep_rows = []
    for budget in sweep_iterations:
        cfg = MultiPointConfig(modular_iterations=budget, refine_ratio=1e9, real_arm=False,
                               wall_cap_s=60.0)
        sh, se, st = [], [], []
        for trial in range(sweep_trials):
            r = MultiPointPlanner(ws, cfg, seed=seed * 1000 + trial).plan(sweep_scene)
            st.append(r.plan_time_s)
            if r.success:
                sh.append(r.cost_hand_m)
                se.append(r.cost_elbow_m)
        tag = f"sweep_{budget}it"
        if sh:
            metrics[f"{tag}_cost_hand_mean_m"] = float(np.mean(sh))
            metrics[f"{tag}_cost_elbow_mean_m"] = float(np.mean(se))
        metrics[f"{tag}_time_mean_ms"] = 1000.0 * float(np.mean(st))
        sweep_rows.append((float(budget), sh, se))

    pictures = _pictures(list(t_arr), sweep_rows)
    config_out = {
        "scenes": n_scenes,
        "seed": seed,
        "cspace_scenes": n_cspace,
        "cspace_time_limit_s": cspace_limit_s,
        "modular_iterations": config.modular_iterations,
        "max_replans": config.max_replans,
        "wall_cap_s": config.wall_cap_s,
        "margin_m": config.margin_m,
        "arm_clearance_m": config.arm_clearance_m,
        "dilation_m": config.dilation_m,
        "sweep_iterations": list(sweep_iterations),
        "sweep_trials": sweep_trials,
        "workspace": {
            "samples": ws.samples,
            "resolution_m": ws.resolution_m,
            "with_torso": ws.with_torso,
            "side": ws.side,
        },
        "pictures": pictures,
        "failures": [f"{i}: {row['status']}: {row['why']}"
                     for i, row in enumerate(runs["proposed"]) if not row["ok"]][:20],
        "no_goal_posture_scenes": no_goal,
        "goal_raised_scenes": {str(i): row["goal_raise_m"] for i, row in enumerate(proposed)
                               if row["solved"] and row["goal_raise_m"] > 0},
        "points_check_failures": [f"{i}: {row['first_hit']}" for i, row
                                  in enumerate(runs["points"])
                                  if row["solved"] and not row["clear"]][:20],
    }
    return {"bench": "planner", "metrics": metrics, "baseline": baseline, "config": config_out}


# ------------------------------------------------------------------------------ scenes
@cache
def _workspace() -> Any:
    """The planner's workspace map (built or loaded once per process)."""
    from pps_bt.planning.workspace import estimate_workspace

    return estimate_workspace()


@cache
def _planners(planner_seed: int) -> tuple[Any, Any, Any]:
    """(the proposed planner as it ships, the plan of points, RRTConnect over the joints),
    built once per process and seed; a plan depends on the scene and the seed only."""
    from pps_bt.planning.cspace import CSpacePlanner
    from pps_bt.planning.multipoint_planner import MultiPointConfig, MultiPointPlanner

    config = MultiPointConfig()
    planner = MultiPointPlanner(_workspace(), config, seed=planner_seed)
    points = MultiPointPlanner(_workspace(), MultiPointConfig(real_arm=False), seed=planner_seed)
    rrtconnect = CSpacePlanner("rrtconnect", margin_m=config.margin_m + config.arm_clearance_m)
    return planner, points, rrtconnect


def scene_seed(seed: int, i: int) -> int:
    """The seed of the bench's scene ``i`` (:func:`~pps_bt.planning.scene.tabletop_scene`)
    for the bench seed ``seed``."""
    return seed * 100_003 + i


def scene_trials(seed: int, n: int, cspace_time_limit_s: float = 10.0,
                 evidence_tries: int = 200) -> list[Trial]:
    """The batch's ``n`` scenes as campaign trials (kind :data:`SCENE_KIND`), in order.

    Args:
        seed: the bench seed (the planners' seed; scene ``i`` is
            :func:`scene_seed` ``(seed, i)``).
        n: scenes.
        cspace_time_limit_s: RRTConnect's time limit per scene [s].
        evidence_tries: IK runs looking for a clear goal posture where the proposed
            planner fails.
    """
    from pps_bt.planning.multipoint_planner import MultiPointConfig

    cap_s = MultiPointConfig().wall_cap_s  # each multiple-point plan's safety net
    limit_s = 2 * cap_s + cspace_time_limit_s + 120.0  # and the checks, the evidence
    return [Trial(SCENE_KIND, scene_seed(seed, i),
                  {"planner_seed": seed, "evidence_seed": seed + i,
                   "evidence_tries": evidence_tries,
                   "cspace_time_limit_s": float(cspace_time_limit_s)}, time_limit_s=limit_s)
            for i in range(n)]


def scene_trial(seed: int, planner_seed: int = 0, evidence_seed: int = -1,
                evidence_tries: int = 200, cspace_time_limit_s: float = 10.0) -> TrialOutcome:
    """One batch scene (§5.3.1): the proposed planner, the plan of points and RRTConnect on
    it, one after the other, each plan held to the independent check.

    Args:
        seed: the scene's seed (:func:`~pps_bt.planning.scene.tabletop_scene`).
        planner_seed: the planners' seed (the bench seed).
        evidence_seed, evidence_tries: where the proposed planner fails, the IK search
            for any collision-free arm posture at the goal
            (:func:`~pps_bt.planning.arm_model.goal_postures`); 0 tries: no search. The
            bench seeds it with its seed plus the scene's index; -1: the scene's seed
            (the same for bench seed 0).
        cspace_time_limit_s: RRTConnect's time limit [s].

    Returns:
        success: the proposed plan is SOLVED and passes the check (sub-tasks ``Solve``,
        ``Check``). Metrics per planner ``M`` of :data:`MODES`: ``M_solved_count``,
        ``M_check_clear_count``, ``M_check_penetrates_count`` (0 or 1), ``M_cost_hand_m``
        and ``M_cost_elbow_m`` (Eq. 5.3, NaN unless the plan passes), ``M_plan_wall_s``
        (wall clock) [s]; for the multiple-point modes ``M_plan_cpu_s`` (the planning
        thread's CPU time) [s], ``M_replans_count``, ``M_via_points_count``; for
        RRTConnect ``rrtconnect_ik_wall_s``, ``rrtconnect_first_solution_wall_s`` [s];
        ``proposed_shortcut_count`` (found without a Cartesian search),
        ``proposed_goal_raise_m`` [m], ``proposed_no_goal_posture_count`` (failed and the
        search found no clear posture), ``obstacles_count``. Data: per planner its
        ``status``, ``why`` and the check's ``first_hit``; ``proposed_wall_capped``
        (the plan's safety-net wall time ended it: a property of the machine's load, so
        not a metric).
    """
    from pps_bt.campaigns.adapters import sequential_verdicts
    from pps_bt.planning.arm_model import goal_postures
    from pps_bt.planning.scene import tabletop_scene

    planner, points, rrtconnect = _planners(planner_seed)
    scene = tabletop_scene(seed)
    plan = planner.plan(scene)
    rows = {"proposed": _verify(plan, scene, planner),
            "points": _verify(points.plan(scene), scene, planner),
            "rrtconnect": _verify_cspace(rrtconnect.plan(scene, time_limit_s=cspace_time_limit_s),
                                         scene, planner)}
    no_goal = False
    if not plan.success and evidence_tries > 0:
        no_goal = not goal_postures(planner.model, scene, clearance_m=planner.config.margin_m,
                                    tries=evidence_tries,
                                    seed=seed if evidence_seed < 0 else evidence_seed)
    metrics: dict[str, float] = {}
    data: dict[str, Any] = {}
    for mode, row in rows.items():
        metrics.update({
            f"{mode}_solved_count": float(row["solved"]),
            f"{mode}_check_clear_count": float(row["clear"]),
            f"{mode}_check_penetrates_count": float(row["penetrates"]),
            f"{mode}_cost_hand_m": row["cost_hand_m"] if row["ok"] else math.nan,
            f"{mode}_cost_elbow_m": row["cost_elbow_m"] if row["ok"] else math.nan,
            f"{mode}_plan_wall_s": row["time_s"]})
        if "plan" in row:
            p = row["plan"]
            metrics.update({f"{mode}_plan_cpu_s": p.plan_cpu_s,
                            f"{mode}_replans_count": float(p.replans),
                            f"{mode}_via_points_count": float(len(p.hand_m))})
        data[mode] = {"status": row["status"], "why": row["why"], "first_hit": row["first_hit"]}
    metrics.update({
        "rrtconnect_ik_wall_s": rows["rrtconnect"]["ik_time_s"],
        "rrtconnect_first_solution_wall_s": rows["rrtconnect"]["first_s"],
        "proposed_shortcut_count": float(plan.success and plan.modular_calls == 0),
        "proposed_goal_raise_m": float(plan.goal_raise_m),
        "proposed_no_goal_posture_count": float(no_goal),
        "obstacles_count": float(len(scene.obstacles) - 1)})
    data["proposed_wall_capped"] = bool(plan.wall_capped)
    ok = bool(rows["proposed"]["ok"])
    return TrialOutcome(
        success=ok, subtasks=sequential_verdicts(("Solve", "Check"),
                                                 (plan.success, rows["proposed"]["clear"])),
        metrics=metrics, data=data,
        failure="" if ok else f"{rows['proposed']['status']}: {rows['proposed']['why']}")


def rows_of(results: Sequence[TrialResult]) -> dict[str, list[dict[str, Any]]]:
    """Per planner of :data:`MODES`, one row per scene result of :func:`scene_trial` (in
    order): what the bench aggregates. A scene whose trial crashed or ran out of time
    counts as unsolved for all three, its time the trial's."""
    out: dict[str, list[dict[str, Any]]] = {mode: [] for mode in MODES}
    for r in results:
        m = r.metrics
        for mode in MODES:
            if r.status != "ok":
                row = _row(False, r.status, r.reason, r.wall_s)
                row.update(cost_hand_m=0.0, cost_elbow_m=0.0, cpu_s=math.nan, ik_time_s=math.nan,
                           first_s=math.nan, shortcut=False, goal_raise_m=0.0,
                           no_goal_posture=False, wall_capped=False, replans=0.0,
                           via_points=0.0)
                if mode == "rrtconnect":
                    for k in ("cpu_s", "replans", "via_points"):
                        row.pop(k)
                out[mode].append(row)
                continue
            d = r.data[mode]
            clear = bool(m[f"{mode}_check_clear_count"])
            row = _row(bool(m[f"{mode}_solved_count"]), d["status"], d["why"],
                       m[f"{mode}_plan_wall_s"])
            row.update(clear=clear, ok=row["solved"] and clear, first_hit=d["first_hit"],
                       penetrates=bool(m[f"{mode}_check_penetrates_count"]),
                       cost_hand_m=m[f"{mode}_cost_hand_m"],
                       cost_elbow_m=m[f"{mode}_cost_elbow_m"])
            if mode == "rrtconnect":
                row.update(ik_time_s=m["rrtconnect_ik_wall_s"],
                           first_s=m["rrtconnect_first_solution_wall_s"])
            else:
                row.update(cpu_s=m[f"{mode}_plan_cpu_s"], replans=m[f"{mode}_replans_count"],
                           via_points=m[f"{mode}_via_points_count"])
            if mode == "proposed":
                row.update(shortcut=bool(m["proposed_shortcut_count"]),
                           goal_raise_m=m["proposed_goal_raise_m"],
                           no_goal_posture=bool(m["proposed_no_goal_posture_count"]),
                           wall_capped=bool(r.data["proposed_wall_capped"]))
            out[mode].append(row)
    return out


def _show(result: TrialResult) -> None:
    """A scene whose trial crashed or ran out of time, on stderr (the rest is quiet)."""
    if result.status != "ok":
        print(f"[bench planner] scene seed {result.trial.seed}: {result.reason}",
              file=sys.stderr, flush=True)


def _verify(plan: Any, scene: Any, planner: Any) -> dict[str, Any]:
    """A multiple-point plan held to the independent check (:func:`check_trajectory`)."""
    from pps_bt.planning.supervisor import trajectory_from_plan

    row = _row(plan.success, plan.status.value, plan.message, plan.plan_time_s)
    row.update(plan=plan, cost_hand_m=plan.cost_hand_m if plan.success else 0.0,
               cost_elbow_m=plan.cost_elbow_m if plan.success else 0.0)
    if plan.success:
        _check(row, trajectory_from_plan(plan, arm=planner.model), scene, planner)
    return row


def _verify_cspace(plan: Any, scene: Any, planner: Any) -> dict[str, Any]:
    """A C-space plan held to the same check: its joint path, linear between via points."""
    from pps_bt.planning.supervisor import CartesianTrajectory

    row = _row(plan.success, plan.status.value, plan.message, plan.plan_time_s)
    row.update(ik_time_s=plan.ik_time_s, first_s=plan.first_solution_s,
               cost_hand_m=plan.cost_hand_m if plan.success else 0.0,
               cost_elbow_m=plan.cost_elbow_m if plan.success else 0.0)
    if plan.success:
        q = np.asarray(plan.path_q)
        hands = np.array([planner.model.control_points(qi)["hand"] for qi in q])
        traj = CartesianTrajectory(times_s=np.arange(len(q), dtype=float),
                                   via_points_m={"hand": hands}, joints_rad=q,
                                   arm=planner.model)
        _check(row, traj, scene, planner)
    return row


def _row(solved: bool, status: str, why: str, time_s: float) -> dict[str, Any]:
    return {"solved": solved, "status": status, "why": why, "time_s": time_s, "ok": False,
            "clear": False, "penetrates": False, "first_hit": ""}


def _check(row: dict[str, Any], traj: Any, scene: Any, planner: Any) -> None:
    from pps_bt.planning.trajectory_check import check_trajectory

    c = check_trajectory(traj, scene, planner.arm.home(), radius_m=planner.config.margin_m,
                         model=planner.model, points=planner.arm)
    row.update(clear=c.clear, penetrates=c.penetrates, first_hit=c.first_hit, ok=c.clear)
    if not c.clear:
        row["why"] = f"the independent check: {c.first_hit}"


def _batch_metrics(mode: str, rows: list[dict[str, Any]]) -> dict[str, float]:
    good = [row for row in rows if row["ok"]]
    solved = [row for row in rows if row["solved"]]
    out: dict[str, float] = {
        f"{mode}_success_pct": 100.0 * len(good) / max(len(rows), 1),
        f"{mode}_solved_pct": 100.0 * len(solved) / max(len(rows), 1),
        f"{mode}_scenes_count": float(len(rows)),
        **_stats(mode, [row["time_s"] for row in rows]),
        **_costs(mode, [row["cost_hand_m"] for row in good],
                 [row["cost_elbow_m"] for row in good]),
    }
    if solved:
        out[f"{mode}_check_fail_pct"] = 100.0 * float(np.mean([not r["clear"] for r in solved]))
        out[f"{mode}_check_penetrate_pct"] = 100.0 * float(
            np.mean([r["penetrates"] for r in solved]))
        out[f"{mode}_check_upper_arm_pct"] = 100.0 * float(
            np.mean([r["first_hit"].startswith("upper arm") for r in solved]))
    if rows and "replans" in rows[0]:
        out[f"{mode}_replans_mean_count"] = float(np.mean([row["replans"] for row in rows]))
        if good:
            out[f"{mode}_via_points_mean_count"] = float(
                np.mean([row["via_points"] for row in good]))
    for status in sorted({row["status"] for row in rows if not row["solved"]}):
        out[f"{mode}_{status}_count"] = float(sum(row["status"] == status for row in rows))
    return out


def _sweep_scene_index(rows: list[dict[str, Any]]) -> int:
    """First scene whose hand path needed more than a straight line (else scene 0)."""
    for i, row in enumerate(rows):
        if row["solved"] and row["via_points"] > 2:
            return i
    return 0


def _pictures(
    times_s: list[float], sweep_rows: list[tuple[float, list[float], list[float]]]
) -> list[str]:
    """Fig. 5.9 (time histogram) and Fig. 5.10 (cost vs modular budget) under runs/bench/."""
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
    axes[1].set_xlabel("modular planner budget [RRT* iterations]")
    axes[0].set_title("cost vs planning budget (cf. Fig. 5.10)")
    fig.tight_layout()
    sweep = out / "planner_timeout_sweep.png"
    fig.savefig(sweep, dpi=120)
    plt.close(fig)
    return [str(hist), str(sweep)]
