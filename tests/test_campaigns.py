"""Campaigns: trials and YAML files, the local pool's crash, death and hang handling,
resume after an interrupt, reports against the raw Parquet rows, compare, the CLI, and a
real trial kind (planner scenes) end to end. Ray: tests/test_campaigns_ray.py."""

from __future__ import annotations

import json
import math
import pickle
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pps_bt.campaigns import (
    Campaign,
    CampaignConfigError,
    CampaignFileError,
    Trial,
    TrialResult,
    UnknownKindError,
    check_params,
    grid,
    load_campaign,
    parse_campaign,
    read_results,
    run_campaign,
    run_trials,
)
from pps_bt.campaigns.compare import compare
from pps_bt.campaigns.journal import JOURNAL, PARQUET, read_journal
from pps_bt.campaigns.probe import PROBE_SUBTASKS, probe_trial
from pps_bt.campaigns.report import tables, to_markdown
from pps_bt.campaigns.stats import wilson_pct
from pps_bt.cli import main


def _in_process(trials: list[Trial]) -> list[TrialResult]:
    """The probe trials run here, without workers: the oracle for the runner."""
    return [TrialResult.from_outcome(t, i, probe_trial(t.seed, **t.params))  # type: ignore[arg-type]
            for i, t in enumerate(trials)]


def test_trial_ids_depend_on_kind_params_and_seed_only() -> None:
    a = Trial("probe", 3, {"p_success": 0.5, "sleep_s": 0.0})
    assert a.id == Trial("probe", 3, {"sleep_s": 0.0, "p_success": 0.5}, 9.0).id
    assert a.id != Trial("probe", 4, {"p_success": 0.5, "sleep_s": 0.0}).id
    assert a.id != Trial("probe", 3, {"p_success": 0.6, "sleep_s": 0.0}).id
    assert a.group == "probe p_success=0.5 sleep_s=0.0"
    assert len({a, Trial("probe", 3, {"sleep_s": 0.0, "p_success": 0.5})}) == 1
    r = TrialResult.from_outcome(a, 0, probe_trial(3, 0.5), wall_s=0.1)
    assert pickle.loads(pickle.dumps(r)).to_json() == r.to_json()  # NaN != NaN: compare JSON
    assert pickle.loads(pickle.dumps(a)) == a
    with pytest.raises(TypeError):
        a.params["seed"] = 1  # type: ignore[index]
    with pytest.raises(CampaignConfigError, match="seed"):
        Trial("probe", 1, {"seed": 2})
    with pytest.raises(CampaignConfigError, match="string, number or boolean"):
        Trial("probe", 1, {"p_success": [0.5]})  # type: ignore[dict-item]


def test_params_are_checked_against_the_kind() -> None:
    check_params("probe", {"p_success": 0.3})
    with pytest.raises(CampaignConfigError, match="no parameter 'p_sucess'.*p_success=0.8"):
        check_params("probe", {"p_sucess": 0.3})
    with pytest.raises(CampaignConfigError, match="must be a number"):
        check_params("probe", {"p_success": "high"})
    with pytest.raises(CampaignConfigError, match="use one of \\['proposed', 'points'\\]"):
        check_params("planner", {"mode": "fast"})
    with pytest.raises(UnknownKindError, match="unknown trial kind 'plannr'"):
        check_params("plannr", {})
    with pytest.raises(CampaignConfigError, match="repeats"):
        run_trials([Trial("probe", 1), Trial("probe", 1)])


CAMPAIGN = """\
name: sweep
time_limit_s: 30
trials:
  - kind: probe
    seeds: {start: 10, count: 3}
    params: {sleep_s: 0.0}
    grid:
      p_success: [0.2, 0.9]
  - kind: probe
    seeds: [1, 2]
    sample:
      count: 4
      seed: 7
      params:
        p_success: {uniform: [0.1, 0.3]}
    time_limit_s: 5
"""


