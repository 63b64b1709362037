"""Bags: every message kind round-trips, the bag decodes with its own definitions, opc_at
equals the OPC's own history, bad input fails clearly."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pps_bt import cli
from pps_bt.bags import (
    MESSAGE_NAMES,
    BagConfigError,
    BagFormatError,
    BagNotFoundError,
    BagReader,
    BagRecorder,
    RecorderConfig,
    UnknownTopicError,
    message_definition,
    msgtype,
    opc_at,
    tree_at,
)
from pps_bt.behaviors import Runtime
from pps_bt.behaviors.testing import ScriptedBackend
from pps_bt.knowledge import OPC, Agent, BodyPart, Object, Relation
from pps_bt.robot.backend import CameraFrame
from pps_bt.skills.skill import Observation

STORAGES = ("mcap", "sqlite3")


@dataclass(frozen=True)
class _Point:  # the fields of a PPSPoint the recorder reads
    side: str
    part: str
    link: str
    p_root: np.ndarray
    n_root: np.ndarray
    activation: float
    tactile: bool


@dataclass(frozen=True)
class _Command:  # the fields of a ControlCommand the recorder reads
    joint_names: tuple[str, ...]
    qdot: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    q_ref: np.ndarray
    status: str
    message: str
    active_points: int


def _pose(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = q, rng.normal(size=3)
    return T


def _rotation(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("storage", STORAGES)
def test_every_kind_round_trips(tmp_path: Path, storage: str) -> None:
    rng = np.random.default_rng(0)
    T_hand = _pose(rng)
    image = rng.integers(0, 255, size=(6, 8, 3), dtype=np.uint8)
    K = np.array([[200.0, 0, 4], [0, 200.0, 3], [0, 0, 1]])
    frame = CameraFrame("left_eye", image, K, _pose(rng), time=0.25)
    point = _Point("right", "forearm", "r_forearm", np.array([0.1, -0.2, 0.3]),
                   np.array([0.0, 0.6, 0.8]), 0.7, False)
    command = _Command(("r_shoulder_pitch", "r_elbow"), np.array([0.1, -0.2]),
                       np.array([-0.4, -0.3]), np.array([0.4, 0.35]), np.array([-0.5, 0.8]),
                       "OK", "", 1)
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    root = py_trees.composites.Sequence("Give", memory=True, children=[
        py_trees.behaviours.Success("Detect"), py_trees.behaviours.Running("Plan")])
    root.tick_once()
    with BagRecorder(tmp_path / "bag", storage, clock=lambda: now[0]) as rec:
        rec.watch_opc(opc)
        now[0] = 0.1
        opc.add(Object(name="duck", position=(-0.3, 0.1, 0.05), valence=0.5), source="eyes")
        rec.record_joint_state(0.1, {"r_elbow": 0.8, "r_shoulder_pitch": -0.5},
                               {"r_elbow": 0.1, "r_shoulder_pitch": 0.0})
        rec.record_tf(0.12, {"r_hand": T_hand})
        rec.record_camera(frame)
        rec.record_tree(root, 0.3)
        rec.record_line(0.4, "partner", "give me the duck")
        rec.record_pps(0.5, [point])
        rec.record_command(0.6, "right", command)
        rec.add_topic("/notes", "std_msgs/msg/String")
        rec.write("/notes", rec.message("std_msgs/msg/String", data="hello"), 0.7)
    bag = BagReader(tmp_path / "bag")
    assert bag.complete and bag.storage == storage
    by_topic = {m.topic: m for m in bag.messages()}
    assert set(by_topic) == {"/opc/events", "/joint_states", "/tf", "/left_eye/image_raw",
                             "/left_eye/camera_info", "/tree/status", "/dialogue",
                             "/pps/activations", "/control/command", "/notes"}
    js = by_topic["/joint_states"]
    assert js.time_s == pytest.approx(0.1) and js.msgtype == "sensor_msgs/msg/JointState"
    assert list(js.message.name) == ["r_elbow", "r_shoulder_pitch"]
    np.testing.assert_array_equal(js.message.position, [0.8, -0.5])
    np.testing.assert_array_equal(js.message.velocity, [0.1, 0.0])
    assert js.message.header.stamp.sec == 0 and js.message.header.stamp.nanosec == 100_000_000
    tfs = [m for m in bag.messages("/tf")]
    hand = tfs[0].message.transforms[0]
    assert hand.header.frame_id == "root_link" and hand.child_frame_id == "r_hand"
    t, r = hand.transform.translation, hand.transform.rotation
    np.testing.assert_allclose([t.x, t.y, t.z], T_hand[:3, 3])
    np.testing.assert_allclose(_rotation(r.w, r.x, r.y, r.z), T_hand[:3, :3], atol=1e-12)
    assert tfs[1].message.transforms[0].child_frame_id == "left_eye_optical"
    img = by_topic["/left_eye/image_raw"].message
    assert (img.height, img.width, img.encoding, img.step) == (6, 8, "rgb8", 24)
    np.testing.assert_array_equal(np.asarray(img.data).reshape(6, 8, 3), image)
    info = by_topic["/left_eye/camera_info"].message
    np.testing.assert_array_equal(np.asarray(info.k).reshape(3, 3), K)
    tree = by_topic["/tree/status"].message
    assert list(tree.names) == ["Give", "Detect", "Plan"]
    assert list(tree.statuses) == ["RUNNING", "SUCCESS", "RUNNING"]
    assert list(tree.parents) == [-1, 0, 0] and tree.tree == "Give"
    ev = by_topic["/opc/events"].message
    assert (ev.kind, ev.name, ev.entity_kind, ev.source, ev.seq) == (
        "added", "duck", "object", "eyes", 1)
    assert json.loads(ev.payload) == opc.get("duck").to_json()
    line = by_topic["/dialogue"].message
    assert (line.speaker, line.text) == ("partner", "give me the duck")
    pps = by_topic["/pps/activations"].message
    assert (pps.side, pps.body_part, pps.link, pps.activation, pps.tactile) == (
        "right", "forearm", "r_forearm", 0.7, False)
    assert (pps.point.x, pps.point.y, pps.point.z) == (0.1, -0.2, 0.3)
    assert (pps.normal.x, pps.normal.y, pps.normal.z) == (0.0, 0.6, 0.8)
    cmd = by_topic["/control/command"].message
    assert list(cmd.joint_names) == list(command.joint_names) and cmd.arm == "right"
    for name in ("qdot", "lower", "upper", "q_ref"):
        np.testing.assert_array_equal(getattr(cmd, name), getattr(command, name))
    assert (cmd.status, cmd.active_points) == ("OK", 1)
    assert by_topic["/notes"].message.data == "hello"
    assert bag.counts["/tf"] == 2
    window = list(bag.messages(["/tf", "/dialogue"], start_s=0.2, end_s=0.45))
    assert [m.topic for m in window] == ["/tf", "/dialogue"]


def test_pps_types_decode_with_a_fresh_typestore_from_the_bags_definitions(
        tmp_path: Path) -> None:
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    opc.add(Agent(name="icub"))
    root = py_trees.behaviours.Success("Done")
    root.tick_once()
    with BagRecorder(tmp_path / "bag") as rec:
        rec.watch_opc(opc, time_s=0.0)
        rec.record_tree(root, 0.1)
        rec.record_line(0.2, "robot", "hello")
        rec.record_pps(0.3, [_Point("left", "hand", "l_hand", np.zeros(3), np.ones(3) / 3**0.5,
                                    0.4, True)])
        rec.record_command(0.4, "left", _Command(("l_elbow",), np.zeros(1), -np.ones(1),
                                                 np.ones(1), np.zeros(1), "OK", "", 0))
        rec.record_skin(0.5, {"r_palm_0": 0.2, "r_palm_1": 0.0})
        rec.record_truth(0.5, {"head": (-0.8, 0.0, 0.3)})
        rec.record_scene(0.5, opc)
        rec.record_task(0.5, "give", "duck", "give me the duck", "m:f")
        rec.record_hand(0.5, "right", 0.6)
        rec.record_clock(0.5)
    seen = set()
    with Reader(tmp_path / "bag") as reader:  # plain rosbags, nothing of pps-bt
        for connection, _ts, raw in reader.messages():
            if not connection.msgtype.startswith("pps_bt_msgs/"):
                continue
            fresh = get_typestore(Stores.EMPTY)
            fresh.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
            msg = fresh.deserialize_cdr(raw, connection.msgtype)
            seen.add(connection.msgtype)
            name = connection.msgtype.rsplit("/", 1)[1]
            fields = [line.split()[1] for line in message_definition(name).splitlines()
                      if line.strip() and not line.startswith("#")]
            assert list(msg.__dataclass_fields__)[:-1] == fields
    assert seen == {msgtype(n) for n in MESSAGE_NAMES}


def _scripted_opc(clock: list[float]) -> OPC:
    opc = OPC(history=True, clock=lambda: clock[0])
    opc.add(Agent(name="icub"), source="robot")  # before the recorder starts
    return opc


@pytest.mark.parametrize("storage", STORAGES)
def test_opc_at_equals_the_stores_own_history(tmp_path: Path, storage: str) -> None:
    now = [0.0]
    opc = _scripted_opc(now)
    rng = np.random.default_rng(1)
    with BagRecorder(tmp_path / "bag", storage, clock=lambda: now[0]) as rec:
        rec.watch_opc(opc)
        for k in range(1, 41):
            now[0] = 0.05 * k
            if k == 2:
                opc.add(Object(name="duck", position=(-0.3, 0.1, 0.05), lifetime_s=0.4))
                opc.add(Agent(name="partner",
                              body_parts={"right_hand": BodyPart((-0.4, 0.2, 0.1))}))
                opc.add(Relation(subject="partner", verb="holds", object="duck"))
            elif 2 < k < 10 or 20 < k < 24:
                opc.set("duck", position=tuple(rng.normal(size=3) * 0.1), source="eyes")
            elif k == 18:
                opc.expire(now[0])  # the duck's lifetime ran out at 0.85 s: the relation goes
            elif k == 20:
                opc.add(Object(name="duck", position=(0.0, 0.0, 0.0), valence=-0.5))
            elif k == 25:
                opc.set("partner", emotions={"happy": 0.6})
            elif k == 30:
                opc.delete("partner")
    bag = BagReader(tmp_path / "bag")
    times = [0.0, 0.05, 0.1, 0.12, 0.3, 0.45, 0.8499, 0.85, 0.86, 0.7, 1.0, 1.25, 1.5, 2.0, 5.0]
    for t in times:
        assert opc_at(bag, t) == opc.at(t), f"t = {t} s"
    assert [e["name"] for e in opc_at(bag, 0.3)["entities"]] == [
        "icub", "duck", "partner", "partner holds duck"]
    assert [e["name"] for e in opc_at(bag, 1.0)["entities"]] == ["icub", "partner", "duck"]


def test_a_runtime_records_joints_ticks_and_the_opc(tmp_path: Path) -> None:
    backend = ScriptedBackend()
    opc = OPC(history=True, clock=lambda: backend.time)
    opc.add(Object(name="cup", position=(-0.3, 0.0, 0.0)))
    runtime = Runtime(backend, opc, worker_threads=0)
    rec = BagRecorder(tmp_path / "bag", backend=backend,
                      config=RecorderConfig(joint_states_hz=25.0, tf_hz=0.0))
    runtime.add_reactive(rec.on_period, name="bag")
    rec.watch_opc(opc)
    running, success = py_trees.common.Status.RUNNING, py_trees.common.Status.SUCCESS
    counter = py_trees.behaviours.StatusQueue("Count", queue=[running] * 4, eventually=success)
    bt = py_trees.trees.BehaviourTree(py_trees.composites.Sequence("Task", memory=True,
                                                                   children=[counter]))
    bt.add_post_tick_handler(rec.on_tick)
    result = runtime.run(bt, time_limit_s=2.0)
    rec.close()
    runtime.close()
    bag = BagReader(tmp_path / "bag")
    assert result.outcome == "success"
    assert bag.counts["/tree/status"] == result.ticks == 5
    periods = result.periods
    assert bag.counts["/joint_states"] == math.ceil(periods / 2)  # 25 Hz of 50 Hz periods
    state = tree_at(bag, 0.25)
    assert state is not None and state.time_s == pytest.approx(0.2)
    assert [(n.name, n.status, n.depth) for n in state.nodes] == [
        ("Task", "RUNNING", 0), ("Count", "RUNNING", 1)]
    last = tree_at(bag, 10.0)
    assert last is not None and last.nodes[0].status == "SUCCESS"
    assert tree_at(bag, -1.0) is None
    assert [e["name"] for e in opc_at(bag, 0.0)["entities"]] == ["cup"]


@pytest.mark.parametrize("stamp", [math.nan, math.inf, -math.inf, -0.1])
def test_a_bad_stamp_is_refused(tmp_path: Path, stamp: float) -> None:
    with BagRecorder(tmp_path / "bag") as rec:
        with pytest.raises(BagConfigError, match="finite sim time"):
            rec.record_line(stamp, "robot", "hi")
        rec.record_line(0.0, "robot", "still fine")
    assert BagReader(tmp_path / "bag").counts == {"/dialogue": 1}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_message_that_cannot_be_serialised_fails_the_flush_not_silently(
        tmp_path: Path, storage: str) -> None:
    """Messages are serialised at the flush (on the writer thread for MCAP): a bad field
    surfaces there as a BagConfigError; the messages around it are written."""
    rec = BagRecorder(tmp_path / "bag", storage)  # type: ignore[arg-type]
    rec.record_line(0.0, "robot", "before")
    bad = rec.message("std_msgs/msg/String", data=12345)  # not a str
    rec.add_topic("/bad", "std_msgs/msg/String")
    rec.write("/bad", bad, 0.01)
    rec.record_line(0.02, "robot", "after")
    with pytest.raises(BagConfigError, match=r"writing the bag .* failed on a message on /bad"):
        rec.flush()
    rec.record_line(0.03, "robot", "later")
    rec.close()
    texts = [m.message.text for m in BagReader(tmp_path / "bag").messages("/dialogue")]
    assert texts == ["before", "after", "later"]


def test_unknown_topics_name_the_known_ones(tmp_path: Path) -> None:
    with BagRecorder(tmp_path / "bag") as rec:
        msg = rec.message("std_msgs/msg/String", data="x")
        with pytest.raises(UnknownTopicError, match=r"/nowhere.*add_topic") as exc:
            rec.write("/nowhere", msg, 0.0)
        assert "/joint_states" in str(exc.value)
        with pytest.raises(BagConfigError, match="carries"):
            rec.write("/dialogue", msg, 0.0)
        with pytest.raises(BagConfigError, match="unknown message type"):
            rec.add_topic("/x", "std_msgs/msg/NoSuchType")
        rec.record_line(0.0, "robot", "hi")
    bag = BagReader(tmp_path / "bag")
    with pytest.raises(UnknownTopicError, match=r"no topic /tf.*\['/dialogue'\]"):
        list(bag.messages("/tf"))
    with pytest.raises(BagConfigError, match="finite"):
        list(bag.messages(start_s=math.nan))
    with pytest.raises(BagFormatError, match="no /opc/events"):
        opc_at(bag, 1.0)
    with pytest.raises(BagFormatError, match="no /tree/status"):
        tree_at(bag, 1.0)


def test_missing_foreign_and_existing_paths(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(BagNotFoundError, match="no bag at"):
        BagReader(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagNotFoundError, match="0 .mcap/.db3 files"):
        BagReader(tmp_path / "empty")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagFormatError, match="not an MCAP file"):
        BagReader(junk)
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    with pytest.raises(BagFormatError, match="cannot read the bag"):
        BagReader(junk)
    with pytest.raises(BagConfigError, match="exists already"):
        BagRecorder(junk)
    (tmp_path / "file").write_text("")
    with pytest.raises(BagConfigError, match="cannot create the bag"):
        BagRecorder(tmp_path / "file" / "bag")
    with pytest.raises(BagConfigError, match="storage 'rosbag'"):
        BagRecorder(tmp_path / "bag", "rosbag")  # type: ignore[arg-type]
    with pytest.raises(BagConfigError, match="tf_hz"):
        RecorderConfig(tf_hz=math.nan)
    assert cli.main(["bag", "info", str(tmp_path / "missing")]) == 1
    assert "no bag at" in capsys.readouterr().err


def test_cli_info_opc_and_tree(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    root = py_trees.behaviours.Running("Wait")
    with BagRecorder(tmp_path / "bag", clock=lambda: now[0]) as rec:
        rec.watch_opc(opc)
        for k in range(3):
            now[0] = 0.5 * k
            if k == 0:
                opc.add(Object(name="duck", position=(0.0, 0.0, 0.0)))
            else:
                opc.set("duck", position=(0.1 * k, 0.0, 0.0))
            root.tick_once()
            rec.record_tree(root, now[0])
        rec.on_period(Observation(time=1.0, q={"r_elbow": 0.3}))
    assert cli.main(["bag", "info", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    assert "complete" in out and "/opc/events" in out and "pps_bt_msgs/msg/OpcEvent" in out
    assert "0.000 s .. 1.000 s" in out
    assert cli.main(["bag", "opc", str(tmp_path / "bag"), "--at", "0.6"]) == 0
    snap: dict[str, Any] = json.loads(capsys.readouterr().out)
    assert [e["position"] for e in snap["entities"]] == [[0.1, 0.0, 0.0]]
    assert cli.main(["bag", "tree", str(tmp_path / "bag"), "--at", "0.6"]) == 0
    assert "t = 0.500 s, tick 1 of 'Wait'" in capsys.readouterr().out
