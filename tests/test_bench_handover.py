"""``pps-bt bench handover``: the sub-task table and metrics from hand-made reports, the
trial dialogues, Wilson intervals, retreat times, and one real trial in the sim."""

from __future__ import annotations

import dataclasses
import math

import py_trees
import pytest

from pps_bt.experiments.bench import validate_result
from pps_bt.experiments.bench_handover import (
    CLEAR_M,
    OBJECTS,
    SUBTASKS,
    TrialKind,
    TrialRecord,
    aggregate,
    failure_reasons,
    judge_subtasks,
    record_from_report,
    retreats_s,
    run_trial,
    subtask_reasons,
    subtask_table,
    summary,
    trial_script,
    wilson_pct,
)
from pps_bt.experiments.handover import HandoverReport, SubTaskRecord, TaskRecord, Timeline


def _report(kind: TrialKind, obj: str, outcomes: list[str], place: str, seed: int = 0,
            messages: dict[str, str] | None = None, head_contacts: int = 0,
            interference: str = "none") -> HandoverReport:
    """A report of one task whose sub-tasks ended as ``outcomes`` (1 s each)."""
    messages = messages or {}
    subs = tuple(
        SubTaskRecord(name, outcome, float(i), math.nan if outcome == "not run" else i + 1.0,
                      messages.get(name, ""))
        for i, (name, outcome) in enumerate(zip(SUBTASKS[kind], outcomes, strict=True)))
    task = TaskRecord(kind, obj, "request", "success" if place != "elsewhere" else "failure",
                      "", 1.0, 11.0, subs, "", 2e-4, 6e-4)
    return HandoverReport(
        dialogue=f"{kind}_{obj}", seed=seed, perception="oracle", transcript=(),
        tasks=(task,), intents=(), verdict_passed=place in ("basket", "partner_hand"),
        verdict_summary="", verdict_failures=(), places={obj: place},
        closest_head_m=0.2 + 0.01 * seed, closest_head_at_s=3.0,
        head_contacts=head_contacts, partner_contacts=head_contacts, max_forearm_pressure=0.0,
        tick_p50_s=2e-4, tick_p99_s=6e-4 + 1e-4 * seed, stop={}, partner_events=(),
        partner_height_m=1.7, interference=interference, sim_s=12.0, wall_s=10.0)


S, F, N, INT = "SUCCESS", "FAILURE", "not run", "INTERRUPTED"


@pytest.fixture(scope="module")
def records() -> list[TrialRecord]:
    """Octopus: 2 clean, 1 failing Localise; ladybug: 1 clean, 1 Grasp interrupted,
    1 where the tree never started Detect."""
    made = [
        _report("receive", "octopus", [S, S, S, S], "basket", 0),
        _report("receive", "octopus", [S, S, S, S], "basket", 1, interference="walk_away"),
        _report("receive", "octopus", [S, F, N, N], "partner_hand", 2,
                messages={"Localise": "not localised"}),
        _report("give", "ladybug", [S, S, S, S], "partner_hand", 0),
        _report("give", "ladybug", [S, S, INT, N], "robot_table", 1, head_contacts=3),
        _report("give", "ladybug", [N, N, N, N], "robot_table", 2),
    ]
    return [record_from_report(r, None, r.tasks[0].tree, r.tasks[0].object)  # type: ignore[arg-type]
            for r in made]


def test_judging_is_sequential() -> None:
    assert judge_subtasks(record_from_report(
        _report("give", "box", [S, F, S, N], "robot_table"), None, "give", "box"
    ).subtasks) == ("success", "failed", "not reached", "not reached")
    assert judge_subtasks(record_from_report(
        _report("give", "box", [N, N, N, N], "robot_table"), None, "give", "box"
    ).subtasks) == ("failed", "not reached", "not reached", "not reached")


def test_subtask_table_matches_the_records(records: list[TrialRecord]) -> None:
    table = subtask_table(records)
    octopus = table["receive"]["octopus"]
    assert [(octopus[n].success, octopus[n].failed) for n in SUBTASKS["receive"]] == [
        (3, 0), (2, 1), (2, 0), (2, 0)]
    assert octopus["Localise"].reasons == ("not localised",)
    assert octopus["Localise"].pct == pytest.approx(200 / 3)
    ladybug = table["give"]["ladybug"]
    assert [(ladybug[n].success, ladybug[n].failed) for n in SUBTASKS["give"]] == [
        (2, 1), (2, 0), (1, 1), (1, 0)]
    assert ladybug["Grasp"].reasons == (INT,)  # no feedback: the outcome is the reason
    assert "box" not in table["give"]


def test_metrics_from_the_records(records: list[TrialRecord]) -> None:
    m = aggregate(records)
    assert m["receive_octopus_localise_pct"] == pytest.approx(66.67)
    assert m["receive_octopus_localise_reached_count"] == 3
    assert m["receive_octopus_receive_pct"] == 100.0
    assert m["receive_octopus_receive_reached_count"] == 2
    assert m["give_ladybug_detect_pct"] == pytest.approx(66.67)
    assert m["give_ladybug_give_reached_count"] == 1
    lo, hi = wilson_pct(2, 3)
    assert m["receive_octopus_localise_lo_pct"] == pytest.approx(lo, abs=0.01)
    assert m["receive_octopus_localise_hi_pct"] == pytest.approx(hi, abs=0.01)
    assert m["receive_octopus_task_success_pct"] == pytest.approx(66.67)
    assert m["give_ladybug_task_success_pct"] == pytest.approx(33.33)
    assert m["task_success_pct"] == 50.0
    assert m["interfered_task_success_pct"] == 100.0 and m["interfered_trials_count"] == 1
    assert m["subtask_min_pct"] == 50.0  # the ladybug's Grasp: 1 of 2
    assert m["task_time_p50_s"] == 10.0
    assert m["head_closest_min_m"] == pytest.approx(0.2)
    assert m["head_contact_periods_count"] == 3 and m["head_contact_trials_count"] == 1
    assert m["tick_p99_max_ms"] == pytest.approx(0.8)
    assert m["trials_count"] == 6 and m["crashed_count"] == 0
    assert "retreat_p50_s" not in m  # no timeline, no contact episodes
    validate_result({"bench": "handover", "metrics": m, "baseline": {}, "config": {}})
    reasons = failure_reasons(records)
    assert reasons["receive/octopus/Localise"] == {"not localised": 1}
    assert reasons["give/ladybug/Detect"] == {"not run": 1}
    assert summary(records[2]) == ("seed 2 receive octopus: FAILED, in partner_hand "
                                   "(Localise failed: not localised; 10 s)")