def test_yaml_expands_grids_samples_and_seeds() -> None:
    c = parse_campaign(CAMPAIGN, "sweep.yaml")
    assert c.name == "sweep" and len(c.trials) == 2 * 3 + 4 * 2
    first = c.trials[:6]
    assert [(t.params["p_success"], t.seed) for t in first] == [
        (0.2, 10), (0.2, 11), (0.2, 12), (0.9, 10), (0.9, 11), (0.9, 12)]
    assert {t.time_limit_s for t in first} == {30.0}
    drawn = [t.params["p_success"] for t in c.trials[6:]]
    assert len(set(drawn)) == 4 and all(0.1 <= float(p) <= 0.3 for p in drawn)
    assert [t.seed for t in c.trials[6:8]] == [1, 2] and c.trials[6].time_limit_s == 5.0
    again = parse_campaign(CAMPAIGN, "sweep.yaml")
    assert [t.id for t in again.trials] == [t.id for t in c.trials]
    other = parse_campaign(CAMPAIGN.replace("seed: 7", "seed: 8"), "sweep.yaml")
    assert [t.params for t in other.trials[6:]] != [t.params for t in c.trials[6:]]


@pytest.mark.parametrize(("text", "line", "match"), [
    ("name: x\ntrials:\n  - kind: probe\n    seeds: [1, 2\n", 5, "not valid YAML"),
    ("name: x\ntrials:\n  - kind: probe\n    seed: 3\n", 4, "unknown key 'seed'"),
    ("name: x\ntrials:\n  - seeds: 3\n  - kind: pobe\n", 3, "needs 'kind'"),
    ("name: x\ntrials:\n  - kind: pobe\n    seeds: 2\n", 3, "unknown trial kind 'pobe'"),
    ("name: x\ntrials:\n  - kind: probe\n    params:\n      sleep_s: 0\n"
     "      p_succes: 0.5\n", 6, "no parameter 'p_succes'"),
    ("name: x\ntrials:\n  - kind: probe\n    grid:\n      p_success: [0.5, high]\n", 5,
     "must be a number"),
    ("name: x\ntrials:\n  - kind: probe\n    seeds: [1, 1]\n", 4, "repeat a seed"),
    ("name: x\ntrials:\n  - kind: probe\n    sample:\n      params:\n"
     "        p_success: {uniform: [0.9, 0.1]}\n", 6, "lo <= hi"),
    ("name: x\ntrials:\n  - kind: probe\n  - kind: probe\n", 4, "repeats a trial of line 3"),
    ("trials:\n  - kind: probe\n", 1, "needs 'name'"),
])
def test_bad_campaign_files_say_file_and_line(text: str, line: int, match: str) -> None:
    with pytest.raises(CampaignFileError, match=match) as info:
        parse_campaign(text, "bad.yaml")
    assert (info.value.path, info.value.line) == ("bad.yaml", line), str(info.value)
    assert str(info.value).startswith(f"bad.yaml:{line}: ")


def test_crashing_dying_and_hanging_trials_are_recorded_and_the_rest_finish() -> None:
    good = [Trial("probe", s) for s in range(8)]
    bad = [Trial("probe", 100, {"crash": True}), Trial("probe", 101, {"die": True}),
           Trial("probe", 102, {"hang": True}, time_limit_s=1.5)]
    trials = [*good[:3], *bad, *good[3:]]
    results = run_trials(trials, workers=2)
    assert [r.index for r in results] == list(range(len(trials)))
    by_seed = {r.trial.seed: r for r in results}
    crash, die, hang = by_seed[100], by_seed[101], by_seed[102]
    assert crash.status == "crashed" and "RuntimeError: probe 100 crashed" in crash.traceback
    assert "probe.py" in crash.traceback  # the whole traceback, not just the message
    assert die.status == "crashed" and "exited with code 3" in die.reason
    assert hang.status == "timeout" and 1.5 <= hang.wall_s < 15.0
    assert "time limit of 1.5 s" in hang.reason
    assert not any(r.success for r in (crash, die, hang))
    oracle = {r.trial.seed: r for r in _in_process(good)}
    for t in good:
        r = by_seed[t.seed]
        assert r.status == "ok" and math.isfinite(r.rss_mb) and r.rss_mb > 1
        assert (r.success, dict(r.subtasks), dict(r.metrics)) == (
            oracle[t.seed].success, dict(oracle[t.seed].subtasks),
            dict(oracle[t.seed].metrics))


