"""Playback and replay of a recorded run: the bag as a RobotBackend (open loop), replay at
OPC and sensor level driving the run's own tree, skills and controllers without the sim,
and the replayed commands against the recorded ones.

One short run (give_octopus, oracle perception, 1.5 s of sim time: the give tree starts at
1.1 s) is recorded once per test session, with both eyes at 5 Hz for the sensor level.
"""

from __future__ import annotations

import atexit
import functools
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from pps_bt.bags import BagReader, RecorderConfig
from pps_bt.bags.playback import BagPlayback, OpcFeed, ReplayError, recorded_tasks, replay
from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC


@functools.cache
def recorded_bag() -> Path:
    """The session's recorded run (a bag folder; removed at exit)."""
    from pps_bt.experiments.handover import HandoverRun, RunSettings, find_script
    from pps_bt.experiments.run_bag import attach_recorder

    root = Path(tempfile.mkdtemp(prefix="pps-bt-bag-run-"))
    atexit.register(shutil.rmtree, root, True)
    run = HandoverRun(find_script("give_octopus"), RunSettings(
        seed=1, perception="oracle", time_limit_s=1.5, record=False))
    run.bag = attach_recorder(run, root / "bag", config=RecorderConfig(
        tf_hz=50.0, camera_hz=5.0, cameras=("left_eye", "right_eye")))
    try:
        run.run()
    finally:
        run.close()
    return root / "bag"


@functools.cache
def replayed(level: str = "opc", tag: str = "a") -> tuple[Path, dict]:  # type: ignore[type-arg]
    """A replay of :func:`recorded_bag` (cached per level and tag)."""
    out = Path(tempfile.mkdtemp(prefix=f"pps-bt-replay-{level}-{tag}-"))
    atexit.register(shutil.rmtree, out, True)
    result = replay(recorded_bag(), level=level, out=out)  # type: ignore[arg-type]
    return result.bag_path, json.loads((out / "replay.json").read_text())


def test_the_run_records_every_kind_of_topic() -> None:
    bag = BagReader(recorded_bag())
    for topic in ("/joint_states", "/tf", "/skin/pressures", "/perception/people",
                  "/perception/objects", "/perception/markers", "/truth/partner",
                  "/pps/activations", "/control/command", "/tree/status", "/opc/events",
                  "/run/task", "/left_eye/image_raw", "/left_eye/camera_info",
                  "/perception/clouds/octopus", "/dialogue"):
        assert bag.counts.get(topic, 0) > 0, topic
    assert bag.format == "pps-bt-bag/2" and bag.custom_data["pps_bt.control_dt"] == "0.02"
    task = next(iter(bag.messages("/run/task"))).message
    assert (task.tree, task.object) == ("give", "octopus")
    assert task.recipe == "pps_bt.experiments.replay_tree:handover_tree"
    people = next(iter(bag.messages("/perception/people"))).message
    truth = next(iter(bag.messages("/truth/partner"))).message
    assert people.agent == "partner" and "head" in people.parts and truth.source == "sim"
    markers = next(iter(bag.messages("/perception/markers"))).message.markers
    assert {m.ns for m in markers} >= {"people/partner", "objects"}
    cmd = next(iter(bag.messages("/control/command"))).message
    assert len(cmd.lower) == len(cmd.upper) == len(cmd.joint_names)
    assert np.all(np.asarray(cmd.lower) <= np.asarray(cmd.upper))
    # the links every period, and each eye's optical frame with each of its images
    assert bag.counts["/tf"] == bag.counts["/joint_states"] + bag.counts[
        "/left_eye/image_raw"] + bag.counts["/right_eye/image_raw"]


def test_playback_serves_the_recording_and_logs_commands_without_executing() -> None:
    bag = BagReader(recorded_bag())
    js = list(bag.messages("/joint_states"))
    robot = BagPlayback(bag, start_s=0.5, end_s=0.6)
    assert robot.control_dt == 0.02 and math.isclose(robot.time, 0.5)  # the run's clock value
    k = next(i for i, m in enumerate(js) if abs(m.time_s - 0.5) < 1e-6)
    q = robot.joint_positions()
    assert q == dict(zip(js[k].message.name, js[k].message.position.tolist(), strict=True))
    robot.set_joint_references({"r_elbow": q["r_elbow"] + 0.5})
    robot.set_hand_closure("right", 0.7)
    robot.set_gaze((-0.3, 0.1, 0.0))
    assert [c.kind for c in robot.issued] == ["joints", "hand", "gaze"]
    robot.step()
    assert math.isclose(robot.time, 0.52)
    q2 = robot.joint_positions()
    assert q2 == dict(zip(js[k + 1].message.name, js[k + 1].message.position.tolist(),
                          strict=True))  # the recording, not the command
    with pytest.raises(ConfigurationError, match="unknown joints"):
        robot.set_joint_references({"nope": 0.0})
    while not robot.finished:
        robot.step()
    assert math.isclose(robot.time, 0.6)
    robot.seek(0.5)
    assert math.isclose(robot.time, 0.5)
    frame = robot.camera("left_eye")
    assert frame.image.shape[2] == 3 and frame.time <= 0.5 and frame.K[0, 0] > 0
    skin = robot.skin_pressures()
    assert len(skin) == 58 and all(0.0 <= v <= 1.0 for v in skin.values())
    assert np.allclose(robot.hand_pose("right"), robot.link_poses()["r_hand_dh"])
    with pytest.raises(ConfigurationError, match="no camera"):
        robot.camera("overview")


