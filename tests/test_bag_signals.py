"""Signals read from a bag (pps_bt.bags.signals): a small bag recorded here with known
motion, checked against the values it was recorded from and against opc_at."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest

from pps_bt.bags import BagReader, BagRecorder, opc_at
from pps_bt.bags.signals import (
    SIGNAL_KINDS,
    BagSignals,
    Series,
    SignalCall,
    SignalError,
    UnknownSignalError,
)
from pps_bt.knowledge import OPC, Agent, Object, Relation

DT = 0.1
HEAD = np.array([-0.6, 0.0, 0.4])


def hand_at(t: float) -> np.ndarray:
    """The right hand moves 0.1 m/s toward the head: 0.5 m away at 0 s, 0.1 m at 4 s."""
    return np.array([-0.1 - 0.1 * t, 0.0, 0.4])


def record_synthetic(path: Path, *, pps: bool = True) -> Path:
    """A 5 s bag: the hand approaching the partner's head, the partner taking the octopus
    at 2 s and leaving at 4.5 s, a Give tree whose Release succeeds at 3 s, two lines."""
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    opc.add(Agent(name="partner", body_parts={"head": (tuple(HEAD), 1.0)}), source="sim")
    opc.add(Object(name="octopus", position=(-0.3, 0.1, 0.0)), source="sim")
    offer, release = py_trees.behaviours.Success("Offer"), py_trees.behaviours.Running("Release")
    root = py_trees.composites.Sequence("Give", memory=True, children=[offer, release])
    with BagRecorder(path, clock=lambda: now[0]) as rec:
        rec.watch_opc(opc)
        for k in range(51):
            t = now[0] = round(k * DT, 10)
            if k == 20:
                opc.add(Relation(subject="partner", verb="holds", object="octopus"),
                        source="perception")
            if k == 45:
                opc.delete("partner", source="lifetime")
            if k > 0:
                opc.set("octopus", source="sim", position=(-0.3, 0.1, 0.01 * k))
            statuses = {"Give": "INVALID", "Offer": "INVALID", "Release": "INVALID"}
            if t >= 1.0:
                statuses = {"Give": "RUNNING", "Offer": "SUCCESS", "Release": "RUNNING"}
            if t >= 3.0:
                statuses = {"Give": "SUCCESS", "Offer": "SUCCESS", "Release": "SUCCESS"}
            for node in (root, offer, release):
                node.status = py_trees.common.Status[statuses[node.name]]
            rec.record_tree(root, t)
            T = np.eye(4)
            T[:3, 3] = hand_at(t)
            rec.record_tf(t, {"r_hand": T})
            rec.record_joint_state(t, {"r_elbow": 0.1 * t})
            if pps and t >= 1.0:
                rec.record_pps(t, [SimpleNamespace(
                    side="right", part="hand", link="r_hand", activation=min(1.0, 0.2 * t),
                    p_root=hand_at(t), n_root=(1.0, 0.0, 0.0), tactile=False)])
        rec.record_line(0.5, "partner", "Can you give me the octopus?")
        rec.record_line(1.0, "robot", "I will give it to you.")
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_synthetic(tmp_path_factory.mktemp("signals") / "bag")


@pytest.fixture(scope="module")
def signals(bag: Path) -> BagSignals:
    return BagSignals(bag)


def test_distance_follows_the_recorded_motion_and_is_unknown_without_the_partner(
        signals: BagSignals) -> None:
    s = signals.signal("distance", "r_hand", "partner.head")
    assert s.kind == "number" and s.unit == "m"
    assert set(s.topics) == {"/tf", "/opc/events"}
    for t, d in zip(s.times_s, s.values, strict=True):
        if t < 4.5 - 1e-9:
            assert d == pytest.approx(np.linalg.norm(hand_at(t) - HEAD), abs=1e-9)
        else:  # the partner was removed from the OPC at 4.5 s
            assert math.isnan(d)
    assert s.sample(np.array([3.05]))[0] == pytest.approx(0.2, abs=1e-9)  # held from 3.0


def test_opc_points_are_rebuilt_incrementally_as_opc_at_rebuilds_them(bag: Path,
                                                                       signals: BagSignals
                                                                       ) -> None:
    t, xyz, _ = signals.point("octopus")
    reader = BagReader(bag)
    for k in (0, 7, 33, len(t) - 1):
        state = opc_at(reader, float(t[k]))
        octopus = next(e for e in state["entities"] if e["name"] == "octopus")
        assert xyz[k] == pytest.approx(octopus["position"])


def test_opc_query_turns_true_when_the_relation_is_added(signals: BagSignals) -> None:
    s = signals.signal("opc", "name == octopus and relation(partner, holds, self)")
    v = s.sample(np.array([1.9, 2.0, 4.0]))
    assert v.tolist() == [0.0, 1.0, 1.0]
    with pytest.raises(SignalError, match="position"):
        signals.signal("opc", "name == == octopus")


def test_status_outcomes_and_coverage(signals: BagSignals) -> None:
    s = signals.signal("status", "Release")
    assert s.sample(np.array([0.5, 1.5, 3.0])).tolist() == ["INVALID", "RUNNING", "SUCCESS"]
    assert signals.signal("status", "Give/Release").sample(np.array([3.0]))[0] == "SUCCESS"
    outcomes = signals.outcomes(["Release", "Offer"])
    assert outcomes["Release"] == ("SUCCESS", pytest.approx(1.0), pytest.approx(3.0))
    cov = signals.coverage()
    assert cov["Give/Release"] == {"INVALID", "RUNNING", "SUCCESS"}
    with pytest.raises(UnknownSignalError, match="Release"):  # lists what exists
        signals.signal("status", "Relase")


def test_said_is_an_event_at_the_line_stamp(signals: BagSignals) -> None:
    s = signals.signal("said", "partner", "give me")
    assert s.kind == "event" and s.times_s.tolist() == [0.5]
    assert s.sample(np.array([0.4, 0.5, 0.6])).tolist() == [0.0, 1.0, 0.0]
    assert len(signals.signal("said", "robot", "give me")) == 0
    with pytest.raises(UnknownSignalError, match="partner, robot"):
        signals.signal("said", "nobody", "x")


def test_activation_is_zero_in_periods_without_a_point(signals: BagSignals) -> None:
    s = signals.signal("activation", "right_hand")
    v = s.sample(np.array([0.5, 1.0, 2.0, 4.0]))
    assert v == pytest.approx([0.0, 0.2, 0.4, 0.8])
    assert signals.signal("activation", "left_hand").values.max() == 0.0
    with pytest.raises(UnknownSignalError, match="right_hand"):
        signals.signal("activation", "r_hand")


def test_rate_of_a_distance(signals: BagSignals) -> None:
    s = signals.signal("rate", SignalCall("distance", ("r_hand", "partner.head")))
    known = s.values[np.isfinite(s.values)]
    assert known == pytest.approx(-0.1, abs=1e-6)  # metres per second toward the head
    assert s.unit == "m/s"


def test_unknown_names_list_what_the_bag_holds(signals: BagSignals) -> None:
    with pytest.raises(UnknownSignalError, match="distance.*status.*opc"):
        signals.signal("speed", "r_hand")
    with pytest.raises(UnknownSignalError, match="r_hand.*octopus.*partner.head"):
        signals.signal("distance", "r_hnd", "partner.head")
    with pytest.raises(SignalError, match="/truth/partner"):
        signals.signal("distance", "r_hand", "truth.partner.head")
    with pytest.raises(SignalError, match="takes 2"):
        signals.signal("distance", "r_hand")


def test_a_missing_topic_names_the_topic(tmp_path: Path) -> None:
    signals = BagSignals(record_synthetic(tmp_path / "bag", pps=False))
    with pytest.raises(SignalError, match="/pps/activations.*record it"):
        signals.signal("activation", "right_hand")


def test_each_function_gives_the_kind_it_declares(signals: BagSignals) -> None:
    calls = {"distance": ("r_hand", "partner.head"), "position": ("octopus", "z"),
             "activation": ("any",), "status": ("Give",), "opc": ("kind == object",),
             "said": ("robot", "give"),
             "rate": (SignalCall("distance", ("r_hand", "partner.head")),)}
    assert set(calls) == set(SIGNAL_KINDS)
    for function, args in calls.items():
        assert signals.signal(function, *args).kind == SIGNAL_KINDS[function], function


def changes(s: Series) -> list[tuple[float, object]]:
    """The (time, value) of each sample whose value differs from the one before."""
    out: list[tuple[float, object]] = []
    for t, v in zip(s.times_s.tolist(), s.values.tolist(), strict=True):
        if not out or out[-1][1] != v:
            out.append((round(t, 6), v))
    return out


def test_a_compact_copy_keeps_the_events_and_thins_the_poses(bag: Path, tmp_path: Path) -> None:
    from pps_bt.bags.samples import compact

    counts = compact(bag, tmp_path / "small", rate_hz=2.0)
    small = BagSignals(tmp_path / "small")
    full = BagSignals(bag)
    assert counts["/tf"] == 11 and counts["/dialogue"] == 2  # 2 Hz over 5 s; every line
    # the statuses change at 1 s and 3 s: those ticks are kept, and one a second between
    ticks = small.signal("status", "Release")
    assert {1.0, 3.0} <= set(np.round(ticks.times_s, 6)) and len(ticks) < 51 / 2
    for call in (("opc", "name == octopus and relation(partner, holds, self)"),
                 ("status", "Release"), ("said", "partner", "give me")):
        assert changes(full.signal(*call)) == changes(small.signal(*call)), call
    d = small.signal("distance", "r_hand", "partner.head")
    assert d.values[np.isfinite(d.values)] == pytest.approx(
        [np.linalg.norm(hand_at(t) - HEAD) for t in d.times_s[np.isfinite(d.values)]])
