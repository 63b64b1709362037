"""SQLite persistence: restart, crash, history replay, export, and damaged or busy files."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from pps_bt.knowledge import (
    OPC,
    Agent,
    CorruptDatabaseError,
    DatabaseLockedError,
    HistoryDisabledError,
    Object,
    ReadOnlyError,
    Relation,
    SnapshotFormatError,
)


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _fill(opc: OPC) -> None:
    opc.add(
        Object(
            name="duck",
            position=(-0.3, 0.1, 0.05),
            valence=0.5,
            lifetime_s=3.0,
            properties={"tags": ["toy", "yellow"]},
        ),
        source="perception",
    )
    opc.add(
        Agent(
            name="partner",
            body_parts={"head": ((-0.9, 0.0, 0.6), 0.95)},
            properties={"emotions": {"happy": 0.6}, "beliefs": ["duck is mine"]},
        )
    )
    opc.add(Relation(subject="partner", verb="holds", object="duck", time_s=0.5, manner="gently"))
    opc.lock("partner", "tree")


def test_restart_keeps_entities_relations_lifetimes_locks_and_ids(tmp_path: Path) -> None:
    clock = FakeClock()
    db = tmp_path / "opc.db"
    opc = OPC(db, clock=clock)
    _fill(opc)
    gone = opc.add(Object(name="gone"))
    opc.delete(gone)
    before = opc.snapshot()
    opc.close()

    again = OPC(db, clock=clock)
    assert again.snapshot() == before
    assert again.locked_by("partner") == "tree"
    assert [e.name for e in again.ask("relation(partner, holds, self)")] == ["duck"]
    assert again.add(Object(name="new")) == gone + 1  # ids are not reused after a restart
    clock.t = 3.0  # the duck's lifetime, written before the restart, still runs
    assert "duck" not in again and "partner holds duck" not in again
    again.close()


def test_committed_writes_survive_a_killed_process(tmp_path: Path) -> None:
    db = tmp_path / "crash.db"
    script = (
        "import os\n"
        "from pps_bt.knowledge import OPC, Object\n"
        f"opc = OPC({str(db)!r}, history=True, clock=lambda: 1.0)\n"
        "for i in range(50):\n"
        "    opc.add(Object(name=f'o{i}', valence=-0.5))\n"
        "with opc.transaction():\n"
        "    opc.set('o0', valence=0.5)\n"
        "    opc.delete('o1')\n"
        "os._exit(0)  # no close(), no cleanup\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)
    opc = OPC(db)
    assert len(opc) == 49
    assert opc.get("o0").valence == 0.5 and "o1" not in opc
    assert len(opc.history()) == 52


def test_history_replays_the_state_at_past_instants(tmp_path: Path) -> None:
    clock = FakeClock()
    for path in (None, tmp_path / "h.db"):
        opc = OPC(path, history=True, clock=clock)
        clock.t = 0.0
        taken = {}
        _fill(opc)
        taken[0.0] = opc.snapshot()
        for step in range(1, 30):
            clock.t = step * 0.2
            opc.set(
                "partner", source="tree", body_parts={"head": ((-0.9, 0.0, 0.6 + step * 0.01), 0.9)}
            )
            if step % 5 == 0:
                opc.set("duck")  # seen: its lifetime restarts
            if step == 12:
                opc.add(Object(name="octopus", valence=-0.8))
            if step == 20:
                opc.delete("octopus")
            taken[clock.t] = opc.snapshot()
        for t, snap in taken.items():
            replay = opc.at(t)
            assert replay["entities"] == snap["entities"], f"t = {t}"
        # between writes, the state is that of the last write before
        assert opc.at(2.5)["entities"] == taken[12 * 0.2]["entities"]
        # the duck was last seen at step 25 (5.0 s); with its 3 s lifetime it goes at 8.0 s
        assert opc.at(-1.0)["entities"] == []
        clock.t = 7.99
        assert "duck" in opc
        clock.t = 8.5
        assert "duck" not in opc
        assert "duck" not in [e["name"] for e in opc.at(8.0)["entities"]]
        assert "duck" in [e["name"] for e in opc.at(7.99)["entities"]]
        ops = [r.op for r in opc.history()]
        assert ops.count("added") == 4 and ops.count("removed") == 3  # octopus, duck, relation
        if path is not None:
            opc.close()
            reopened = OPC(path, read_only=True)
            assert reopened.at(2.5)["entities"] == taken[12 * 0.2]["entities"]
            reopened.close()


def test_history_export_is_json_lines(tmp_path: Path) -> None:
    clock = FakeClock()
    opc = OPC(tmp_path / "e.db", history=True, clock=clock)
    _fill(opc)
    clock.t = 1.0
    opc.set("duck", valence=-0.1)
    out = tmp_path / "history.jsonl"
    assert opc.export_history(out) == 4
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [line["op"] for line in lines] == ["added", "added", "added", "changed"]
    assert lines[-1]["entity"]["valence"] == -0.1 and lines[-1]["time_s"] == 1.0


def _file_bytes(path: Path) -> bytes:
    return path.read_bytes()


def test_a_file_that_is_not_sqlite_is_left_untouched(tmp_path: Path) -> None:
    bad = tmp_path / "notes.db"
    bad.write_bytes(b"these are my notes, not a database\n" * 100)
    before = _file_bytes(bad)
    with pytest.raises(CorruptDatabaseError, match="not an SQLite database"):
        OPC(bad)
    assert _file_bytes(bad) == before


def test_a_damaged_sqlite_file_is_refused_and_left_untouched(tmp_path: Path) -> None:
    db = tmp_path / "damaged.db"
    opc = OPC(db, clock=lambda: 0.0)
    for i in range(300):
        opc.add(Object(name=f"o{i}", properties={"note": "x" * 200}))
    opc.close()
    data = bytearray(db.read_bytes())
    for offset in range(4096 + 100, len(data) - 4096, 997):  # scribble over pages, keep the header
        data[offset : offset + 40] = b"\xff" * 40
    db.write_bytes(bytes(data))
    before = _file_bytes(db)
    with pytest.raises(CorruptDatabaseError):
        OPC(db)
    assert _file_bytes(db) == before


def test_another_applications_database_and_a_bad_row_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.db"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE customers (id INTEGER, name TEXT)")
    conn.commit()
    conn.close()
    before = _file_bytes(other)
    with pytest.raises(CorruptDatabaseError, match="something else"):
        OPC(other)
    assert _file_bytes(other) == before

    db = tmp_path / "row.db"
    opc = OPC(db, clock=lambda: 0.0)
    opc.add(Object(name="duck"))
    opc.close()
    conn = sqlite3.connect(db)
    conn.execute(
        'UPDATE opc_entities SET data = \'{"kind": "object", "name": "duck", "valence": 9}\''
    )
    conn.commit()
    conn.close()
    before = _file_bytes(db)
    with pytest.raises(CorruptDatabaseError, match="row 1"):
        OPC(db)
    assert _file_bytes(db) == before


def test_a_database_held_by_another_writer_is_reported_locked(tmp_path: Path) -> None:
    db = tmp_path / "busy.db"
    first = OPC(db, clock=lambda: 0.0)
    first.add(Object(name="duck", valence=0.5))
    with pytest.raises(DatabaseLockedError, match="held by another"):
        OPC(db)
    with pytest.raises(DatabaseLockedError):
        OPC(db, read_only=True)
    first.set("duck", valence=0.25)  # the holder is unaffected
    first.close()
    assert OPC(db).get("duck").valence == 0.25


def test_locked_by_a_foreign_sqlite_transaction(tmp_path: Path) -> None:
    db = tmp_path / "foreign.db"
    OPC(db, clock=lambda: 0.0).close()
    conn = sqlite3.connect(db, isolation_level=None)
    conn.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.raises(DatabaseLockedError):
            OPC(db, busy_timeout_s=0.05)
    finally:
        conn.execute("ROLLBACK")
        conn.close()


def test_read_only_opening_never_writes(tmp_path: Path) -> None:
    db = tmp_path / "ro.db"
    opc = OPC(db, clock=lambda: 0.0)
    opc.add(Object(name="duck", lifetime_s=0.1))
    opc.close()
    before = _file_bytes(db)
    ro = OPC(db, read_only=True)
    assert "duck" in ro  # lifetimes are not applied without the writer's clock
    with pytest.raises(ReadOnlyError):
        ro.set("duck", valence=0.1)
    ro.close()
    assert _file_bytes(db) == before


def test_restore_from_snapshot_checks_the_format(tmp_path: Path) -> None:
    opc = OPC(clock=lambda: 0.0)
    _fill(opc)
    snap = opc.snapshot()
    copy = OPC.from_snapshot(
        json.loads(json.dumps(snap)), path=tmp_path / "copy.db", clock=lambda: 0.0
    )
    assert copy.snapshot() == snap
    with pytest.raises(SnapshotFormatError):
        OPC.from_snapshot({"format": "something", "time_s": 0.0, "entities": [], "locks": {}})
    broken = dict(snap, entities=[dict(snap["entities"][0], valence=4.0)])
    with pytest.raises(SnapshotFormatError, match="bad entity"):
        OPC.from_snapshot(broken)


def test_a_failed_database_write_rolls_the_memory_back(tmp_path: Path) -> None:
    from pps_bt.knowledge import DatabaseError, Event

    opc = OPC(tmp_path / "fail.db", history=True, clock=lambda: 0.0)
    _fill(opc)
    events: list[Event] = []
    opc.subscribe(events.append)
    before = opc.snapshot()
    assert opc._backend is not None
    opc._backend._conn.close()  # the disk goes away under the store
    with pytest.raises(DatabaseError):
        opc.set("duck", valence=-0.9)
    with pytest.raises(DatabaseError):
        with opc.transaction():
            opc.add(Object(name="cup"))
            opc.delete("duck", source="tree")
    assert opc.snapshot() == before
    assert events == []
    assert [e.name for e in opc.ask("valence > 0")] == ["duck"]


def test_turning_history_on_later_keeps_what_was_stored(tmp_path: Path) -> None:
    clock = FakeClock()
    db = tmp_path / "late.db"
    opc = OPC(db, clock=clock)
    opc.add(Object(name="duck", valence=0.5))
    opc.close()
    clock.t = 5.0
    opc = OPC(db, history=True, clock=clock)
    opc.set("duck", valence=-0.5)
    opc.close()
    ro = OPC(db, read_only=True)
    assert ro.keeps_history
    assert [e["valence"] for e in ro.at(1.0)["entities"]] == [0.5]
    assert [e["valence"] for e in ro.at(5.0)["entities"]] == [-0.5]
    ro.close()
    with pytest.raises(HistoryDisabledError):
        OPC(tmp_path / "plain.db", history=False).at(1.0)


def test_exporting_the_history_to_a_folder_is_a_clear_error(tmp_path: Path) -> None:
    from pps_bt.knowledge import KnowledgeError

    opc = OPC(history=True, clock=lambda: 0.0)
    opc.add(Object(name="duck"))
    with pytest.raises(KnowledgeError, match="cannot be written"):
        opc.export_history(tmp_path)