def test_a_report_with_no_task_fails_its_first_subtask() -> None:
    report = _report("receive", "duck", [S, S, S, S], "partner_hand")
    empty = dataclasses.replace(report, tasks=())
    rec = record_from_report(empty, None, "receive", "duck")
    assert judge_subtasks(rec.subtasks)[0] == "failed" and not rec.task_success
    assert math.isnan(rec.task_s)
    assert failure_reasons([rec]) == {"receive/duck/Recognise": {"no task started": 1}}


def test_contacts_and_retreats_from_the_timeline() -> None:
    t = [0.02 * k for k in range(10)]
    far, near = 0.3, -0.002
    left = [far, far, near, near, 0.005, CLEAR_M, far, near, far, far]
    tl = Timeline(t=t, dist_m={"right_hand/left_hand": left,
                               "right_forearm/left_hand": [far] * 10},
                  head_m=[far] * 10)
    rec = record_from_report(_report("give", "box", [S, S, S, S], "partner_hand"), tl,
                             "give", "box")
    assert rec.other_hand_contact_periods == 3
    assert rec.retreats_s == pytest.approx((0.06, 0.02))
    assert retreats_s([0.0, 1.0, 2.0], [0.0, 0.0, 0.0]) == [2.0]  # never cleared


def test_wilson_interval() -> None:
    lo, hi = wilson_pct(10, 10)
    assert hi == pytest.approx(100.0) and lo == pytest.approx(72.25, abs=0.01)
    lo, hi = wilson_pct(5, 10)
    assert lo == pytest.approx(23.66, abs=0.01) and hi == pytest.approx(76.34, abs=0.01)
    assert wilson_pct(0, 0) == (0.0, 100.0)


@pytest.mark.parametrize("kind", ["receive", "give"])
def test_trial_scripts_name_every_object(kind: TrialKind) -> None:
    for obj in OBJECTS[kind]:
        script = trial_script(kind, obj)
        assert [o.name for o in script.world] == [obj]
        assert obj.upper() in script.lines[0].text
        assert dict(script.outcomes) == {obj: "basket" if kind == "receive" else
                                         "partner_hand"}
        assert obj in script.name


def test_one_real_trial_receives_the_bottle() -> None:
    rec = run_trial(0, "receive", "bottle", "oracle", time_limit_s=40.0)
    assert rec.error == "", rec.error
    assert [s.name for s in rec.subtasks] == list(SUBTASKS["receive"])
    assert rec.task_success == (rec.place == "basket")
    assert rec.task_success, rec
    assert rec.closest_head_m > 0.1 and math.isfinite(rec.tick_p99_s)


class _Leaf(py_trees.behaviour.Behaviour):
    """Returns ``status`` with ``message`` as its feedback."""

    def __init__(self, name: str, status: py_trees.common.Status, message: str) -> None:
        super().__init__(name)
        self._status, self._message = status, message

    def update(self) -> py_trees.common.Status:
        self.feedback_message = self._message
        return self._status


def test_reasons_come_from_the_failed_node_below_the_subtask() -> None:
    Status = py_trees.common.Status
    drop = py_trees.composites.Sequence("Drop", memory=True, children=[
        _Leaf("Drop in basket", Status.FAILURE, "place: stalled"),
        _Leaf("Say", Status.SUCCESS, "said")])
    receive = py_trees.composites.Sequence("Receive", memory=True, children=[
        _Leaf("Take", Status.SUCCESS, "taken")])
    root = py_trees.composites.Sequence("task", memory=True, children=[receive, drop])
    root.tick_once()
    reasons = subtask_reasons(root, SUBTASKS["receive"])
    assert reasons == {"Drop": "Drop in basket: place: stalled"}
    rec = record_from_report(
        _report("receive", "duck", [S, S, S, F], "robot_hand"), None, "receive", "duck",
        reasons=reasons)
    assert failure_reasons([rec]) == {"receive/duck/Drop": {"Drop in basket: place: stalled": 1}}


def test_a_reason_names_the_first_failure_a_fallback_reset() -> None:
    Status = py_trees.common.Status
    offer = _Leaf("Offer again", Status.FAILURE, "failed after 2 attempt(s): not_held")
    give = py_trees.composites.Selector("Give", memory=True, children=[
        offer, _Leaf("Put back skill", Status.FAILURE, "place: not_held")])
    give.tick_once()
    offer.stop(Status.INVALID)  # what a retry above it does
    offer.feedback_message = "failed after 2 attempt(s): not_held"
    assert subtask_reasons(give, SUBTASKS["give"]) == {
        "Give": "Offer again: failed after 2 attempt(s): not_held; "
                "then Put back skill: place: not_held"}
