"""Reading a bag whose writer was killed: no ``metadata.yaml``, no MCAP summary or footer.

An MCAP file is a sequence of ``(opcode u8, length u64, content)`` records; the recorder
writes whole chunks (schemas, channels, messages) at every flush, so a killed file holds
every flushed chunk and maybe a torn last record. :func:`salvage_mcap` walks the records
from the start and stops at the first one that does not fit in the file. A killed SQLite
bag (:func:`salvage_sqlite3`) is read from a private copy, where SQLite rolls back the
unfinished transaction (the file itself is never changed).
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pps_bt.bags.errors import BagFormatError

__all__ = ["RawConnection", "RawMessage", "salvage_mcap", "salvage_sqlite3"]

_MAGIC = b"\x89MCAP0\r\n"
_HEADER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _DATA_END, _FOOTER = 1, 3, 4, 5, 6, 15, 2


@dataclass(frozen=True)
class RawConnection:
    """A topic of a bag with its type and full message definition (``ros2msg`` text)."""

    id: int
    topic: str
    msgtype: str
    msgdef: str


@dataclass(frozen=True)
class RawMessage:
    """One serialized (CDR) message: connection id, stamp [ns], bytes."""

    connection: int
    timestamp_ns: int
    data: bytes


class _Cursor:
    def __init__(self, data: bytes) -> None:
        self.data, self.at = data, 0

    def take(self, n: int) -> bytes:
        if self.at + n > len(self.data):
            raise EOFError
        out = self.data[self.at:self.at + n]
        self.at += n
        return out

    def u16(self) -> int:
        return int(struct.unpack("<H", self.take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack("<I", self.take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack("<Q", self.take(8))[0])

    def string(self) -> str:
        return self.take(self.u32()).decode("utf-8")


def _records(data: bytes) -> Iterator[tuple[int, bytes]]:
    cur = _Cursor(data)
    while cur.at < len(data):
        try:
            op = cur.take(1)[0]
            body = cur.take(cur.u64())
        except EOFError:
            return  # a torn last record: what the kill interrupted
        yield op, body


def salvage_mcap(path: Path) -> tuple[list[RawConnection], list[RawMessage]]:
    """The connections and messages of an MCAP file, complete or cut short.

    Raises:
        BagFormatError: not an MCAP file of the ros2 profile, or a compressed chunk
            (the recorder writes none).
    """
    data = path.read_bytes()
    if not data.startswith(_MAGIC):
        raise BagFormatError(f"{path} is not an MCAP file (no MCAP magic at its start)")
    schemas: dict[int, tuple[str, str]] = {}
    connections: dict[int, RawConnection] = {}
    messages: list[RawMessage] = []

    def visit(op: int, body: bytes) -> bool:
        cur = _Cursor(body)
        if op == _HEADER:
            profile = cur.string()
            if profile != "ros2":
                raise BagFormatError(f"{path}: MCAP profile {profile!r}, not a ROS 2 bag")
        elif op == _SCHEMA:
            sid, name, _encoding = cur.u16(), cur.string(), cur.string()
            schemas[sid] = (name, cur.take(cur.u32()).decode("utf-8"))
        elif op == _CHANNEL:
            cid, sid, topic = cur.u16(), cur.u16(), cur.string()
            name, msgdef = schemas.get(sid, ("", ""))
            connections[cid] = RawConnection(cid, topic, name, msgdef)
        elif op == _MESSAGE:
            cid, _seq, log_time = cur.u16(), cur.u32(), cur.u64()
            cur.u64()
            messages.append(RawMessage(cid, log_time, body[cur.at:]))
        elif op == _CHUNK:
            cur.take(8 * 3 + 4)
            compression = cur.string()
            if compression:
                raise BagFormatError(f"{path}: a {compression!r} chunk; salvage reads "
                                     "uncompressed bags only (as the recorder writes them)")
            for inner_op, inner in _records(cur.take(cur.u64())):
                visit(inner_op, inner)
        elif op in (_DATA_END, _FOOTER):
            return False
        return True

    for op, body in _records(data[len(_MAGIC):]):
        try:
            if not visit(op, body):
                break
        except (EOFError, UnicodeDecodeError, struct.error):
            break  # a record torn inside: keep what came before
    return list(connections.values()), messages


def salvage_sqlite3(path: Path) -> tuple[list[RawConnection], list[RawMessage]]:
    """The committed connections and messages of a rosbag2 SQLite file (read from a copy,
    with its journal, so the file is left as it is).

    Raises:
        BagFormatError: not a rosbag2 SQLite file.
    """
    with tempfile.TemporaryDirectory(prefix="pps-bt-bag-") as tmp:
        copy = Path(tmp) / path.name
        shutil.copyfile(path, copy)
        for suffix in ("-journal", "-wal"):
            side = path.with_name(path.name + suffix)
            if side.exists():
                shutil.copyfile(side, copy.with_name(copy.name + suffix))
        try:
            with sqlite3.connect(copy) as conn:
                defs = dict(conn.execute(
                    "SELECT topic_type, encoded_message_definition FROM message_definitions"))
                connections = [RawConnection(int(i), str(t), str(ty), str(defs.get(ty, "")))
                               for i, t, ty in conn.execute("SELECT id, name, type FROM topics")]
                messages = [RawMessage(int(c), int(ts), bytes(d)) for c, ts, d in conn.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")]
            conn.close()
        except sqlite3.DatabaseError as exc:
            raise BagFormatError(f"{path} is not a rosbag2 SQLite bag: {exc}") from exc
    return connections, messages
