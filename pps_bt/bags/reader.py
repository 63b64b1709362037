"""Reading a bag: messages by topic and time window, decoded with the bag's own types.

Every message is decoded by a typestore built from the definitions the bag itself carries
(one per connection), not from pps-bt's ``.msg`` files, so a bag written by an older
pps-bt decodes as it was written. A bag whose writer was killed (no ``metadata.yaml``)
is salvaged up to its last flush (:mod:`pps_bt.bags.salvage`); :attr:`BagReader.complete`
says which.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from pps_bt.bags.errors import BagConfigError, BagFormatError, BagNotFoundError, UnknownTopicError
from pps_bt.bags.salvage import RawConnection, RawMessage, salvage_mcap, salvage_sqlite3
from pps_bt.bags.types import typestore as pps_typestore

__all__ = ["BagMessage", "BagReader"]


@dataclass(frozen=True)
class BagMessage:
    """One decoded message.

    Attributes:
        topic: its topic (``/tree/status``).
        time_s: its bag stamp, sim time [s].
        msgtype: its ROS 2 type (``pps_bt_msgs/msg/TreeStatus``).
        message: the decoded message (a rosbags dataclass with the type's fields).
    """

    topic: str
    time_s: float
    msgtype: str
    message: Any


def _find_storage(path: Path) -> tuple[Path, str]:
    """The storage file of a bag folder (or file) and its kind, ``mcap`` or ``sqlite3``."""
    if path.is_file():
        files = [path]
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    else:
        raise BagNotFoundError(f"no bag at {path}: give a rosbag2 folder (with metadata.yaml "
                               "and a .mcap or .db3 file) or its .mcap / .db3 file")
    if len(files) != 1 or files[0].suffix not in (".mcap", ".db3"):
        raise BagNotFoundError(f"{path} holds {len(files)} .mcap/.db3 files, not one: is it a "
                               "rosbag2 bag? (pps-bt writes one storage file per bag)")
    return files[0], "mcap" if files[0].suffix == ".mcap" else "sqlite3"


class BagReader:
    """A rosbag2 bag, open for reading.

    Args:
        path: the bag folder (or its single ``.mcap`` / ``.db3`` file).

    Raises:
        BagNotFoundError: nothing at ``path``, or no bag there.
        BagFormatError: the files are not a readable rosbag2 bag.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        storage, self.storage = _find_storage(self.path)
        folder = storage.parent
        self.complete = (folder / "metadata.yaml").is_file()
        raw: tuple[list[RawConnection], list[RawMessage]]
        if self.complete:
            raw = self._read_complete(folder)
        elif self.storage == "mcap":
            raw = salvage_mcap(storage)
        else:
            raw = salvage_sqlite3(storage)
        connections, messages = raw
        self._connections = {c.id: c for c in connections}
        self._messages = sorted(messages, key=lambda m: m.timestamp_ns)
        self._store = self._typestore(connections)
        self.topics: dict[str, str] = {c.topic: c.msgtype for c in connections}
        """topic -> ROS 2 type of every topic in the bag."""
        self.custom_data: dict[str, str] = self._custom_data(folder) if self.complete else {}
        """The bag's ``custom_data`` (``metadata.yaml``; empty for a salvaged bag)."""
        self.counts: dict[str, int] = dict.fromkeys(self.topics, 0)
        """topic -> messages the bag holds on it."""
        for m in self._messages:
            self.counts[self._connections[m.connection].topic] += 1

    @staticmethod
    def _custom_data(folder: Path) -> dict[str, str]:
        import yaml

        try:
            meta = yaml.safe_load((folder / "metadata.yaml").read_text("utf-8"))
            data = meta["rosbag2_bagfile_information"].get("custom_data") or {}
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
            raise BagFormatError(f"{folder}/metadata.yaml is not rosbag2 metadata ({exc})") \
                from exc
        return {str(k): str(v) for k, v in dict(data).items()}

    @property
    def format(self) -> str | None:
        """pps-bt's format string of the bag (``pps-bt-bag/2``), None if it has none
        (a foreign or salvaged bag)."""
        return self.custom_data.get("pps_bt.format")

    def _read_complete(self, folder: Path) -> tuple[list[RawConnection], list[RawMessage]]:
        try:
            with Reader(folder) as reader:
                connections = [RawConnection(c.id, c.topic, c.msgtype, c.msgdef.data)
                               for c in reader.connections]
                messages = [RawMessage(c.id, int(ts), bytes(data))
                            for c, ts, data in reader.messages()]
        except (ReaderError, KeyError, ValueError) as exc:
            raise BagFormatError(
                f"cannot read the bag {folder}: {exc}. The storage file is damaged or not "
                "what metadata.yaml describes; if its writer was killed, move metadata.yaml "
                "away to read it up to its last flush, else record the run again") from exc
        return connections, messages

    @staticmethod
    def _typestore(connections: Iterable[RawConnection]) -> Typestore:
        store = get_typestore(Stores.EMPTY)
        types: dict[str, Any] = {}
        for c in connections:
            if c.msgdef.strip():
                try:
                    types.update(get_types_from_msg(c.msgdef, c.msgtype))
                except Exception as exc:  # noqa: BLE001 - rosbags raises several kinds
                    raise BagFormatError(
                        f"topic {c.topic}: the bag's definition of {c.msgtype} does not "
                        f"parse ({exc})") from exc
            elif c.msgtype in pps_typestore().types:  # a bag without definitions
                types.update(pps_typestore().fielddefs)
            else:
                raise BagFormatError(f"topic {c.topic}: the bag carries no definition of "
                                     f"{c.msgtype} and pps-bt does not know the type")
        store.register(types)
        return store

    # ------------------------------------------------------------------ reading
    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return len(self._messages)

    @property
    def start_s(self) -> float:
        """Stamp of the first message [s] (NaN for an empty bag)."""
        return self._messages[0].timestamp_ns * 1e-9 if self._messages else math.nan

    @property
    def end_s(self) -> float:
        """Stamp of the last message [s] (NaN for an empty bag)."""
        return self._messages[-1].timestamp_ns * 1e-9 if self._messages else math.nan

    def messages(self, topics: str | Iterable[str] | None = None, *,
                 start_s: float | None = None, end_s: float | None = None
                 ) -> Iterator[BagMessage]:
        """The messages on ``topics`` (None: all) with ``start_s <= stamp <= end_s`` [s],
        in stamp order (ties in recording order).

        Raises:
            UnknownTopicError: a topic the bag does not hold (the message lists them).
            BagConfigError: a non-finite window bound.
        """
        wanted: set[str] | None = None
        if topics is not None:
            wanted = {topics} if isinstance(topics, str) else set(topics)
            missing = sorted(wanted - set(self.topics))
            if missing:
                raise UnknownTopicError(f"{self.path} has no topic {', '.join(missing)}; it "
                                        f"holds {sorted(self.topics)}")
        lo = self._bound(start_s, "start_s", -math.inf)
        hi = self._bound(end_s, "end_s", math.inf)
        for m in self._messages:
            t = m.timestamp_ns * 1e-9
            if t < lo - 1e-12:
                continue
            if t > hi + 1e-12:
                break
            c = self._connections[m.connection]
            if wanted is not None and c.topic not in wanted:
                continue
            yield BagMessage(c.topic, t, c.msgtype, self._store.deserialize_cdr(m.data, c.msgtype))

    def raw(self, topic: str) -> Iterator[tuple[float, bytes]]:
        """``(stamp [s], CDR bytes)`` of every message on ``topic``, undecoded (for a
        reader that parses a known layout itself), in stamp order."""
        if topic not in self.topics:
            raise UnknownTopicError(f"{self.path} has no topic {topic}; it holds "
                                    f"{sorted(self.topics)}")
        for m in self._messages:
            if self._connections[m.connection].topic == topic:
                yield m.timestamp_ns * 1e-9, m.data

    def decode(self, topic: str, data: bytes) -> Any:
        """One message of ``topic`` from its CDR bytes (see :meth:`raw`)."""
        return self._store.deserialize_cdr(data, self.topics[topic])

    @staticmethod
    def _bound(value: float | None, name: str, default: float) -> float:
        if value is None:
            return default
        v = float(value)
        if math.isnan(v) or math.isinf(v):
            raise BagConfigError(f"{name} = {value!r} must be a finite time [s]")
        return v

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        return None
