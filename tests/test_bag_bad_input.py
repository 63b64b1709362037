"""Bad bags given to replay: each is refused with what is wrong and how to fix it, and a
bag cut short never replays silently as if it were whole."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import py_trees
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from test_bag_playback import recorded_bag

from pps_bt import cli
from pps_bt.bags import BagFormatError, BagReader, BagRecorder
from pps_bt.bags.playback import ReplayError, replay


def _copy(tmp_path: Path) -> Path:
    return Path(shutil.copytree(recorded_bag(), tmp_path / "bag"))


def test_a_truncated_bag_is_salvaged_and_says_so(tmp_path: Path) -> None:
    bag = _copy(tmp_path)
    (bag / "metadata.yaml").unlink()
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.9)])
    reader = BagReader(bag)
    assert not reader.complete and reader.end_s < BagReader(recorded_bag()).end_s
    try:
        result = replay(reader, out=tmp_path / "out")
    except ReplayError as exc:  # cut before the tree ran: refused, with the reason
        assert "/run/task" in str(exc) or "cut short" in str(exc)
    else:
        assert any("salvaged" in n for n in result.report.notes)


def test_a_corrupt_bag_is_refused(tmp_path: Path) -> None:
    bag = _copy(tmp_path)
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(b"\x89MCAP0\r\n" + b"\x00garbage" * 100)
    with pytest.raises(BagFormatError, match="cannot read the bag.*record the run again"):
        BagReader(bag)


def test_a_foreign_bag_is_refused(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(tmp_path / "foreign", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        w.write(c, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="hi"),
                                          "std_msgs/msg/String"))
    with pytest.raises(ReplayError, match="not recorded by pps-bt"):
        replay(tmp_path / "foreign", out=tmp_path / "out")
    assert cli.main(["replay", str(tmp_path / "foreign"), "--out", str(tmp_path / "o")]) == 2


def test_missing_topics_are_named(tmp_path: Path) -> None:
    now = [0.0]
    with BagRecorder(tmp_path / "thin", clock=lambda: now[0]) as rec:
        rec.record_task(0.0, "give", "cup", "give me the cup", "pps_bt.experiments."
                        "replay_tree:handover_tree")
        rec.record_tree(py_trees.behaviours.Running("Give"), 0.0)
        rec.record_joint_state(0.0, {"r_elbow": 0.1})
    with pytest.raises(ReplayError, match=r"lacks /tf, /opc/events"):
        replay(tmp_path / "thin", out=tmp_path / "out")


def test_an_unknown_message_type_without_definition_is_refused(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg("float64 x", "foo_msgs/msg/Bar"))
    with Writer(tmp_path / "odd", version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        c = w.add_connection("/bar", "foo_msgs/msg/Bar", typestore=store)
        w.write(c, 1, store.serialize_cdr(store.types["foo_msgs/msg/Bar"](x=1.0),
                                          "foo_msgs/msg/Bar"))
    db = next((tmp_path / "odd").glob("*.db3"))
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE message_definitions SET encoded_message_definition = ''")
    conn.close()
    with pytest.raises(BagFormatError, match="no definition of foo_msgs/msg/Bar"):
        BagReader(tmp_path / "odd")


def test_a_bag_of_an_older_format_is_refused_with_the_fix(tmp_path: Path) -> None:
    bag = _copy(tmp_path)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("pps-bt-bag/2", "pps-bt-bag/1"))
    with pytest.raises(ReplayError, match=r"pps-bt-bag/1 bag.*record the run again"):
        replay(bag, out=tmp_path / "out")
