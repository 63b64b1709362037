"""The history mode: every change with its time, so past beliefs can be replayed.

A :class:`ChangeRecord` keeps the *after image* of an entity (its full JSON form) for
``added``/``changed`` and nothing for ``removed``. The state at time ``t`` is, for every
id, its latest record (in commit order) among those stamped at or before ``t``, unless
that record is a removal. Stamps are on the store clock (simulated seconds in a run), so
``state_at(12.4)`` answers "what did the robot believe at t = 12.4 s?".
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from pps_bt.knowledge.errors import SnapshotFormatError

__all__ = ["ChangeRecord", "MemoryHistory", "state_at", "dumps_records"]

_OPS = ("added", "changed", "removed")


@dataclass(frozen=True)
class ChangeRecord:
    """One change: ``seq`` (commit order), ``time_s`` [s], ``source``, ``op``, ``id``, ``entity``.

    ``entity`` is the entity's JSON form after the change, ``None`` for ``removed``.
    """

    seq: int
    time_s: float
    source: str
    op: str
    id: int
    entity: Mapping[str, Any] | None

    def to_json(self) -> dict[str, Any]:
        """Plain JSON form (one line of an exported history)."""
        return {
            "seq": self.seq,
            "time_s": self.time_s,
            "source": self.source,
            "op": self.op,
            "id": self.id,
            "entity": None if self.entity is None else dict(self.entity),
        }

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> ChangeRecord:
        """Rebuild a record from :meth:`to_json` output."""
        try:
            record = ChangeRecord(
                int(data["seq"]),
                float(data["time_s"]),
                str(data["source"]),
                str(data["op"]),
                int(data["id"]),
                data["entity"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise SnapshotFormatError(f"history record {data!r} is malformed ({exc})") from None
        if record.op not in _OPS:
            raise SnapshotFormatError(f"history record op {record.op!r} is not one of {_OPS}")
        return record


def state_at(records: Iterable[ChangeRecord], time_s: float) -> dict[int, Mapping[str, Any]]:
    """``id -> entity JSON`` of what was stored at ``time_s`` [s] (see the module docstring)."""
    latest: dict[int, ChangeRecord] = {}
    for record in records:
        if record.time_s <= time_s:
            previous = latest.get(record.id)
            if previous is None or record.seq > previous.seq:
                latest[record.id] = record
    return {
        entity_id: record.entity
        for entity_id, record in sorted(latest.items())
        if record.entity is not None
    }


class MemoryHistory:
    """History kept in memory, for stores without a database file.

    It keeps the (immutable) entity values themselves and makes their JSON form only
    when asked, so recording costs a tuple per change.
    """

    def __init__(self) -> None:
        self._records: list[tuple[int, float, str, str, int, Any]] = []

    def append(self, records: Iterable[tuple[int, float, str, str, int, Any]]) -> None:
        """Add committed changes ``(seq, time_s, source, op, id, entity or None)``, in order."""
        self._records.extend(records)

    def records(self) -> list[ChangeRecord]:
        """Every record, in commit order."""
        return [
            ChangeRecord(
                seq, time_s, source, op, entity_id, None if entity is None else entity.to_json()
            )
            for seq, time_s, source, op, entity_id, entity in self._records
        ]

    def state_at(self, time_s: float) -> dict[int, Mapping[str, Any]]:
        """See :func:`state_at`."""
        latest: dict[int, Any] = {}
        for _, t, _, _, entity_id, entity in self._records:
            if t <= time_s:
                latest[entity_id] = entity
        return {
            entity_id: entity.to_json()
            for entity_id, entity in sorted(latest.items())
            if entity is not None
        }

    def last_seq(self) -> int:
        """Seq of the newest record (0 if none)."""
        return self._records[-1][0] if self._records else 0


def dumps_records(records: Iterable[ChangeRecord]) -> str:
    """JSON lines, one record per line."""
    return "".join(json.dumps(r.to_json(), sort_keys=True) + "\n" for r in records)
