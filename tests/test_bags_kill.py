"""A recorder killed mid-run (SIGKILL, no close) leaves a bag that reads up to its last
flush: messages, tree, and the OPC rebuilt from its events."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pps_bt import cli
from pps_bt.bags import BagReader, opc_at, tree_at

_CHILD = textwrap.dedent("""
    import sys, time
    import py_trees
    from pps_bt.bags import BagRecorder, RecorderConfig
    from pps_bt.knowledge import OPC, Object
    from pps_bt.skills.skill import Observation

    now = [0.0]
    opc = OPC(history=True, clock=lambda: now[0])
    recs = [BagRecorder(path, storage, clock=lambda: now[0],
                        config=RecorderConfig(flush_period_s=0.1))
            for path, storage in zip(sys.argv[1::2], sys.argv[2::2])]
    for rec in recs:
        rec.watch_opc(opc)
    opc.add(Object(name="duck", position=(0.0, 0.0, 0.0)))
    root = py_trees.behaviours.Running("Wait")
    for k in range(1, 51):                      # 1 s of sim time, 20 ms periods
        now[0] = 0.02 * k
        opc.set("duck", position=(0.01 * k, 0.0, 0.0))
        root.tick_once()
        for rec in recs:
            rec.record_tree(root, now[0])
            rec.on_period(Observation(time=now[0], q={"r_elbow": 0.01 * k}))
    for rec in recs:
        rec.flush()
        for k in range(51, 56):                 # written after the last flush: lost
            rec.record_joint_state(0.02 * k, {"r_elbow": 0.01 * k})
    print("flushed", flush=True)
    time.sleep(60)
""")


STORAGES = ("mcap", "sqlite3")


@pytest.fixture(scope="module")
def killed_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One child process records a bag of each storage, flushes, and is killed."""
    folder = tmp_path_factory.mktemp("killed")
    bags = {storage: folder / storage for storage in STORAGES}
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    args = [str(a) for storage, path in bags.items() for a in (path, storage)]
    child = subprocess.Popen([sys.executable, "-c", _CHILD, *args],
                             stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "flushed"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    return bags


@pytest.mark.parametrize("storage", STORAGES)
def test_a_killed_recorder_leaves_a_readable_bag(killed_bags: dict[str, Path], storage: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bag_path = killed_bags[storage]
    assert not (bag_path / "metadata.yaml").exists()  # the writer never closed
    bag = BagReader(bag_path)
    assert not bag.complete
    assert bag.counts["/joint_states"] == 50
    assert bag.counts["/tree/status"] == 50
    assert bag.counts["/opc/events"] == 51
    assert bag.end_s == pytest.approx(1.0)
    last = list(bag.messages("/joint_states"))[-1]
    assert last.message.position[0] == pytest.approx(0.5)
    snap = opc_at(bag, 0.5)
    assert [e["position"] for e in snap["entities"]] == [[0.25, 0.0, 0.0]]
    state = tree_at(bag, 0.51)
    assert state is not None and state.time_s == pytest.approx(0.5)
    assert state.nodes[0].status == "RUNNING"
    assert cli.main(["bag", "info", str(bag_path)]) == 0
    assert "salvaged" in capsys.readouterr().out


def test_a_torn_last_chunk_is_dropped_not_misread(killed_bags: dict[str, Path],
                                                  tmp_path: Path) -> None:
    data = (killed_bags["mcap"] / "mcap.mcap").read_bytes()
    torn = tmp_path / "torn"
    torn.mkdir()
    (torn / "torn.mcap").write_bytes(data[:len(data) * 9 // 10])  # the kill fell inside a chunk
    bag = BagReader(torn)
    assert not bag.complete
    assert 0 < bag.counts["/joint_states"] < 50
    times = [m.time_s for m in bag.messages("/joint_states")]
    assert times == sorted(times) and times[-1] < 1.0
