"""The per-period messages the recorder writes with its own CDR writer are byte for byte
what rosbags serialises for the same message (decoded back and serialised again)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_bags import _Command, _Point  # the recorder-facing fakes

from pps_bt.bags import BagReader, BagRecorder, typestore
from pps_bt.knowledge import OPC, Agent, Object


def test_direct_cdr_matches_rosbags_for_every_per_period_message(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    now = [1.0]
    opc = OPC(clock=lambda: now[0])
    opc.add(Agent(name="partner", body_parts={"head": ((-0.6, 0.0, 0.4), 0.9)}))
    with BagRecorder(tmp_path / "bag") as rec:
        rec.watch_opc(opc, time_s=1.0)
        for k in range(3):
            t = 0.02 * k + 1.0
            now[0] = t
            opc.add(Object(name=f"cup{k}", position=(0.1 * k, 0.0, 0.0)), source="ü")
            rec.record_clock(t)
            rec.record_joint_state(t, {"r_elbow": 0.3 * k, "torso_yaw": -0.1},
                                   {"r_elbow": 0.5} if k else None)
            rec.record_skin(t, {"r_palm_0": 0.25 * k, "r_palm_1": 0.0, "l_forearm_3": 0.9})
            rec.record_pps(t, [_Point("right", "forearm", "r_forearm", rng.normal(size=3),
                                      np.array([0.0, 0.6, 0.8]), 0.4 * k, bool(k % 2))])
            n = 3 + k
            rec.record_command(t, "left", _Command(
                tuple(f"j{i}" for i in range(n)), rng.normal(size=n), -np.ones(n),
                np.ones(n), rng.normal(size=n), "OK" if k else "STALLED", "é" * k, k))
    bag = BagReader(tmp_path / "bag")
    store = typestore()
    topics = ("/clock/sim", "/joint_states", "/skin/pressures", "/pps/activations",
              "/control/command")
    assert all(len(list(bag.raw(t))) == 3 for t in topics)
    assert len(list(bag.raw("/opc/events"))) == 4  # present, then three added
    for topic in (*topics, "/opc/events"):
        for _t, data in bag.raw(topic):
            msg = bag.decode(topic, data)
            assert bytes(store.serialize_cdr(msg, bag.topics[topic])) == data, topic
    js = [m.message for m in bag.messages("/joint_states")]
    assert list(js[0].name) == ["r_elbow", "torso_yaw"] and len(js[0].velocity) == 0
    assert np.isnan(js[1].velocity[1]) and js[1].velocity[0] == 0.5
    cmd = [m.message for m in bag.messages("/control/command")][2]
    assert cmd.message == "éé" and cmd.active_points == 2 and len(cmd.q_ref) == 5
    clock = [m.message.time_s for m in bag.messages("/clock/sim")]
    assert clock == [1.0, 1.02, 1.04]


def test_kept_string_blocks_are_right_wherever_they_land(tmp_path: Path) -> None:
    """The same joint names after arm names of 4, 5 and 6 bytes (each shifts the block
    by a different padding): every message is still rosbags' bytes."""
    names = ("r_shoulder_pitch", "r_elbow", "torso_yaw", "x")
    n = len(names)
    with BagRecorder(tmp_path / "bag") as rec:
        for k, arm in enumerate(("abc", "left", "right", "abc")):
            rec.record_command(0.02 * k, arm, _Command(
                names, np.full(n, 0.1 * k), -np.ones(n), np.ones(n), np.zeros(n),
                "OK", "", 0))
            rec.record_joint_state(0.02 * k, dict.fromkeys(names, 0.5 * k))
    bag = BagReader(tmp_path / "bag")
    store = typestore()
    for topic in ("/control/command", "/joint_states"):
        raw = list(bag.raw(topic))
        assert len(raw) == 4
        for _t, data in raw:
            msg = bag.decode(topic, data)
            assert bytes(store.serialize_cdr(msg, bag.topics[topic])) == data, topic
    arms = [m.message.arm for m in bag.messages("/control/command")]
    assert arms == ["abc", "left", "right", "abc"]
    assert all(list(m.message.joint_names) == list(names)
               for m in bag.messages("/control/command"))
