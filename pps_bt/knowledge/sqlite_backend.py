"""SQLite persistence of the OPC: entities, locks, the id counter and the history.

One database file (or ``":memory:"``) with three tables prefixed ``opc_``: ``meta``
(format, next id, history flag), ``entities`` (id, kind, name, lock owner, JSON data),
``history`` (seq, time [s], source, op, id, JSON after-image). The store keeps the
authoritative state in memory and writes each commit through in one SQLite transaction,
so the file always holds a state that some commit produced.

Opening never changes a file it refuses. Before anything writes to an existing file it
is *inspected* through a connection that cannot change it nor create files beside it
(SQLite's ``immutable`` mode on the file itself, or, when a crashed writer left a journal
or a write-ahead log beside it, a private copy of the three files in a temporary folder,
where SQLite's recovery may run): ``PRAGMA quick_check``, the schema, the format and every
entity row. A file that is not SQLite (or not a regular file), fails the check, holds
another application's tables (or none, while not empty), or a row that does not parse
raises :class:`CorruptDatabaseError` and is left byte for byte as it was, with no
``-wal``/``-shm`` file added. A file held by another writer raises
:class:`DatabaseLockedError`. Only then does a writer take the file exclusively
(``locking_mode=EXCLUSIVE``, WAL journal, ``synchronous=NORMAL``: a commit survives a crash
of the process; an OS crash may lose the last commits but never corrupts the file).

A read-only store keeps reading through its inspection connection, so it never writes
anything (it works on a read-only file or in a read-only folder). It reads the file as it
was when opened: open it once the writer has closed the file.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import stat
import tempfile
import threading
import weakref
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pps_bt.knowledge.entities import Entity, entity_from_json
from pps_bt.knowledge.errors import (
    CorruptDatabaseError,
    DatabaseError,
    DatabaseLockedError,
    KnowledgeError,
)
from pps_bt.knowledge.history import ChangeRecord
from pps_bt.knowledge.properties import MAX_INT, show
from pps_bt.knowledge.snapshot import check_owner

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
_TABLES = frozenset({"opc_meta", "opc_entities", "opc_history"})
_SIDE_FILES = ("-wal", "-journal")
"""What a writer that did not close leaves beside the database: its uncommitted or
not yet merged pages, which SQLite applies (and so writes) on the next opening."""

_OPENING = threading.RLock()
"""Opens in this process one at a time (see :data:`_READ_IN_PLACE`); re-entrant, as a
garbage-collected store may release itself while this thread opens another."""

_READ_IN_PLACE: dict[tuple[int, int], int] = {}
"""(device, inode) -> read-only stores of this process reading that file in place.

Their connections take no file locks, and closing one drops every POSIX lock this process
holds on the file, a writer's included: so no writer opens a file one of them reads."""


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


_EMPTY = StoredState([], {}, 1, False, 0)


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


def _uri(path: str, **params: str) -> str:
    """A ``file:`` URI of ``path`` (any characters, percent-encoded) with query parameters."""
    query = "&".join(f"{key}={value}" for key, value in params.items())
    return f"{Path(path).absolute().as_uri()}?{query}"


def _connect(target: str, timeout_s: float, uri: bool = True) -> sqlite3.Connection:
    return sqlite3.connect(
        target, uri=uri, timeout=timeout_s, isolation_level=None, check_same_thread=False
    )


def _size(path: str) -> int:
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


def _signature(path: str) -> tuple[Any, ...]:
    """What identifies the file's content now (the database and its side files).

    A missing file and an empty one count the same (SQLite creates an empty ``-wal``).
    A rollback journal is left out: taking the write lock may start one, and a hot one
    changes the database when SQLite applies it.
    """
    out: list[Any] = []
    for name in (path, path + "-wal"):
        try:
            info = os.stat(name)
            if info.st_size == 0:
                out.append(None)
                continue
            with open(name, "rb") as handle:
                head = handle.read(100)  # the WAL salts, the database change counter
        except FileNotFoundError:
            out.append(None)
            continue
        except OSError as exc:
            raise DatabaseError(f"{show(path)} cannot be read ({exc})") from None
        out.append((info.st_ino, info.st_size, info.st_mtime_ns, head))
    return tuple(out)