def test_plugin_kinds_by_path_get_seeded_global_generators() -> None:
    trials = [Trial("campaign_trials:global_draws", s, {"scale": 2.0}) for s in range(6)]
    one = run_trials([*trials, Trial("campaign_trials:not_json", 0)], workers=1)
    two = run_trials(list(reversed(trials)), workers=2)
    assert [r.outcome_key() for r in one[:6]] == [r.outcome_key() for r in reversed(two)]
    assert len({r.metrics["a_m"] for r in one[:6]}) == 6
    assert one[6].status == "crashed" and "JSON" in one[6].traceback


class _Stop(KeyboardInterrupt):
    pass


def test_an_interrupted_campaign_resumes_where_it_stopped(tmp_path: Path) -> None:
    trials = [Trial("probe", s, {"sleep_s": 0.01}) for s in range(12)]
    journal = tmp_path / JOURNAL
    seen: list[int] = []

    def stop_after_four(r: TrialResult) -> None:
        seen.append(r.index)
        if len(seen) == 4:
            raise _Stop

    with pytest.raises(_Stop):
        run_trials(trials, workers=2, journal=journal, on_result=stop_after_four)
    first = read_journal(journal)
    assert len(first) == 4 and {r.index for r in first} == set(seen)
    with journal.open("a") as f:
        f.write('{"id": "torn by a kill')  # a line cut short
    rerun: list[int] = []
    results = run_trials(trials, workers=2, journal=journal,
                         on_result=lambda r: rerun.append(r.index))
    assert sorted(rerun) == sorted(set(range(12)) - set(seen))  # only the rest ran
    assert [r.outcome_key() for r in results] == [r.outcome_key() for r in
                                                   _in_process(trials)]
    old = {r.trial.id: r.finished_at for r in first}
    assert all(r.finished_at == old[r.trial.id] for r in results if r.trial.id in old)
    assert len(read_journal(journal)) == 12
    again: list[int] = []
    run_trials(trials, workers=2, journal=journal, on_result=lambda r: again.append(r.index))
    assert again == []


