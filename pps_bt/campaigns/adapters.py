"""The built-in trial kinds over the project's experiments (see :mod:`pps_bt.campaigns.kinds`).

Each adapter runs one trial of an existing experiment from a seed and its parameters and
turns what the experiment reports into a :class:`~pps_bt.campaigns.trial.TrialOutcome`.
The experiments (and the simulator) are imported inside the functions, by the worker that
runs the trial; what a worker builds once (the planner's workspace map, a grasp world)
is kept for its next trials, reset from the seed each time.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any, Literal

from pps_bt.campaigns.errors import CampaignConfigError
from pps_bt.campaigns.trial import SubtaskVerdict, TrialOutcome

__all__ = ["grasp_trial", "planner_trial", "pursuit_trial", "sequential_verdicts"]


def sequential_verdicts(names: tuple[str, ...], passed: tuple[bool, ...]
                        ) -> dict[str, SubtaskVerdict]:
    """Sub-task verdicts in sequence: successes up to the first that did not pass, which
    failed; the rest not reached. ``passed`` may be shorter than ``names``."""
    out: dict[str, SubtaskVerdict] = {}
    for i, name in enumerate(names):
        if out and list(out.values())[-1] != "success":
            out[name] = "not reached"
        else:
            out[name] = "success" if i < len(passed) and passed[i] else "failed"
    return out


# ------------------------------------------------------------------------------ planner
@cache
def _workspace() -> Any:
    from pps_bt.planning.workspace import estimate_workspace

    return estimate_workspace()


@cache
def _checker() -> Any:
    """The planner as it ships, whose arm model and margins the check uses (as
    ``pps-bt bench planner`` does for every mode)."""
    from pps_bt.planning.multipoint_planner import MultiPointConfig, MultiPointPlanner

    return MultiPointPlanner(_workspace(), MultiPointConfig(), seed=0)


def planner_trial(seed: int, mode: Literal["proposed", "points"] = "proposed",
                  scene: int = -1, modular_iterations: int = 0) -> TrialOutcome:
    """One tabletop scene of thesis §5.3 planned by the multiple-point planner and held to
    the independent check (the arm's capsules along the joint trajectory).

    Args:
        seed: the planner's (and OMPL's) seed; also the scene's unless ``scene`` is given.
        mode: ``proposed`` (as it ships, held to the real arm) or ``points`` (the thesis'
            Cartesian plan of points alone, ``real_arm=False``).
        scene: the scene's seed (:func:`~pps_bt.planning.scene.tabletop_scene`); -1: ``seed``.
        modular_iterations: RRT* iterations of each modular call (the planner's budget,
            the sweep of thesis Fig. 5.10); 0: as it ships.

    Returns:
        sub-tasks ``Solve`` (the planner says SOLVED) and ``Check`` (the plan passes the
        check); metrics ``plan_wall_s`` (the plan's wall-clock time) [s],
        ``cost_hand_m`` / ``cost_elbow_m`` (Eq. 5.3, NaN unless both pass) [m],
        ``replans_count``, ``obstacles_count``.
    """
    from dataclasses import replace

    from pps_bt.planning.multipoint_planner import MultiPointConfig, MultiPointPlanner
    from pps_bt.planning.ompl_rrtstar import seed_ompl
    from pps_bt.planning.scene import tabletop_scene
    from pps_bt.planning.supervisor import trajectory_from_plan
    from pps_bt.planning.trajectory_check import check_trajectory

    if modular_iterations < 0:
        raise CampaignConfigError(f"modular_iterations = {modular_iterations} must be >= 0")
    config = MultiPointConfig(real_arm=mode == "proposed")
    if modular_iterations:
        config = replace(config, modular_iterations=modular_iterations)
    seed_ompl(seed)
    planner = MultiPointPlanner(_workspace(), config, seed=seed)
    sc = tabletop_scene(seed if scene < 0 else scene)
    plan = planner.plan(sc)
    checker = _checker()
    clear, why = False, plan.message
    if plan.success:
        c = check_trajectory(trajectory_from_plan(plan, arm=checker.model), sc,
                             checker.arm.home(), radius_m=checker.config.margin_m,
                             model=checker.model, points=checker.arm)
        clear = bool(c.clear)
        why = "" if clear else f"the independent check: {c.first_hit}"
    ok = plan.success and clear
    return TrialOutcome(
        success=ok, subtasks=sequential_verdicts(("Solve", "Check"), (plan.success, clear)),
        metrics={"plan_wall_s": plan.plan_time_s,
                 "cost_hand_m": plan.cost_hand_m if ok else math.nan,
                 "cost_elbow_m": plan.cost_elbow_m if ok else math.nan,
                 "replans_count": plan.replans,
                 "obstacles_count": len(sc.obstacles) - 1},
        failure="" if ok else f"{plan.status.value}: {why}",
        data={"status": plan.status.value, "via_points": len(plan.hand_m),
              "wall_capped": bool(plan.wall_capped)})


# ------------------------------------------------------------------------------ grasp
_GRASP_WORLDS: dict[tuple[str, bool], Any] = {}


def grasp_trial(seed: int, prop: str = "box", cloud: Literal["true", "perceived"] = "true",
                place: bool = True, target: str = "table") -> TrialOutcome:
    """One pick (and place) of ``prop`` on Table 2 by the skills, judged by the ground
    truth (:func:`~pps_bt.experiments.grasp_trial.pick_trial`; the world is built once
    per worker and prop, reset from ``seed`` every trial).

    Returns:
        sub-tasks ``Perceive`` (a cloud of the prop), ``Grasp`` (it rose with the hand),
        ``Place`` (it ended upright on the spot; only with ``place``); metrics
        ``grasp_s``, ``reach_s``, ``place_s`` (simulated time) [s], ``prop_rise_m``,
        ``place_error_m`` [m].
    """
    from pps_bt.experiments.grasp_trial import pick_trial
    from pps_bt.sim import World, WorldConfig

    key = (prop, cloud == "perceived")
    if key not in _GRASP_WORLDS:
        _GRASP_WORLDS[key] = World(WorldConfig(seed=seed, props=(prop,), eyes=key[1]))
    r = pick_trial(_GRASP_WORLDS[key], prop, seed, cloud, place, target=target)
    names = ("Perceive", "Grasp", "Place") if place else ("Perceive", "Grasp")
    passed = (r.get("grasp_status") != "no cloud", bool(r["held_truth"]),
              bool(r["placed_truth"]))
    verdicts = sequential_verdicts(names, passed[:len(names)])
    ok = all(v == "success" for v in verdicts.values())
    failed = next((n for n, v in verdicts.items() if v == "failed"), "")
    why = {"Perceive": "no cloud of the prop",
           "Grasp": f"not held ({r.get('grasp_status')}: {r.get('grasp_message', '')})",
           "Place": f"not placed ({r.get('place_status')}: {r.get('place_message', '')})"}
    metric_keys = ("grasp_s", "reach_s", "place_s", "prop_rise_m", "place_error_m")
    return TrialOutcome(
        success=ok, subtasks=verdicts,
        metrics={k: float(r[k]) if isinstance(r.get(k), int | float) else math.nan
                 for k in metric_keys},
        failure=why.get(failed, ""),
        data={k: r.get(k) for k in ("grasp_status", "grasp_reason", "verdict", "side",
                                    "attempts", "verdict_correct", "place_status")})


# ------------------------------------------------------------------------------ pursuit
def pursuit_trial(seed: int, hand_back: bool = True, chest: bool | None = None) -> TrialOutcome:
    """One safety run: a fresh partner drawn from ``seed`` whose head chases the arm
    (:func:`~pps_bt.experiments.pursuit.run_pursuit_case`).

    Returns:
        success: the run meets its goal (no head contact, and the head kept
        :data:`~pps_bt.experiments.pursuit.GOAL_M` away wherever the joint ranges allow);
        sub-tasks ``No contact``, ``Keep distance``; every number of the run's report as
        a metric (``head_closest_m``, ``hand_closest_m``, ``duration_s``, ...; counts of
        steps as ``..._count``), the whole report as data.
    """
    from pps_bt.experiments.pursuit import GOAL_M, PursuitCase, run_pursuit_case

    report = run_pursuit_case(PursuitCase.sample(seed), hand_back=hand_back, chest=chest)
    no_contact = report["head_contact_steps"] == 0
    keeps = report["head_closest_m"] >= GOAL_M or not report["retreat_allowed"]
    metrics: dict[str, float] = {}
    for k, v in report.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or k == "seed":
            continue
        name = k if k.endswith(("_m", "_s", "_rad", "_rad_s", "_m_s")) else \
            k.removesuffix("_steps") + "_steps_count" if k.endswith("_steps") else k
        metrics[name] = float(v)
    failure = "" if report["meets_goal"] else (
        f"head contact ({report['head_contact_steps']} steps)" if not no_contact else
        f"head at {report['head_closest_m']:.3f} m < {GOAL_M} m: {report['diagnosis']}")
    return TrialOutcome(
        success=bool(report["meets_goal"]),
        subtasks=sequential_verdicts(("No contact", "Keep distance"), (no_contact, keeps)),
        metrics=metrics, failure=failure, data=report)