def test_the_opc_feed_rebuilds_what_perception_wrote() -> None:
    bag = BagReader(recorded_bag())
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    feed = OpcFeed(bag)
    now[0] = 1.5
    feed.apply_until(opc, 1.5)
    assert feed.applied > 0 and not feed.skipped
    octopus = opc.get("octopus")
    from pps_bt.bags import opc_at

    then = {e["name"]: e for e in opc_at(bag, 1.5)["entities"]}
    assert np.allclose(octopus.position, then["octopus"]["position"])
    partner = opc.get("partner")
    assert set(partner.body_parts) == set(then["partner"]["body_parts"])


def test_opc_replay_reproduces_the_recorded_commands_and_outcome() -> None:
    bag_path, report = replayed("opc")
    assert report["open_loop"] is True and report["level"] == "opc"
    assert [(t["tree"], t["recorded"], t["replayed"]) for t in report["tasks"]] == [
        ("give", "RUNNING", "RUNNING")]
    joints = {j["name"]: j for j in report["joints"]}
    assert {"r_elbow", "torso_pitch", "l_elbow"} <= set(joints)
    # same inputs, same code: the replayed references are the recorded ones
    assert all(j["max_abs"] < 1e-6 and j["missing"] == 0 and j["samples"] >= 15
               for n, j in joints.items() if not n.startswith("hand"))
    out = BagReader(bag_path)
    assert out.counts["/tree/status"] == BagReader(recorded_bag()).counts["/tree/status"]
    assert {"/opc/events", "/control/command", "/run/task", "/truth/partner"} <= set(out.topics)
    assert out.custom_data["pps_bt.replay_level"] == "opc"
    recorded = {(round(m.time_s, 3), m.message.arm): np.asarray(m.message.q_ref)
                for m in BagReader(recorded_bag()).messages("/control/command")}
    again = {(round(m.time_s, 3), m.message.arm): np.asarray(m.message.q_ref)
             for m in out.messages("/control/command")}
    assert len(again) >= 0.9 * len(recorded)  # every period the replay ran
    assert max(np.abs(recorded[k] - v).max() for k, v in again.items()) < 1e-6


def test_two_replays_are_identical() -> None:
    a, ra = replayed("opc", "a")
    b, rb = replayed("opc", "b")
    assert ra["joints"] == rb["joints"] and ra["tasks"] == rb["tasks"]
    for topic in ("/tree/status", "/control/command", "/opc/events"):
        ma = [(m.time_s, repr(m.message)) for m in BagReader(a).messages(topic)]
        mb = [(m.time_s, repr(m.message)) for m in BagReader(b).messages(topic)]
        assert ma == mb, topic


def test_sensor_replay_perceives_the_people_and_objects_again_from_the_frames() -> None:
    bag_path, report = replayed("sensor")
    assert report["level"] == "sensor" and any("sensor level" in n for n in report["notes"])
    assert any("objects perceived again from the recorded stereo frames" in n
               for n in report["notes"])
    events = [m for m in BagReader(bag_path).messages("/opc/events")]
    assert "perception.skeleton" in {m.message.source for m in events
                                     if m.message.name == "partner"}
    # the objects come from the object stage on the recorded stereo pairs, not from the
    # recorded events (what it makes of the frames is perception's business: here the
    # octopus near the image's edge is seen, unrecognised, above the table)
    objects = [m for m in events if m.message.entity_kind == "object"]
    assert objects and {m.message.source for m in objects} == {"perception.objects"}
    assert not any(m.message.source == "oracle.objects" for m in events)
    assert report["tasks"][0]["replayed"] in ("RUNNING", "SUCCESS", "FAILURE")


def test_a_window_without_tasks_and_a_bad_level_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match="starts no task"):
        replay(recorded_bag(), out=tmp_path, start_s=1.3, end_s=1.5)
    with pytest.raises(Exception, match="level"):
        replay(recorded_bag(), out=tmp_path, level="pixels")  # type: ignore[arg-type]
    with pytest.raises(ReplayError, match="unknown tree"):
        replay(recorded_bag(), out=tmp_path, tree="dance")
    tasks = recorded_tasks(BagReader(recorded_bag()))
    assert [(t.tree, t.outcome) for t in tasks] == [("give", "RUNNING")]


def test_realtime_playback_keeps_pace_with_the_wall_clock() -> None:
    import time

    robot = BagPlayback(recorded_bag(), start_s=0.0, end_s=0.1, realtime=True)
    t0 = time.perf_counter()
    while not robot.finished:
        robot.step()
    assert time.perf_counter() - t0 >= 0.1 - 0.02  # never ahead of the wall clock


def test_replay_cli_reports_and_checks_a_scenario(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from pps_bt import cli

    scenario = tmp_path / "s.scenario.yaml"
    scenario.write_text(f"bag: {recorded_bag()}\nproperties:\n"
                        "  detected: eventually status(\"Detect\") == SUCCESS\n"
                        "  never_detected: always status(\"Detect\") != SUCCESS\n")
    rc = cli.main(["replay", str(recorded_bag()), "--out", str(tmp_path / "r"), "--start", "1.0",
                   "--check", str(scenario)])
    out = capsys.readouterr().out
    assert "OPEN LOOP" in out and "task give 'octopus'" in out
    assert rc == 1  # one property fails
    assert "FAIL never_detected" in out and "detected" in out
    assert (tmp_path / "r" / "replay.json").is_file()


def test_a_recipe_named_by_an_older_bag_still_loads() -> None:
    from pps_bt.bags.playback import _load_recipe
    from pps_bt.experiments.replay_tree import handover_tree

    assert _load_recipe("pps_bt.experiments.run_bag:handover_tree") is handover_tree
    assert _load_recipe("pps_bt.experiments.replay_tree:handover_tree") is handover_tree
