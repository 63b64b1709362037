"""The §4.3 dialogues run for real in sim: trees, skills, reactive partner, dialogue.

Both trees end to end on fixed seeds (the octopus ends in the partner's hand, the duck in
the basket, by the simulator's ground truth; the dialogue's verdict passes; the robot's
geometry keeps 15 cm from the partner's head), a stop line mid-reach, and an unknown
object. The oracle feeds the OPC where the test is not about perception; one run has the
perception node (renderer depth, the stand-in keypoint detector, the object stage) do it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import pps_bt.sim  # noqa: F401 - first: it picks the headless renderer before MuJoCo loads
from pps_bt.dialogue import parse_script
from pps_bt.experiments.handover import HandoverReport, HandoverRun, RunSettings, find_script
from pps_bt.experiments.handover_outputs import summary, write_outputs


def _run(name: str, **settings: object) -> Iterator[tuple[HandoverRun, HandoverReport]]:
    run = HandoverRun(find_script(name), RunSettings(**settings))  # type: ignore[arg-type]
    try:
        yield run, run.run()
    finally:
        run.close()


@pytest.fixture(scope="module")
def give() -> Iterator[tuple[HandoverRun, HandoverReport]]:
    yield from _run("give_octopus", seed=0, perception="oracle", time_limit_s=40.0)


@pytest.fixture(scope="module")
def receive() -> Iterator[tuple[HandoverRun, HandoverReport]]:
    yield from _run("put_duck_in_basket", seed=0, perception="oracle", time_limit_s=40.0)


def test_give_octopus_ends_in_the_partner_hand(give: tuple[HandoverRun, HandoverReport],
                                               tmp_path: Path) -> None:
    run, report = give
    assert report.places == {"octopus": "partner_hand"}, summary(report)
    assert report.verdict_passed, report.verdict_summary
    (task,) = report.tasks
    assert task.tree == "give" and task.outcome == "success"
    assert [(s.name, s.outcome) for s in task.subtasks] == [
        ("Detect", "SUCCESS"), ("Plan", "SUCCESS"), ("Grasp", "SUCCESS"), ("Give", "SUCCESS")]
    assert all(s.duration_s >= 0 for s in task.subtasks)
    assert report.closest_head_m >= 0.15 and report.head_contacts == 0
    said = [text for _, who, text in report.transcript if who == "robot"]
    assert said[0] == "I have the OCTOPUS on my table. I will give it to you."
    assert said[-1] == "You're welcome!"
    assert np.isfinite(report.tick_p50_s) and report.tick_p50_s < 0.01
    written = write_outputs(run, report, tmp_path)
    for name in ("report.json", "report.md", "timeline.png", "tree_1_give.svg"):
        assert (tmp_path / name).stat().st_size > 500, name
        assert name in written.files
    assert "Detect" in (tmp_path / "report.md").read_text()


def test_put_duck_in_basket_ends_in_the_basket(
        receive: tuple[HandoverRun, HandoverReport]) -> None:
    _, report = receive
    assert report.places == {"duck": "basket"}, summary(report)
    assert report.verdict_passed, report.verdict_summary
    (task,) = report.tasks
    assert task.tree == "receive" and task.outcome == "success"
    assert [s.outcome for s in task.subtasks] == ["SUCCESS"] * 4
    assert [s.name for s in task.subtasks] == ["Recognise", "Localise", "Receive", "Drop"]
    assert report.closest_head_m >= 0.15 and report.head_contacts == 0
    kinds = [kind for _, _, kind, _, _ in report.intents]
    assert kinds == ["put_in_basket", "take"]
    assert [e[1] for e in report.partner_events][:2] == ["offer", "release"]


def test_a_stop_mid_reach_holds_the_arm_within_a_period() -> None:
    for run, report in _run("stop_mid_task", seed=0, perception="oracle", time_limit_s=20.0):
        (task,) = report.tasks
        assert task.outcome == "stopped", summary(report)
        grasp = {s.name: s for s in task.subtasks}["Grasp"]
        assert grasp.outcome == "INTERRUPTED"  # it was reaching when the stop came
        stop = report.stop
        # heard at the next tick (10 Hz), carried out before the next control period
        assert stop["said_to_halt_s"] <= run.runtime.tree_period_s + 1e-9
        assert stop["hand_drift_0_5s_m"] < 0.02
        said = [(t, text) for t, who, text in report.transcript if who == "robot"]
        assert ("OK, I stop." in [text for _, text in said])
        assert report.verdict_passed, report.verdict_summary
        assert report.places == {"octopus": "robot_table"}


_BANANA = """\
name: banana
world:
  objects:
    - {name: octopus, area: robot}
