"""Database files as a careless or hostile user hands them over: a refused file is left
byte for byte as it was, with nothing added beside it; a read-only open writes nothing."""

from __future__ import annotations

import argparse
import gc
import json
import os
import sqlite3
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from pps_bt.knowledge import (
    OPC,
    CorruptDatabaseError,
    DatabaseError,
    DatabaseLockedError,
    KnowledgeError,
    Object,
    Relation,
)
from pps_bt.knowledge.cli import register


def _files(folder: Path) -> dict[str, bytes]:
    """Every file of ``folder`` and its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _opc_file(path: Path) -> None:
    opc = OPC(path, history=True, clock=lambda: 1.0)
    opc.add(Object(name="duck", valence=0.5, properties={"tags": ["toy"]}))
    opc.add(Object(name="cup"))
    opc.add(Relation(subject="duck", verb="on", object="cup"))
    opc.lock("cup", "tree")
    opc.close()


def _edit(path: Path, *statements: str, rollback_journal: bool = False) -> None:
    """Run SQL on a closed OPC file, as another program would."""
    conn = sqlite3.connect(path, isolation_level=None)
    if rollback_journal:
        conn.execute("PRAGMA journal_mode=DELETE")  # a file as SQLite makes it by default
    for statement in statements:
        conn.execute(statement)
    conn.close()


def _crash_after(path: Path, statement: str) -> None:
    """A writer that commits ``statement`` and dies: the commit stays in a hot WAL."""
    script = (
        "import os, sqlite3, sys\n"
        "conn = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
        "conn.execute('PRAGMA locking_mode=EXCLUSIVE')\n"
        "conn.execute(sys.argv[2])\n"
        "os._exit(0)\n"
    )
    subprocess.run([sys.executable, "-c", script, str(path), statement], check=True, timeout=60)
    assert (path.parent / (path.name + "-wal")).stat().st_size > 0


def _text_file(path: Path) -> None:
    path.write_bytes(b"these are my notes, not a database\n" * 100)


def _foreign_tables(path: Path) -> None:
    _edit(path, "CREATE TABLE customers (id INTEGER)", "INSERT INTO customers VALUES (1)")


def _foreign_no_tables(path: Path) -> None:
    _edit(path, "PRAGMA user_version = 7")  # an SQLite file of someone else's, no table yet


def _bad_row(path: Path) -> None:
    _opc_file(path)
    _edit(
        path,
        "UPDATE opc_entities SET data = '{\"kind\": \"object\", \"name\": \"duck\", "
        "\"valence\": 9}' WHERE id = 1",
        rollback_journal=True,  # opening used to switch this file to WAL before reading rows
    )


def _deep_row(path: Path) -> None:
    _opc_file(path)
    deep = "[" * 5000 + "]" * 5000
    _edit(
        path,
        "UPDATE opc_entities SET data = replace(data, '[\"toy\"]', '" + deep + "') WHERE id = 1",
    )


def _bad_row_in_hot_wal(path: Path) -> None:
    _opc_file(path)
    _crash_after(path, "UPDATE opc_entities SET data = 'not json' WHERE id = 2")


def _same_names(path: Path) -> None:
    _opc_file(path)
    _edit(path, "UPDATE opc_entities SET name = 'duck', data = replace(data, '\"cup\"', "
          "'\"duck\"') WHERE id = 2")


def _reused_ids(path: Path) -> None:
    _opc_file(path)
    _edit(path, "UPDATE opc_meta SET value = '2' WHERE key = 'next_id'")


def _bad_owner(path: Path) -> None:
    _opc_file(path)
    _edit(path, "UPDATE opc_entities SET lock_owner = '' WHERE id = 2")


def _damaged_pages(path: Path) -> None:
    opc = OPC(path, clock=lambda: 0.0)
    for i in range(300):
        opc.add(Object(name=f"o{i}", properties={"note": "x" * 200}))
    opc.close()
    data = bytearray(path.read_bytes())
    for offset in range(4096 + 100, len(data) - 4096, 997):  # keep the header
        data[offset : offset + 40] = b"\xff" * 40
    path.write_bytes(bytes(data))


def _schema_not_utf8(path: Path) -> None:
    _opc_file(path)
    data = bytearray(path.read_bytes())
    at = data.index(b"opc_meta")  # its name in the schema table, which quick_check prints
    data[at + 1] = 0x80
    path.write_bytes(bytes(data))


REFUSED: dict[str, Callable[[Path], None]] = {
    "text file": _text_file,
    "another application's tables": _foreign_tables,
    "an SQLite file with no tables": _foreign_no_tables,
    "damaged pages": _damaged_pages,
    "schema text that is not UTF-8": _schema_not_utf8,
    "a bad row, rollback journal": _bad_row,
    "a row nested 5000 deep": _deep_row,
    "a bad row in a hot WAL": _bad_row_in_hot_wal,
    "two rows with one name": _same_names,
    "a next id that reuses ids": _reused_ids,
    "an empty lock owner": _bad_owner,
}


@pytest.mark.parametrize("read_only", [False, True], ids=["writable", "read-only"])
@pytest.mark.parametrize("make", list(REFUSED.values()), ids=list(REFUSED))
def test_a_refused_file_is_left_byte_for_byte_with_nothing_beside_it(
    tmp_path: Path, make: Callable[[Path], None], read_only: bool
) -> None:
    path = tmp_path / "opc.db"
    make(path)
    before = _files(tmp_path)
    with pytest.raises(CorruptDatabaseError) as info:
        OPC(path, read_only=read_only)
    assert "opc.db" in str(info.value)
    assert _files(tmp_path) == before  # same files, same bytes: no -wal, no -shm, no merge


def test_a_hot_wal_is_read_without_being_merged_and_kept_by_a_writer(tmp_path: Path) -> None:
    path = tmp_path / "hot.db"
    _opc_file(path)
    _crash_after(path, "UPDATE opc_entities SET lock_owner = NULL WHERE id = 2")
    before = _files(tmp_path)
    with OPC(path, read_only=True) as reader:  # reads the committed WAL from a private copy
        assert reader.locked_by("cup") is None
        assert [e.name for e in reader.ask("relation(?, on, cup)")] == ["duck on cup"]
    assert _files(tmp_path) == before
    with OPC(path, clock=lambda: 2.0) as writer:  # a valid WAL: the writer takes it over
        assert writer.locked_by("cup") is None
        writer.set("duck", valence=-0.5)
    with OPC(path, read_only=True) as reader:
        assert reader.get("duck").valence == -0.5 and reader.locked_by("cup") is None


def test_a_read_only_open_writes_nothing_even_in_a_read_only_folder(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    path = folder / "opc.db"
    _opc_file(path)
    path.chmod(0o444)
    folder.chmod(0o555)
    try:
        before = _files(folder)
        stamp = path.stat().st_mtime_ns
        with OPC(path, read_only=True) as reader:
            assert len(reader) == 3 and reader.keeps_history
            assert len(reader.history()) == 3
        for argv in (["dump", str(path)], ["ask", str(path), "kind == object"],
                     ["at", str(path), "--time", "1"], ["history", str(path)]):
            assert _cli(argv) == 0, argv
        assert _files(folder) == before and path.stat().st_mtime_ns == stamp
    finally:
        folder.chmod(0o755)
        path.chmod(0o644)


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="pps-bt")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["opc", *argv])
    try:
        return int(args.func(args))
    except KnowledgeError:
        return 1


def test_paths_that_are_no_database_file_are_refused_clearly(tmp_path: Path) -> None:
    with pytest.raises(DatabaseError, match="is a directory"):
        OPC(tmp_path)
    with pytest.raises(DatabaseError, match="is a directory"):
        OPC(tmp_path, read_only=True)
    pipe = tmp_path / "pipe.db"
    os.mkfifo(pipe)
    with pytest.raises(DatabaseError, match="not a regular file"):
        OPC(pipe)
    assert stat.S_ISFIFO(pipe.stat().st_mode)
    with pytest.raises(DatabaseError, match="does not exist"):
        OPC(tmp_path / "missing" / "opc.db")
    with pytest.raises(DatabaseError, match="does not exist"):
        OPC(tmp_path / "missing.db", read_only=True)
    empty = tmp_path / "empty.db"
    empty.touch()
    with pytest.raises(CorruptDatabaseError, match="empty"):
        OPC(empty, read_only=True)
    assert empty.read_bytes() == b""
    with pytest.raises(KnowledgeError, match="not a file path"):
        OPC(3)  # type: ignore[arg-type]
    assert _cli(["dump", str(tmp_path)]) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.db", "pipe.db"]


def test_a_name_with_a_non_utf8_byte_is_a_usable_path(tmp_path: Path) -> None:
    path = Path(os.fsdecode(os.fsencode(str(tmp_path)) + b"/run\xff.db"))  # a lone surrogate
    with OPC(path, clock=lambda: 0.0) as opc:
        opc.add(Object(name="duck"))
    with OPC(path, read_only=True) as reader:
        assert [e.name for e in reader.all()] == ["duck"]


def test_no_writer_opens_a_file_this_process_reads_in_place(tmp_path: Path) -> None:
    path = tmp_path / "opc.db"
    _opc_file(path)
    reader = OPC(path, read_only=True)
    with pytest.raises(DatabaseLockedError, match="read-only in this process"):
        OPC(path)
    reader.close()
    writer = OPC(path, clock=lambda: 2.0)
    with pytest.raises(DatabaseLockedError):
        OPC(path, read_only=True)
    writer.close()
    forgotten = OPC(path, read_only=True)
    del forgotten  # never closed: garbage collection releases it
    gc.collect()
    OPC(path, clock=lambda: 2.0).close()


class _FailingConnection:
    """An SQLite connection whose history insert fails with a non-SQLite error."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def __getattr__(self, name: str) -> object:
        return getattr(self.conn, name)

    def executemany(self, sql: str, rows: object) -> object:
        if "opc_history" in sql:
            raise UnicodeEncodeError("utf-8", "\udcff", 0, 1, "surrogates not allowed")
        return self.conn.executemany(sql, rows)  # type: ignore[arg-type]


def test_a_write_that_fails_inside_sqlite_leaves_no_transaction_open(tmp_path: Path) -> None:
    path = tmp_path / "opc.db"
    _opc_file(path)
    opc = OPC(path, history=True, clock=lambda: 3.0)
    before = opc.snapshot()
    backend = opc._backend
    assert backend is not None
    real = backend._conn
    backend._conn = _FailingConnection(real)  # type: ignore[assignment]
    with pytest.raises(DatabaseError, match="nothing was written"):
        opc.set("duck", valence=-1.0)
    assert not real.in_transaction
    assert opc.snapshot() == before
    backend._conn = real
    opc.set("duck", valence=-0.25)  # the next valid write goes through
    after = opc.snapshot()
    opc.close()
    with OPC(path, history=True, clock=lambda: 3.0) as again:
        assert again.snapshot() == after
        assert [r.op for r in again.history()][-1] == "changed"
        assert json.loads(json.dumps(again.history()[-1].to_json()))["entity"]["valence"] == -0.25
