"""``pps-bt bench planner``'s batch scenes as campaign trials: the runner gives the same
per-scene figures as calling the scene's trial here, and the bench reads them back."""

from __future__ import annotations

import math

from pps_bt.campaigns import Trial, TrialResult, run_trials
from pps_bt.campaigns.trial import MACHINE_METRIC_SUFFIXES
from pps_bt.experiments import bench_planner
from pps_bt.experiments.bench_planner import MODES, rows_of, scene_trial, scene_trials


def _by_seed(r: TrialResult) -> dict[str, float]:
    """The figures that depend on the scene and the seeds only. RRTConnect runs to a time
    limit (its path simplification too), so its verdict and costs can move with the load:
    left out."""
    return {k: v for k, v in r.metrics.items()
            if not k.endswith(MACHINE_METRIC_SUFFIXES) and not k.startswith("rrtconnect")}


def test_scene_trials_give_the_same_figures_through_the_runner_as_here() -> None:
    trials = scene_trials(seed=0, n=2, cspace_time_limit_s=0.5, evidence_tries=20)
    assert [t.seed for t in trials] == [0, 1]  # scene i of bench seed 0
    assert trials[1].params["evidence_seed"] == 1
    pooled = run_trials(trials, workers=1)  # a worker process, as the bench runs them
    for i, (t, r) in enumerate(zip(trials, pooled, strict=True)):
        assert r.status == "ok", r.traceback
        here = TrialResult.from_outcome(t, i, scene_trial(t.seed, **t.params))  # type: ignore[arg-type]
        assert _by_seed(here) == _by_seed(r)
        assert (here.success, dict(here.subtasks), here.failure) == \
            (r.success, dict(r.subtasks), r.failure)
        assert here.data["proposed"] == r.data["proposed"]
        assert here.data["points"] == r.data["points"]
        m = r.metrics
        for name in m:  # what measures the machine is named so backend comparisons skip it
            if "wall" in name or "cpu" in name:
                assert name.endswith(MACHINE_METRIC_SUFFIXES), name
        assert 0 < m["proposed_plan_cpu_s"] and 0 < m["proposed_plan_wall_s"] < r.wall_s
        assert r.success == (m["proposed_solved_count"] == 1 == m["proposed_check_clear_count"])
        assert math.isnan(m["proposed_cost_hand_m"]) != r.success
    rows = rows_of(pooled)
    assert set(rows) == set(MODES) and all(len(v) == 2 for v in rows.values())
    for mode in ("proposed", "points"):
        stats = bench_planner._batch_metrics(mode, rows[mode])
        good = [r for r in pooled if r.metrics[f"{mode}_solved_count"]
                and r.metrics[f"{mode}_check_clear_count"]]
        assert stats[f"{mode}_success_pct"] == 50.0 * len(good)
        if good:
            assert stats[f"{mode}_cost_hand_mean_m"] == \
                sum(r.metrics[f"{mode}_cost_hand_m"] for r in good) / len(good)


def test_a_crashed_scene_counts_as_unsolved_for_every_planner() -> None:
    trial = Trial(bench_planner.SCENE_KIND, 5, {"planner_seed": 0})
    crashed = TrialResult(trial, 0, "timeout", wall_s=3.0,
                          traceback="TimeoutError: the trial ran past its time limit")
    rows = rows_of([crashed])
    for mode in MODES:
        (row,) = rows[mode]
        assert not row["solved"] and not row["ok"] and row["status"] == "timeout"
        assert row["time_s"] == 3.0 and row["why"].startswith("timeout: TimeoutError")
    stats = bench_planner._batch_metrics("proposed", rows["proposed"])
    assert stats["proposed_success_pct"] == 0.0 and stats["proposed_timeout_count"] == 1.0
