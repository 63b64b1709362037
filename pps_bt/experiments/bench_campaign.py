"""``pps-bt bench campaign``: what the campaign runner costs, on this machine.

Three backends run the same trials: the local process pool with 1 and with 2 workers
(``local1_*``, ``local2_*``) and Ray with 2 actors on a local cluster started for the
bench (``ray2_*``; ``ray_start_s`` its start-up). Two trial kinds:

* ``probe`` (:mod:`pps_bt.campaigns.probe`, a trial of ~50 µs): what the runner itself
  costs. ``*_overhead_per_trial_ms``: from the first result to the last, the time per
  trial per worker minus the trials' own time (dispatch, pickling, journal write, the
  result's way back), goal ≤ 50 ms (``overhead_goal_ms``); ``*_probe_trials_per_s``
  the runner's ceiling; ``*_first_result_s`` from the call to the first result (the
  workers' start-up).
* ``planner`` (one tabletop scene planned and checked, :func:`~pps_bt.campaigns.adapters.
  planner_trial`, mode ``proposed``): a real trial. ``*_planner_trials_per_s`` over the
  whole call, start-up included (x 60 for trials per minute); ``*_planner_wall_s`` the
  whole call; ``*_worker_rss_max_mb``: the largest resident memory of a worker after a
  planner trial [MiB].

``backends_agree_pct``: the share of trials whose outcome (status, success, sub-tasks,
metrics) is the same on all three backends (goal 100; ``config.disagreements`` lists the
others with each backend's verdict). Each call journals to a temporary
file, as a campaign does. ``--quick``: 100 probes and 6 scenes per backend;
default 400 and 40; ``--trials N`` sets the scenes.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from pps_bt.campaigns import Trial, TrialResult, run_trials

__all__ = ["OVERHEAD_GOAL_MS", "run"]

OVERHEAD_GOAL_MS = 50.0
"""The runner's own cost per trial the issue asks for [ms]."""


def _timed(trials: list[Trial], workers: int, ray: str | None, journal: Path
           ) -> tuple[list[TrialResult], float, list[float]]:
    """(results, wall of the call [s], perf_counter of each result's arrival)."""
    arrivals: list[float] = []
    t0 = time.perf_counter()
    results = run_trials(trials, workers=workers, ray=ray, journal=journal,
                         on_result=lambda r: arrivals.append(time.perf_counter()))
    return results, time.perf_counter() - t0, [a - t0 for a in arrivals]


def _backend(name: str, workers: int, ray: str | None, probes: list[Trial],
             scenes: list[Trial], tmp: Path, out: dict[str, float]
             ) -> list[TrialResult]:
    results, wall, arrivals = _timed(probes, workers, ray, tmp / f"{name}_probe.jsonl")
    span = arrivals[-1] - arrivals[0]
    own = sum(r.wall_s for r in results[1:]) / max(len(results) - 1, 1)
    out[f"{name}_first_result_s"] = round(arrivals[0], 3)
    out[f"{name}_probe_trials_per_s"] = round((len(results) - 1) / span, 1)
    out[f"{name}_overhead_per_trial_ms"] = round(
        1e3 * (span * workers / (len(results) - 1) - own), 3)
    planned, wall, _ = _timed(scenes, workers, ray, tmp / f"{name}_planner.jsonl")
    out[f"{name}_planner_wall_s"] = round(wall, 2)
    out[f"{name}_planner_trials_per_s"] = round(len(planned) / wall, 3)
    out[f"{name}_worker_rss_max_mb"] = round(max(r.rss_mb for r in planned), 1)
    out[f"{name}_planner_success_pct"] = round(
        100.0 * sum(r.success for r in planned) / len(planned), 1)
    return results + planned


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; see the module docstring (``trials``: planner scenes)."""
    import ray

    n_probe = 100 if quick else 400
    n_scenes = trials if trials is not None else (6 if quick else 40)
    probes = [Trial("probe", 1000 * seed + k) for k in range(n_probe)]
    scenes = [Trial("planner", 1000 * seed + k, {"mode": "proposed"}) for k in range(n_scenes)]
    load0 = os.getloadavg()[0]
    metrics: dict[str, float] = {}
    outcomes: dict[str, list[TrialResult]] = {}
    with tempfile.TemporaryDirectory(prefix="pps_bt_bench_campaign_") as d:
        tmp = Path(d)
        outcomes["local1"] = _backend("local1", 1, None, probes, scenes, tmp, metrics)
        outcomes["local2"] = _backend("local2", 2, None, probes, scenes, tmp, metrics)
        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        metrics["ray_start_s"] = round(time.perf_counter() - t0, 2)
        try:
            outcomes["ray2"] = _backend("ray2", 2, "auto", probes, scenes, tmp, metrics)
        finally:
            ray.shutdown()
    keys = [[r.outcome_key() for r in rs] for rs in outcomes.values()]
    differ = [i for i in range(len(keys[0])) if len({k[i] for k in keys}) > 1]
    metrics["backends_agree_pct"] = round(100.0 * (1 - len(differ) / len(keys[0])), 2)
    disagreements = [
        f"{outcomes['local1'][i].trial.group} seed {outcomes['local1'][i].trial.seed}: "
        + "; ".join(f"{name} {rs[i].status} success={rs[i].success} {rs[i].reason}"
                    for name, rs in outcomes.items()) for i in differ]
    metrics["overhead_goal_ms"] = OVERHEAD_GOAL_MS
    metrics["overhead_max_ms"] = max(v for k, v in metrics.items()
                                     if k.endswith("_overhead_per_trial_ms"))
    return {
        "bench": "campaign",
        "metrics": metrics,
        "baseline": {"local2_over_local1_planner_x": round(
            metrics["local2_planner_trials_per_s"] / metrics["local1_planner_trials_per_s"],
            3)},
        "config": {"quick": quick, "seed": seed, "probe_trials": n_probe,
                   "planner_scenes": n_scenes, "backends": list(outcomes),
                   "disagreements": disagreements,
                   "cpus": len(os.sched_getaffinity(0)), "load_average_start": load0,
                   "load_average_end": os.getloadavg()[0],
                   "time": time.strftime("%Y-%m-%d %H:%M:%S")},
    }
