"""Campaigns on Ray: a local cluster (2 CPUs, no dashboard) started here gives the same
results as the local pool for the same trials, crashes and hangs included."""

from __future__ import annotations

import pytest

from pps_bt.campaigns import Trial, run_trials


def test_ray_gives_the_local_pool_s_results() -> None:
    ray = pytest.importorskip("ray")
    trials = [*(Trial("probe", s) for s in range(10)),
              Trial("pps_bt.campaigns.probe:probe_trial", 5, {"p_success": 0.3}),
              Trial("probe", 100, {"crash": True}),
              Trial("probe", 102, {"hang": True}, time_limit_s=2.0)]
    local = run_trials(trials, workers=2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = run_trials(trials, ray="auto", workers=2)
    finally:
        ray.shutdown()
    assert [r.outcome_key() for r in on_ray] == [r.outcome_key() for r in local]
    assert all(r.worker.startswith("ray pid") for r in on_ray)
    assert [r.status for r in on_ray[-2:]] == ["crashed", "timeout"]
    assert "RuntimeError: probe 100 crashed" in on_ray[-2].traceback
    assert sum(r.success for r in on_ray[:10]) not in (0, 10)  # the outcomes vary by seed
