"""The snapshot format: the whole store as plain JSON, and the diff of two snapshots.

A snapshot is a dict that ``json.dumps`` writes as is::

    {"format": "pps-bt-opc-snapshot/1",
     "time_s": 12.4,                       # store clock when taken [s]
     "entities": [<entity JSON>, ...],     # Entity.to_json(), ascending id
     "locks": {"3": "tree"}}               # id (as text) -> owner

Bags record snapshots and tests compare them; :func:`diff` says what differs, entity by
entity (matched by id), field by field.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from pps_bt.knowledge.entities import Entity, entity_from_json
from pps_bt.knowledge.errors import EntityValidationError, SnapshotFormatError

__all__ = ["SNAPSHOT_FORMAT", "make_snapshot", "check_snapshot", "snapshot_entities", "diff"]

SNAPSHOT_FORMAT = "pps-bt-opc-snapshot/1"


def make_snapshot(
    time_s: float, entities: Iterable[Mapping[str, Any]], locks: Mapping[int, str]
) -> dict[str, Any]:
    """Assemble a snapshot dict from entity JSON forms (sorted here by id)."""
    return {
        "format": SNAPSHOT_FORMAT,
        "time_s": float(time_s),
        "entities": sorted((dict(e) for e in entities), key=lambda e: e["id"]),
        "locks": {str(k): v for k, v in sorted(locks.items())},
    }


def check_snapshot(snapshot: Any) -> Mapping[str, Any]:
    """Return ``snapshot`` if it has the documented form, else raise SnapshotFormatError."""
    if not isinstance(snapshot, Mapping):
        raise SnapshotFormatError(f"a snapshot is a dict, not {type(snapshot).__name__}")
    if snapshot.get("format") != SNAPSHOT_FORMAT:
        raise SnapshotFormatError(
            f"snapshot format {snapshot.get('format')!r} is not {SNAPSHOT_FORMAT!r}; "
            "make it with OPC.snapshot() or OPC.at()"
        )
    time_s = snapshot.get("time_s")
    if isinstance(time_s, bool) or not isinstance(time_s, int | float) or not math.isfinite(time_s):
        raise SnapshotFormatError(f"snapshot time_s {time_s!r} is not a finite number [s]")
    if not isinstance(snapshot.get("entities"), list):
        raise SnapshotFormatError("snapshot 'entities' must be a list of entity JSON objects")
    if not isinstance(snapshot.get("locks"), Mapping):
        raise SnapshotFormatError("snapshot 'locks' must be a dict id -> owner")
    ids = [e.get("id") if isinstance(e, Mapping) else None for e in snapshot["entities"]]
    if len(set(ids)) != len(ids) or any(not isinstance(i, int) or isinstance(i, bool) for i in ids):
        raise SnapshotFormatError(f"snapshot entity ids {ids} must be distinct integers")
    return snapshot


def snapshot_entities(snapshot: Mapping[str, Any]) -> list[Entity]:
    """The validated entities of a snapshot, ascending id."""
    check_snapshot(snapshot)
    try:
        return [entity_from_json(data) for data in snapshot["entities"]]
    except EntityValidationError as exc:
        raise SnapshotFormatError(f"snapshot holds a bad entity: {exc}") from None


def diff(a: Mapping[str, Any], b: Mapping[str, Any], ignore: Iterable[str] = ()) -> dict[str, Any]:
    """What changed from snapshot ``a`` to snapshot ``b``.

    Args:
        a: the earlier snapshot.
        b: the later snapshot.
        ignore: top-level entity fields left out of the comparison (e.g. ``("stamp",)``
            to compare two runs whose write times differ).

    Returns:
        ``{"added": [entity JSON in b only], "removed": [entity JSON in a only],
        "changed": [{"id", "name", "fields": {field: [old, new]}}], "locks": {id: [old, new]}}``,
        every list in ascending id; all empty when the snapshots agree.
    """
    check_snapshot(a)
    check_snapshot(b)
    skip = set(ignore)
    before = {e["id"]: e for e in a["entities"]}
    after = {e["id"]: e for e in b["entities"]}
    changed = []
    for entity_id in sorted(before.keys() & after.keys()):
        old, new = before[entity_id], after[entity_id]
        fields = {
            key: [old.get(key), new.get(key)]
            for key in sorted(old.keys() | new.keys())
            if key not in skip and old.get(key) != new.get(key)
        }
        if fields:
            changed.append({"id": entity_id, "name": new.get("name"), "fields": fields})
    locks = {
        key: [a["locks"].get(key), b["locks"].get(key)]
        for key in sorted(a["locks"].keys() | b["locks"].keys(), key=int)
        if a["locks"].get(key) != b["locks"].get(key)
    }
    return {
        "added": [after[i] for i in sorted(after.keys() - before.keys())],
        "removed": [before[i] for i in sorted(before.keys() - after.keys())],
        "changed": changed,
        "locks": locks,
    }