lines:
  - name: banana
    at: 1.5
    say: "Hi iCub, can you give me the banana?"
expect:
  - name: refuse
    robot: "I don't know what a BANANA is\\\\."
    after: banana
    within: 1.0
"""


def test_an_unknown_object_is_refused_and_nothing_moves() -> None:
    script = parse_script(_BANANA, "banana.yaml")
    run = HandoverRun(script, RunSettings(seed=0, perception="oracle", time_limit_s=6.0))
    try:
        report = run.run()
        assert report.verdict_passed, report.verdict_summary
        assert report.tasks == () and run.trees == []
        assert report.intents[0][2:] == ("unknown", "None", "reply")
        assert run.recorder is not None
        t = np.asarray(run.recorder.timeline.t)
        # from the request on (the arms have settled on their rest pose by 1.5 s)
        k = int(np.searchsorted(t, report.intents[0][0]))
        for side, path in run.recorder.hand_p.items():
            moved = np.linalg.norm(np.asarray(path[k:]) - path[k], axis=1).max()
            assert moved < 0.01, side
        assert report.sim_s < 6.0  # it ended once the dialogue was over
    finally:
        run.close()


def test_perception_feeds_the_opc_the_answer_and_the_plan() -> None:
    """The OPC from the eyes (renderer depth, the stand-in keypoint detector, the object
    stage at 10 Hz): the octopus found on Table 2 and the partner, the answer read from
    that OPC, the perceived cloud fitted and planned, the grasp under way."""
    run = HandoverRun(find_script("give_octopus"), RunSettings(
        seed=0, perception="renderer", vision_period_s=0.1, time_limit_s=4.0))
    try:
        report = run.run()
        octopus = run.opc.get("octopus")
        assert octopus.stamp is not None and octopus.stamp.source.startswith("perception")
        assert octopus.properties.get("table") == "table2"
        truth = run.world.prop_pose("octopus")[:3, 3]
        assert octopus.position is not None
        assert np.linalg.norm(np.asarray(octopus.position) - truth) < 0.03
        assert "partner" in run.opc
        assert report.transcript[1][2] == "I have the OCTOPUS on my table. I will give it to you."
        (task,) = report.tasks
        outcomes = {s.name: s.outcome for s in task.subtasks}
        assert outcomes["Detect"] == outcomes["Plan"] == "SUCCESS", summary(report)
        assert outcomes["Grasp"] == "INTERRUPTED"  # the time limit: still reaching
    finally:
        run.close()


def test_a_duck_seen_off_its_place_in_the_partners_hand_is_taken_at_the_first_try() -> None:
    # seed 2, RGB-D: the seated partner's duck is seen ~2.5 cm nearer the robot's middle
    # than it is (the hands hide its flank), so the grasp pose lies inside the real duck
    # and the palm stops on its flank 4-5 cm short of it: the palm's touch closes the hand
    for _, report in _run("put_duck_in_basket", seed=2, perception="rgbd", time_limit_s=30.0):
        (task,) = report.tasks
        receive = {s.name: s for s in task.subtasks}["Receive"]
        assert receive.outcome == "SUCCESS", summary(report)
        assert receive.message.startswith("attempt 1/"), receive.message
        assert report.places == {"duck": "basket"}, summary(report)
        assert report.closest_head_m >= 0.15 and report.head_contacts == 0
