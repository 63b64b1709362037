"""Interop: a recorded bag is an MCAP file with ROS 2 schemas (what Foxglove reads), and
every message decodes with an independent reader (the ``mcap`` package and its ROS 2
decoder), with the same values pps-bt's reader gives."""

from __future__ import annotations

from collections import Counter

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from test_bag_playback import recorded_bag

from pps_bt.bags import BagReader


def test_every_message_decodes_with_the_mcap_ros2_decoder() -> None:
    path = next(recorded_bag().glob("*.mcap"))
    ours = BagReader(recorded_bag())
    counts: Counter[str] = Counter()
    first: dict[str, object] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        schemas = summary.schemas.values()
        assert schemas and all(s.encoding == "ros2msg" and s.data for s in schemas)
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            first.setdefault(channel.topic, decoded)
            assert message.log_time >= 0
    assert dict(counts) == ours.counts
    names = {s.name for s in schemas}
    assert {"visualization_msgs/msg/MarkerArray", "pps_bt_msgs/msg/TreeStatus",
            "sensor_msgs/msg/Image", "pps_bt_msgs/msg/BodyParts"} <= names
    js = next(iter(ours.messages("/joint_states"))).message
    theirs = first["/joint_states"]
    assert list(theirs.name) == list(js.name)  # type: ignore[attr-defined]
    assert np.allclose(theirs.position, js.position)  # type: ignore[attr-defined]
    tree = first["/tree/status"]
    assert tree.tree == "Give (stoppable)" and len(tree.names) == len(tree.statuses)  # type: ignore[attr-defined]