def _file_key(path: str) -> tuple[int, int] | None:
    try:
        info = os.stat(path)
    except OSError:
        return None
    return (info.st_dev, info.st_ino)


class SQLiteBackend:
    """The database file of one store (see the module docstring).

    Args:
        path: database file, or ``":memory:"``.
        read_only: open without ever writing (for inspection: ``pps-bt opc dump``).
        busy_timeout_s: how long to wait for another holder of the file [s] before
            raising :class:`DatabaseLockedError`.

    Raises:
        CorruptDatabaseError: not an OPC database, or a damaged one (left untouched).
        DatabaseLockedError: another writer holds the file.
        DatabaseError: the path cannot be used (a directory, a missing folder, a file
            that cannot be written without ``read_only``).
    """

    def __init__(
        self, path: str | Path, read_only: bool = False, busy_timeout_s: float = 0.2
    ) -> None:
        self.path = os.fspath(path)
        self.read_only = read_only
        self._history_flag = False
        self._copy: tempfile.TemporaryDirectory[str] | None = None
        self._key: tuple[int, int] | None = None
        self._state = _EMPTY
        self._release: Any = None  # closes the connection once: close() or garbage collection
        if self.path == ":memory:":
            if read_only:
                raise DatabaseError(
                    "':memory:' cannot be opened read-only; read-only opening needs an "
                    "existing OPC database file"
                )
            self._conn = _connect(":memory:", busy_timeout_s, uri=False)
            try:
                self._create_schema()
            except sqlite3.Error as exc:
                self._conn.close()
                raise self._translate(exc, "create the database") from None
            self._release = weakref.finalize(self, _release, self._conn, None, None)
            return
        self._check_path()
        with _OPENING:
            self._probe_lock(busy_timeout_s)
            if read_only:
                self._open_read_only()
            else:
                self._open_writer(busy_timeout_s)

    # -- opening -------------------------------------------------------------------------

    def _check_path(self) -> None:
        """Refuse, by looking only, what cannot be an OPC database file."""
        path = self.path
        try:
            info = os.stat(path)
        except FileNotFoundError:
            if self.read_only:
                raise DatabaseError(
                    f"{show(path)} does not exist; read-only opening needs an existing "
                    "OPC database"
                ) from None
            folder = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(folder):
                raise DatabaseError(
                    f"{show(path)} cannot be created: the folder {show(folder)} does not "
                    "exist; create it first"
                ) from None
            return
        except OSError as exc:
            raise DatabaseError(f"{show(path)} cannot be opened ({exc})") from None
        if stat.S_ISDIR(info.st_mode):
            raise DatabaseError(
                f"{show(path)} is a directory; give the path of a database file "
                f"(e.g. {show(os.path.join(path, 'opc.db'))})"
            )
        if not stat.S_ISREG(info.st_mode):
            raise DatabaseError(
                f"{show(path)} is not a regular file (a device, a pipe, ...); give the path "
                "of a database file"
            )
        if info.st_size == 0:
            if self.read_only:
                raise CorruptDatabaseError(
                    f"{show(path)} is an empty file, not an OPC database; it was left untouched"
                )
            return
        try:
            with open(path, "rb") as handle:
                header = handle.read(len(_SQLITE_HEADER))
        except OSError as exc:
            raise DatabaseError(f"{show(path)} cannot be read ({exc})") from None
        if header != _SQLITE_HEADER:
            raise CorruptDatabaseError(
                f"{show(path)} is not an SQLite database (it starts with {header[:8]!r}); "
                "it was left untouched: pass the path of an OPC database or a new file"
            )

    def _probe_lock(self, busy_timeout_s: float) -> None:
        """Raise DatabaseLockedError if a writer holds the file (this reads and writes nothing).

        An exclusive read-only connection needs the lock a writer holds; where nobody holds
        it, it fails to read (it may not build the WAL index) or reads the header.
        """
        if _size(self.path) == 0:
            return
        try:
            conn = _connect(_uri(self.path, mode="ro"), busy_timeout_s)
        except sqlite3.Error:
            return  # cannot even be opened: the inspection says why
        try:
            conn.execute("PRAGMA locking_mode=EXCLUSIVE")
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
        except sqlite3.Error as exc:
            if _is_locked(exc):
                raise self._translate(exc, "open") from None
        except ValueError:
            pass  # damaged text: the inspection says so
        finally:
            conn.close()

    def _open_view(self) -> sqlite3.Connection:
        """A connection that reads the file's committed state without ever changing it.

        Where a journal or write-ahead log lies beside the file, SQLite would apply it
        (writing) on the first read: the three files are copied to a private folder
        (:attr:`_copy`, removed on :meth:`close`) and the copy is read instead.
        """
        sides = [suffix for suffix in _SIDE_FILES if _size(self.path + suffix) > 0]
        if not sides:
            return _connect(_uri(self.path, mode="ro", immutable="1"), 0.0)
        self._copy = tempfile.TemporaryDirectory(prefix="pps-bt-opc-")
        copy = os.path.join(self._copy.name, "opc.db")
        try:
            if os.path.exists(self.path):
                shutil.copyfile(self.path, copy)
            for suffix in sides:
                shutil.copyfile(self.path + suffix, copy + suffix)
        except OSError as exc:
            self._drop_copy()
            raise DatabaseError(
                f"{show(self.path)} has a journal beside it (a writer did not close it) and "
                f"could not be copied to be inspected ({exc}); free space in the "
                "temporary folder or open it writable"
            ) from None
        return _connect(copy, 0.0, uri=False)

    def _drop_copy(self) -> None:
        if self._copy is not None:
            self._copy.cleanup()
            self._copy = None

    def _inspect(self) -> StoredState | None:
        """The stored state, read through :meth:`_open_view`; ``None`` for a new file."""
        if _size(self.path) == 0 and not any(_size(self.path + s) for s in _SIDE_FILES):
            return None  # missing or empty: a new database
        conn = self._open_view()
        try:
            return self._read_state(conn)
        finally:
            conn.close()
            self._drop_copy()

    def _open_read_only(self) -> None:
        conn = self._open_view()
        try:
            state = self._read_state(conn)
            if state is None:
                raise CorruptDatabaseError(
                    f"{show(self.path)} is an empty database, not an OPC one; it was left "
                    "untouched"
                )
        except BaseException:
            conn.close()
            self._drop_copy()
            raise
        self._conn = conn
        self._state = state
        self._history_flag = state.history
        if self._copy is None:
            self._key = _file_key(self.path)
            if self._key is not None:
                _READ_IN_PLACE[self._key] = _READ_IN_PLACE.get(self._key, 0) + 1
        self._release = weakref.finalize(self, _release, conn, self._key, self._copy)

    def _open_writer(self, busy_timeout_s: float) -> None:
        """Inspect, then take the file exclusively; inspect again if it changed meanwhile."""
        key = _file_key(self.path)
        if key is not None and key in _READ_IN_PLACE:
            raise DatabaseLockedError(
                f"{show(self.path)} is open read-only in this process (an "
                "OPC(..., read_only=True) not closed yet); close it before opening the file "
                "for writing"
            )
        for _ in range(2):
            before = _signature(self.path)
            state = self._inspect()
            try:
                conn = _connect(_uri(self.path, mode="rwc"), busy_timeout_s)
            except sqlite3.Error as exc:
                raise self._translate(exc, "open") from None
            try:
                conn.execute("PRAGMA locking_mode=EXCLUSIVE")
                conn.execute("BEGIN IMMEDIATE")  # the write lock: a second writer fails here
                if _signature(self.path) != before:  # written between inspection and lock
                    _rollback_quietly(conn)
                    conn.close()
                    continue
                self._conn = conn
                if state is None:
                    self._create_schema()
                conn.execute("COMMIT")
                mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()
                if mode is None or str(mode[0]).lower() != "wal":
                    raise DatabaseError(
                        f"{show(self.path)} cannot use a write-ahead log (journal mode "
                        f"{mode}); put the database on a local file system"
                    )
                conn.execute("PRAGMA synchronous=NORMAL")
            except sqlite3.Error as exc:
                _rollback_quietly(conn)
                conn.close()
                raise self._translate(exc, "open") from None
            except BaseException:
                _rollback_quietly(conn)
                conn.close()
                raise
            self._state = _EMPTY if state is None else state
            self._history_flag = self._state.history
            self._release = weakref.finalize(self, _release, conn, None, None)
            return
        raise DatabaseLockedError(
            f"{show(self.path)} kept changing while it was being opened (another writer?); "
            "close the other writer and try again"
        )

    def _create_schema(self) -> None:
        """The OPC tables in a new database (inside the caller's transaction, if any)."""
        conn = self._conn
        for statement in _SCHEMA:
            conn.execute(statement)
        conn.executemany(
            "INSERT INTO opc_meta VALUES (?, ?)",
            [("format", DB_FORMAT), ("next_id", "1"), ("history", "0")],
        )

    def _refuse(self, reason: str) -> CorruptDatabaseError:
        return CorruptDatabaseError(
            f"{show(self.path)} {reason}; it was left untouched: restore it from a copy, "
            "or move it aside and start a new database"
        )

    def _read_state(self, conn: sqlite3.Connection) -> StoredState | None:
        """Check and read everything stored (``None``: a new, empty database).

        Raises:
            CorruptDatabaseError: the file fails a check (named in the message).
        """
        try:
            check = conn.execute("PRAGMA quick_check").fetchone()
            if check is None or check[0] != "ok":
                raise self._refuse(f"fails SQLite's integrity check ({show(check)})")
            pages = conn.execute("PRAGMA page_count").fetchone()[0]
            tables = {
                row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
            if not tables:
                if pages == 0:
                    return None
                raise self._refuse(
                    "is an SQLite database with no tables, not an OPC one (another "
                    "application's?)"
                )
            if not _TABLES <= tables:
                raise self._refuse(
                    f"is an SQLite database of something else (tables {show(sorted(tables))})"
                )
            meta = dict(conn.execute("SELECT key, value FROM opc_meta"))
            rows = conn.execute(
                "SELECT id, kind, name, lock_owner, data FROM opc_entities ORDER BY id"
            ).fetchall()
            last_seq = conn.execute("SELECT COALESCE(MAX(seq), 0) FROM opc_history").fetchone()[0]
        except (sqlite3.Error, UnicodeDecodeError) as exc:  # text that is not UTF-8: damaged
            if isinstance(exc, sqlite3.Error) and _is_locked(exc):
                raise self._translate(exc, "open") from None
            raise self._refuse(f"cannot be read as an OPC database ({exc})") from None
        if meta.get("format") != DB_FORMAT:
            raise CorruptDatabaseError(
                f"{show(self.path)} has OPC format {show(meta.get('format'))}, not "
                f"{DB_FORMAT!r}; open it with the pps-bt version that wrote it"
            )
        next_id, history = meta.get("next_id"), meta.get("history")
        if (
            not isinstance(next_id, str)
            or not next_id.isascii()
            or not next_id.isdigit()
            or len(next_id) > 16
            or history not in ("0", "1")
            or not isinstance(last_seq, int)
        ):
            raise self._refuse(f"has a damaged opc_meta table ({show(meta)})")
        entities: list[Entity] = []
        locks: dict[int, str] = {}
        names: dict[str, int] = {}
        for entity_id, kind, name, owner, data in rows:
            try:
                entity = entity_from_json(json.loads(data))
                if owner is not None:
                    owner = check_owner(owner)
            except (ValueError, TypeError, RecursionError, KnowledgeError) as exc:
                raise self._refuse(
                    f"has an entity row {entity_id} that does not parse ({exc})"
                ) from None
            if (
                entity.id != entity_id
                or entity.kind != kind
                or entity.name != name
                or entity.stamp is None
            ):
                raise self._refuse(
                    f"has an entity row {entity_id} whose columns (kind {show(kind)}, name "
                    f"{show(name)}) disagree with its data (id {entity.id}, kind "
                    f"{entity.kind!r}, name {show(entity.name)}, stamp {entity.stamp})"
                )
            if names.setdefault(entity.name, entity_id) != entity_id:
                raise self._refuse(
                    f"has entity rows {names[entity.name]} and {entity_id} with the same "
                    f"name {show(entity.name)}"
                )
            entities.append(entity)
            if owner is not None:
                locks[entity_id] = owner
        top = (entities[-1].id or 0) if entities else 0
        if not top < int(next_id) <= MAX_INT + 1:
            raise self._refuse(
                f"gives the next id {next_id}, not above the stored ids (up to {top})"
            )
        return StoredState(entities, locks, int(next_id), history == "1", last_seq)

    def _translate(self, exc: sqlite3.Error, doing: str) -> DatabaseError:
        path = show(self.path)
        if _is_locked(exc):
            return DatabaseLockedError(
                f"{path} is held by another process or OPC ({exc}) while trying to {doing}; "
                "close the other holder, wait for it to finish, or work on a copy of the file"
            )
        if "readonly" in str(exc).lower() or "read-only" in str(exc).lower():
            return DatabaseError(
                f"{path} cannot be written ({exc}) while trying to {doing}: the file or its "
                "folder is read-only; open it with read_only=True to inspect it"
            )
        if isinstance(exc, sqlite3.DatabaseError) and not isinstance(exc, sqlite3.OperationalError):
            return CorruptDatabaseError(
                f"{path} is damaged ({exc}) while trying to {doing}; restore it from a "
                "copy or move it aside and start a new database"
            )
        return DatabaseError(f"SQLite failed on {path} while trying to {doing}: {exc}")

    def load(self) -> StoredState:
        """Everything stored, as read and checked when the file was opened."""
        return self._state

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
        except BaseException as exc:  # whatever fails, no transaction is left open
            _rollback_quietly(conn)
            if isinstance(exc, ValueError | TypeError | OverflowError):  # a value SQLite refused
                raise DatabaseError(
                    f"SQLite refused a value of the commit on {show(self.path)} ({exc}); "
                    "nothing was written"
                ) from None
            raise
        self._history_flag = history

    def records(self, until_s: float | None = None) -> list[ChangeRecord]:
        """History records in commit order (those at or before ``until_s`` [s] if given)."""
        sql = "SELECT seq, time_s, source, op, id, data FROM opc_history"
        args: tuple[Any, ...] = ()
        if until_s is not None:
            sql += " WHERE time_s <= ?"
            args = (until_s,)
        rows = self._history_rows(sql + " ORDER BY seq", args)
        return [self._record(row) for row in rows]

    def state_at(self, time_s: float) -> dict[int, Mapping[str, Any]]:
        """``id -> entity JSON`` at ``time_s`` [s]: latest record per id at or before it."""
        sql = (
            "SELECT h.seq, h.time_s, h.source, h.op, h.id, h.data FROM opc_history h JOIN "
            "(SELECT id, MAX(seq) AS seq FROM opc_history WHERE time_s <= ? GROUP BY id) last "
            "ON h.seq = last.seq ORDER BY h.id"
        )
        rows = self._history_rows(sql, (time_s,))
        out = {}
        for row in rows:
            record = self._record(row)
            if record.entity is not None:
                out[record.id] = record.entity
        return out

    def _history_rows(self, sql: str, args: tuple[Any, ...]) -> list[Any]:
        try:
            return self._conn.execute(sql, args).fetchall()
        except sqlite3.Error as exc:
            raise self._translate(exc, "read the history") from None
        except UnicodeDecodeError as exc:
            raise CorruptDatabaseError(
                f"{show(self.path)}: the history holds text that is not UTF-8 ({exc}); "
                "restore the file from a copy"
            ) from None

    def _record(self, row: tuple[Any, ...]) -> ChangeRecord:
        seq, time_s, source, op, entity_id, data = row
        try:
            entity = None if data is None else json.loads(data)
        except (ValueError, TypeError, RecursionError):
            raise CorruptDatabaseError(
                f"{self.path!r}: history record {seq} does not parse; restore the file from a copy"
            ) from None
        return ChangeRecord(seq, time_s, source, op, entity_id, entity)

    def close(self) -> None:
        """Close the connection (releasing the file lock) and any private copy."""
        if self._release is not None:
            self._release()


def _release(
    conn: sqlite3.Connection,
    key: tuple[int, int] | None,
    copy: tempfile.TemporaryDirectory[str] | None,
) -> None:
    """Close a backend's connection, forget its in-place reading, remove its private copy."""
    conn.close()
    if key is not None:
        with _OPENING:
            count = _READ_IN_PLACE.pop(key, 0) - 1
            if count > 0:
                _READ_IN_PLACE[key] = count
    if copy is not None:
        copy.cleanup()
