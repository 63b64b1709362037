"""SQLite persistence of the OPC: entities, locks, the id counter and the history.

One database file (or ``":memory:"``) with four tables prefixed ``opc_``: ``meta``
(format, next id, history flag), ``entities`` (id, kind, name, lock owner, JSON data),
``history`` (seq, time [s], source, op, id, JSON after-image). The store keeps the
authoritative state in memory and writes each commit through in one SQLite transaction,
so the file always holds a state that some commit produced.

Opening is careful not to damage what is there: a file that is not SQLite, that fails
``PRAGMA quick_check``, that holds another application's tables or a row that does not
parse raises :class:`CorruptDatabaseError` *without writing anything*; a file held by
another writer raises :class:`DatabaseLockedError`. A writer takes the file exclusively
(``locking_mode=EXCLUSIVE``, WAL journal, ``synchronous=NORMAL``: a commit survives a
crash of the process; an OS crash may lose the last commits but never corrupts the file).
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pps_bt.knowledge.entities import Entity, entity_from_json
from pps_bt.knowledge.errors import (
    CorruptDatabaseError,
    DatabaseError,
    DatabaseLockedError,
    EntityValidationError,
)
from pps_bt.knowledge.history import ChangeRecord

__all__ = ["SQLiteBackend", "DB_FORMAT", "StoredState", "dumps_entity"]

DB_FORMAT = "pps-bt-opc/1"
_SQLITE_HEADER = b"SQLite format 3\x00"
_SCHEMA = (
    "CREATE TABLE opc_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    "CREATE TABLE opc_entities (id INTEGER PRIMARY KEY, kind TEXT NOT NULL, name TEXT NOT NULL, "
    "lock_owner TEXT, data TEXT NOT NULL)",
    "CREATE TABLE opc_history (seq INTEGER PRIMARY KEY, time_s REAL NOT NULL, "
    "source TEXT NOT NULL, "
    "op TEXT NOT NULL, id INTEGER NOT NULL, data TEXT)",
    "CREATE INDEX opc_history_time ON opc_history (time_s)",
)


class StoredState:
    """What :meth:`SQLiteBackend.load` returns: entities, locks, next id, history flag."""

    def __init__(
        self,
        entities: list[Entity],
        locks: dict[int, str],
        next_id: int,
        history: bool,
        last_seq: int,
    ) -> None:
        self.entities = entities
        self.locks = locks
        self.next_id = next_id
        self.history = history
        self.last_seq = last_seq


def dumps_entity(entity: Entity) -> str:
    """The compact JSON text of an entity, as the database stores it."""
    return json.dumps(entity.to_json(), separators=(",", ":"), allow_nan=False)


def _rollback_quietly(conn: sqlite3.Connection) -> None:
    """Undo an open SQLite transaction if the connection still allows it."""
    try:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
    except sqlite3.Error:
        pass  # a closed or broken connection has nothing left to undo


def _is_locked(exc: sqlite3.Error) -> bool:
    text = str(exc).lower()
    return "locked" in text or "busy" in text


class SQLiteBackend:
    """The database file of one store (see the module docstring).

    Args:
        path: database file, or ``":memory:"``.
        read_only: open without ever writing (for inspection: ``pps-bt opc dump``).
        busy_timeout_s: how long to wait for another holder of the file [s] before
            raising :class:`DatabaseLockedError`.
    """

    def __init__(
        self, path: str | Path, read_only: bool = False, busy_timeout_s: float = 0.2
    ) -> None:
        self.path = str(path)
        self.read_only = read_only
        self._history_flag = False
        memory = self.path == ":memory:"
        if not memory:
            self._check_header()
        try:
            if read_only:
                if memory or not os.path.exists(self.path):
                    raise DatabaseError(
                        f"{self.path!r} does not exist; read-only opening needs an existing "
                        "OPC database"
                    )
                uri = Path(self.path).resolve().as_uri() + "?mode=ro"
                self._conn = sqlite3.connect(
                    uri,
                    uri=True,
                    timeout=busy_timeout_s,
                    isolation_level=None,
                    check_same_thread=False,
                )
            else:
                self._conn = sqlite3.connect(
                    self.path, timeout=busy_timeout_s, isolation_level=None, check_same_thread=False
                )
        except sqlite3.Error as exc:
            raise self._translate(exc, "open") from None
        try:
            self._prepare()
        except BaseException:
            self._conn.close()
            raise

    def _check_header(self) -> None:
        try:
            size = os.path.getsize(self.path)
        except OSError:
            return  # a new file
        if size == 0:
            return
        with open(self.path, "rb") as handle:
            header = handle.read(len(_SQLITE_HEADER))
        if header != _SQLITE_HEADER:
            raise CorruptDatabaseError(
                f"{self.path!r} is not an SQLite database (it starts with {header[:8]!r}); "
                "it was left untouched: pass the path of an OPC database or a new file"
            )

    def _translate(self, exc: sqlite3.Error, doing: str) -> DatabaseError:
        if _is_locked(exc):
            return DatabaseLockedError(
                f"{self.path!r} is held by another process or OPC ({exc}) while trying to {doing}; "
                "close the other holder, wait for it to finish, or work on a copy of the file"
            )
        if isinstance(exc, sqlite3.DatabaseError) and not isinstance(exc, sqlite3.OperationalError):
            return CorruptDatabaseError(
                f"{self.path!r} is damaged ({exc}) while trying to {doing}; restore it from a "
                "copy or move it aside and start a new database"
            )
        return DatabaseError(f"SQLite failed on {self.path!r} while trying to {doing}: {exc}")

    def _prepare(self) -> None:
        conn = self._conn
        try:
            if not self.read_only:
                conn.execute("PRAGMA locking_mode=EXCLUSIVE")
            check = conn.execute("PRAGMA quick_check").fetchone()
            if check is None or check[0] != "ok":
                raise CorruptDatabaseError(
                    f"{self.path!r} fails SQLite's integrity check ({check}); it was left "
                    "untouched: restore it from a copy or move it aside"
                )
            tables = {
                row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
            if not tables:
                if self.read_only:
                    raise CorruptDatabaseError(
                        f"{self.path!r} is an empty database, not an OPC one"
                    )
                conn.execute("BEGIN IMMEDIATE")
                for statement in _SCHEMA:
                    conn.execute(statement)
                conn.executemany(
                    "INSERT INTO opc_meta VALUES (?, ?)",
                    [("format", DB_FORMAT), ("next_id", "1"), ("history", "0")],
                )
                conn.execute("COMMIT")
            elif not {"opc_meta", "opc_entities", "opc_history"} <= tables:
                raise CorruptDatabaseError(
                    f"{self.path!r} is an SQLite database of something else "
                    f"(tables {sorted(tables)}); "
                    "it was left untouched: give the OPC a file of its own"
                )
            meta = dict(conn.execute("SELECT key, value FROM opc_meta"))
            if meta.get("format") != DB_FORMAT:
                raise CorruptDatabaseError(
                    f"{self.path!r} has OPC format {meta.get('format')!r}, not {DB_FORMAT!r}; "
                    "open it with the pps-bt version that wrote it"
                )
            if not self.read_only:
                conn.execute("PRAGMA journal_mode=WAL")
                conn.execute("PRAGMA synchronous=NORMAL")
                # take the write lock now, so a second writer fails here rather than later
                conn.execute("BEGIN IMMEDIATE")
                conn.execute("COMMIT")
        except sqlite3.Error as exc:
            _rollback_quietly(conn)
            raise self._translate(exc, "open") from None

    def load(self) -> StoredState:
        """Read and validate everything stored.

        Raises:
            CorruptDatabaseError: a row does not parse or fails validation (named by id).
        """
        try:
            meta = dict(self._conn.execute("SELECT key, value FROM opc_meta"))
            rows = self._conn.execute(
                "SELECT id, kind, lock_owner, data FROM opc_entities ORDER BY id"
            ).fetchall()
            last_seq = self._conn.execute(
                "SELECT COALESCE(MAX(seq), 0) FROM opc_history"
            ).fetchone()[0]
        except sqlite3.Error as exc:
            raise self._translate(exc, "read") from None
        entities: list[Entity] = []
        locks: dict[int, str] = {}
        for entity_id, kind, owner, data in rows:
            try:
                entity = entity_from_json(json.loads(data))
            except (ValueError, TypeError, EntityValidationError) as exc:
                raise CorruptDatabaseError(
                    f"{self.path!r}: entity row {entity_id} does not parse ({exc}); restore the "
                    "file from a copy or delete that row"
                ) from None
            if entity.id != entity_id or entity.kind != kind:
                raise CorruptDatabaseError(
                    f"{self.path!r}: entity row {entity_id} holds id {entity.id} / "
                    f"kind {entity.kind!r}; "
                    "restore the file from a copy"
                )
            entities.append(entity)
            if owner is not None:
                locks[entity_id] = owner
        try:
            next_id = int(meta["next_id"])
            history = meta["history"] == "1"
        except (KeyError, ValueError):
            raise CorruptDatabaseError(f"{self.path!r}: opc_meta is damaged ({meta})") from None
        self._history_flag = history
        return StoredState(entities, locks, next_id, history, int(last_seq))

    def write(
        self,
        upserts: Sequence[tuple[Entity, str | None, str]],
        deletes: Iterable[int],
        next_id: int | None,
        records: Sequence[tuple[int, float, str, str, int, str | None]],
        history: bool,
    ) -> None:
        """Apply one commit in one SQLite transaction (all of it or nothing).

        Args:
            upserts: ``(entity, lock owner, its JSON text)`` to insert or replace.
            deletes: ids to delete.
            next_id: the id the store gives next, ``None`` if unchanged.
            records: history rows ``(seq, time_s, source, op, id, entity JSON text or
                None)`` of the commit (empty unless history is on).
            history: the history flag to store.
        """
        conn = self._conn
        try:
            rows = [(e.id, e.kind, e.name, owner, data) for e, owner, data in upserts]
            conn.execute("BEGIN")
            if deletes:
                conn.executemany("DELETE FROM opc_entities WHERE id = ?", [(i,) for i in deletes])
            if rows:
                conn.executemany("INSERT OR REPLACE INTO opc_entities VALUES (?, ?, ?, ?, ?)", rows)
            if next_id is not None:
                conn.execute("UPDATE opc_meta SET value = ? WHERE key = 'next_id'", (str(next_id),))
            if history != self._history_flag:
                conn.execute(
                    "UPDATE opc_meta SET value = ? WHERE key = 'history'",
                    ("1" if history else "0",),
                )
            if records:
                conn.executemany("INSERT INTO opc_history VALUES (?, ?, ?, ?, ?, ?)", records)
            conn.execute("COMMIT")
        except sqlite3.Error as exc:
            _rollback_quietly(conn)
            raise self._translate(exc, "write") from None
        self._history_flag = history

    def records(self, until_s: float | None = None) -> list[ChangeRecord]:
        """History records in commit order (those at or before ``until_s`` [s] if given)."""
        sql = "SELECT seq, time_s, source, op, id, data FROM opc_history"
        args: tuple[Any, ...] = ()
        if until_s is not None:
            sql += " WHERE time_s <= ?"
            args = (until_s,)
        try:
            rows = self._conn.execute(sql + " ORDER BY seq", args).fetchall()
        except sqlite3.Error as exc:
            raise self._translate(exc, "read the history") from None
        return [self._record(row) for row in rows]

    def state_at(self, time_s: float) -> dict[int, Mapping[str, Any]]:
        """``id -> entity JSON`` at ``time_s`` [s]: latest record per id at or before it."""
        sql = (
            "SELECT h.seq, h.time_s, h.source, h.op, h.id, h.data FROM opc_history h JOIN "
            "(SELECT id, MAX(seq) AS seq FROM opc_history WHERE time_s <= ? GROUP BY id) last "
            "ON h.seq = last.seq ORDER BY h.id"
        )
        try:
            rows = self._conn.execute(sql, (time_s,)).fetchall()
        except sqlite3.Error as exc:
            raise self._translate(exc, "read the history") from None
        out = {}
        for row in rows:
            record = self._record(row)
            if record.entity is not None:
                out[record.id] = record.entity
        return out

    def _record(self, row: tuple[Any, ...]) -> ChangeRecord:
        seq, time_s, source, op, entity_id, data = row
        try:
            entity = None if data is None else json.loads(data)
        except ValueError:
            raise CorruptDatabaseError(
                f"{self.path!r}: history record {seq} does not parse; restore the file from a copy"
            ) from None
        return ChangeRecord(seq, time_s, source, op, entity_id, entity)

    def close(self) -> None:
        """Close the connection (releasing the file lock)."""
        self._conn.close()