def test_a_killed_campaign_leaves_no_worker_and_resumes(tmp_path: Path) -> None:
    f = tmp_path / "slow.yaml"
    f.write_text("name: slow\ntrials:\n  - kind: probe\n    seeds: 12\n"
                 "    params: {sleep_s: 0.3}\n")
    out = tmp_path / "out"
    code = ("import sys; from pps_bt.campaigns import load_campaign, run_campaign; "
            "run_campaign(load_campaign(sys.argv[1]), sys.argv[2], workers=2, progress=False)")
    driver = subprocess.Popen([sys.executable, "-c", code, str(f), str(out)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = out / JOURNAL
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (
            not journal.exists() or journal.read_text().count("\n") < 3):
        time.sleep(0.05)
    driver.kill()  # SIGKILL: no clean-up of any kind
    driver.wait()
    first = read_journal(journal)
    assert 3 <= len(first) < 12
    pids = {int(r.worker.split("pid ")[1]) for r in first}
    time.sleep(2.5)  # the workers notice their parent is gone within a second
    for pid in pids:
        assert not Path(f"/proc/{pid}").exists() or \
            "zombie" in Path(f"/proc/{pid}/status").read_text().lower(), pid
    rerun: list[int] = []
    results = run_campaign(load_campaign(f), out, workers=2, progress=False,
                           on_result=lambda r: rerun.append(r.index))
    assert len(rerun) == 12 - len(first) and all(r.status == "ok" for r in results)
    assert len(pq.read_table(out / PARQUET)) == 12


def test_the_report_matches_the_raw_parquet_rows(tmp_path: Path) -> None:
    trials = [*grid("probe", 15, values={"p_success": [0.3, 0.9]}),
              Trial("probe", 99, {"crash": True})]
    camp = Campaign("report-check", tuple(trials))
    results = run_campaign(camp, tmp_path, workers=2, progress=False)
    rows = pq.read_table(tmp_path / PARQUET).to_pylist()
    assert len(rows) == len(trials) == len(results)
    t = tables(read_results(tmp_path), name="report-check", planned=len(trials))
    assert [g.group for g in t.groups] == ["probe p_success=0.3", "probe p_success=0.9",
                                           "probe crash=True"]
    for g in t.groups:
        mine = [r for r in rows if r["group"] == g.group]
        assert (g.success.k, g.success.n) == (sum(r["success"] for r in mine), len(mine))
        ok = [r for r in mine if r["status"] == "ok"]
        for name in PROBE_SUBTASKS if ok else ():
            verdicts = [r[f"subtask.{name}"] for r in ok]
            k = verdicts.count("success")
            assert (g.subtasks[name].k, g.subtasks[name].n) == (k, k + verdicts.count("failed"))
        if ok:
            values = [r["metric.cost_s"] for r in ok]
            assert g.metrics["cost_s"].mean == pytest.approx(sum(values) / len(values))
            assert g.metrics["cost_s"].n == len(ok)
    crashed = t.groups[2]
    assert (crashed.crashed, crashed.success.n, crashed.subtasks) == (1, 1, {})
    assert list(crashed.failures) == ["crashed: RuntimeError: probe 99 crashed, as asked"]
    text = to_markdown(t)
    low = t.groups[0].success
    lo, hi = wilson_pct(low.k, low.n)
    assert f"{low.pct:.1f} % [{lo:.1f}, {hi:.1f}] ({low.k}/{low.n})" in text
    assert "31 of 31 trials" in text


def test_compare_finds_a_real_change_and_not_a_reseeding() -> None:
    def results(p: float, seeds: range) -> list[TrialResult]:
        return _in_process([Trial("probe", s, {"p_success": p}) for s in seeds])

    base = results(0.5, range(60))
    # relabel so the groups match: the same kind and parameters, another version
    worse = [TrialResult.from_outcome(r.trial, r.index, probe_trial(r.trial.seed, 0.1))
             for r in base]
    c = compare(base, worse)
    task = next(r for r in c.rates if r.name == "task")
    assert task.a.k > task.b.k and task.p < 0.01
    same = compare(base, results(0.5, range(1000, 1060)))
    assert next(r for r in same.rates if r.name == "task").p > 0.05
    cost = next(m for m in same.metrics if m.metric == "cost_s")
    assert cost.p > 0.05 and cost.n_a == sum(r.status == "ok" for r in base)


def test_cli_runs_reports_and_compares(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    f = tmp_path / "c.yaml"
    f.write_text("name: cli\nworkers: 1\ntrials:\n  - kind: probe\n    seeds: 6\n")
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    assert main(["campaign", "run", str(f), "--out", str(out_a), "--no-progress"]) == 0
    shutil.copytree(out_a, out_b)  # the same campaign again: nothing changed
    assert {p.name for p in out_a.iterdir()} >= {JOURNAL, PARQUET, "report.md",
                                                 "report.html", "campaign.json", "plots"}
    assert json.loads((out_a / "campaign.json").read_text())["name"] == "cli"
    assert main(["campaign", "report", str(out_a), "--no-plots"]) == 0
    capsys.readouterr()
    assert main(["campaign", "compare", str(out_a), str(out_b)]) == 0
    assert "0 significant change(s)" in capsys.readouterr().out
    f.write_text("name: cli\nworkers: 1\ntrials:\n  - kind: probe\n    seeds: 4\n")
    assert main(["campaign", "run", str(f), "--out", str(out_a), "--no-progress"]) == 0
    assert "4 of 4 trials finished" in (out_a / "report.md").read_text()  # 6 in the journal
    assert len(pq.read_table(out_a / PARQUET)) == 4 and len(read_journal(out_a / JOURNAL)) == 6
    f.write_text("name: cli\ntrials:\n  - kind: probe\n    params: {p: 1}\n")
    assert main(["campaign", "run", str(f), "--out", str(out_a)]) == 1
    assert f"{f}:4: trials[0]: trial kind 'probe' has no parameter 'p'" in \
        capsys.readouterr().err


def test_planner_scenes_run_end_to_end() -> None:
    from pps_bt.campaigns.adapters import planner_trial

    trials = grid("planner", [3, 4], {"mode": "proposed"})
    results = run_trials(trials, workers=2)
    for r in results:
        assert r.status == "ok", r.traceback
        assert list(r.subtasks) == ["Solve", "Check"]
        assert r.success == all(v == "success" for v in r.subtasks.values())
        assert 0 < r.metrics["plan_wall_s"] < r.wall_s
        assert r.metrics["obstacles_count"] >= 1
    here = TrialResult.from_outcome(trials[0], 0, planner_trial(3, "proposed"))
    assert here.outcome_key() == results[0].outcome_key()  # costs, sub-tasks: by the seed


def test_the_handover_bench_reads_its_records_back_from_campaign_results() -> None:
    from pps_bt.experiments.bench_handover import (
        SubTaskOutcome,
        TrialRecord,
        _record_of,
        aggregate,
    )

    rec = TrialRecord(
        seed=3, kind="give", object="box", perception="oracle",
        subtasks=(SubTaskOutcome("Detect", "SUCCESS", 1.5, ""),
                  SubTaskOutcome("Plan", "FAILURE", 0.5, "no path"),
                  SubTaskOutcome("Grasp", "not run", math.nan, ""),
                  SubTaskOutcome("Give", "not run", math.nan, "")),
        task_success=False, verdict_passed=False, place="robot_table", task_s=2.0,
        closest_head_m=0.31, head_contact_periods=0, other_hand_contact_periods=0,
        partner_contact_periods=0, retreats_s=(0.1,), tick_p50_s=1e-4, tick_p99_s=5e-4,
        partner_height_m=1.7, interference="none", sim_s=12.0, wall_s=20.0)
    trial = Trial("handover", 3, {"task": "give", "object": "box"})
    ok = TrialResult(trial, 0, "ok", data=json.loads(json.dumps(rec.to_json())))
    back = _record_of(ok)
    assert back.subtasks[1] == rec.subtasks[1] and math.isnan(back.subtasks[2].duration_s)
    assert (back.retreats_s, back.closest_head_m, back.place) == ((0.1,), 0.31, "robot_table")
    hung = TrialResult(trial, 1, "timeout", wall_s=600.0,
                       traceback="TimeoutError: the trial ran past its time limit of 600 s")
    crashed = _record_of(hung)
    assert crashed.error.startswith("TimeoutError") and not crashed.task_success
    m = aggregate([back, crashed])
    assert m["crashed_count"] == 1 and m["give_box_plan_pct"] == 0.0


def test_workers_0_runs_the_trials_here_with_the_pools_results() -> None:
    import os
    import warnings

    from pps_bt.campaigns.runner import TimeLimitWarning

    trials = grid("probe", 6, {"p_success": 0.5})
    trials += [Trial("probe", 7, {"crash": True}),
               Trial("probe", 8, {"sleep_s": 0.3}, time_limit_s=0.1)]
    seen: list[int] = []
    with pytest.warns(TimeLimitWarning, match=r"seed 8 ran .* past its time limit of 0.1 s"):
        here = run_trials(trials, workers=0, on_result=lambda r: seen.append(r.index))
    assert seen == list(range(len(trials)))  # one after another, in order
    assert {r.worker for r in here} == {f"in-process pid {os.getpid()}"}
    assert here[6].status == "crashed" and "RuntimeError: probe 7 crashed" in here[6].traceback
    assert here[7].status == "ok" and here[7].wall_s >= 0.3  # reported, not stopped
    pool = run_trials(trials[:7], workers=1)
    assert [r.outcome_key() for r in here[:7]] == [r.outcome_key() for r in pool]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # within their limits: no warning
        assert run_trials(trials[:2], workers=0)[1].outcome_key() == pool[1].outcome_key()
    with pytest.raises(CampaignConfigError, match="workers = -1 must be >= 0"):
        run_trials(trials, workers=-1)
    with pytest.raises(CampaignConfigError, match="cannot be combined with ray"):
        run_trials(trials, workers=0, ray="auto")
