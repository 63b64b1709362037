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

from pps_bt.knowledge.entities import Entity, Relation, entity_from_json
from pps_bt.knowledge.errors import EntityValidationError, SnapshotFormatError
from pps_bt.knowledge.properties import check_text, show

__all__ = [
    "SNAPSHOT_FORMAT",
    "make_snapshot",
    "check_snapshot",
    "snapshot_entities",
    "snapshot_locks",
    "check_owner",
    "diff",
]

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
    if any(not isinstance(i, int) or isinstance(i, bool) for i in ids) or len(set(ids)) != len(
        ids
    ):
        raise SnapshotFormatError(f"snapshot entity ids {show(ids)} must be distinct integers")
    for key, owner in snapshot["locks"].items():
        if not isinstance(key, str) or not key.isascii() or not key.isdigit() or len(key) > 16:
            raise SnapshotFormatError(f"snapshot lock key {show(key)} is not an entity id (text)")
        try:
            check_owner(owner, f"snapshot lock owner of entity {key}")
        except EntityValidationError as exc:
            raise SnapshotFormatError(str(exc)) from None
    return snapshot


def check_owner(owner: Any, where: str = "lock owner") -> str:
    """``owner`` as the plain, non-empty ``str`` a lock stores, else EntityValidationError."""
    text = check_text(owner, where, EntityValidationError)
    if not text:
        raise EntityValidationError(f"{where} {owner!r} must be a non-empty string")
    return text


def snapshot_locks(snapshot: Mapping[str, Any]) -> dict[int, str]:
    """The locks of a snapshot: entity id -> owner.

    Raises:
        SnapshotFormatError: malformed, or a lock on an entity the snapshot does not hold.
    """
    check_snapshot(snapshot)
    known = {e["id"] for e in snapshot["entities"]}
    locks = {int(key): check_owner(owner) for key, owner in snapshot["locks"].items()}
    for entity_id in locks:
        if entity_id not in known:
            raise SnapshotFormatError(f"snapshot locks entity {entity_id}, which it does not hold")
    return locks


def snapshot_entities(snapshot: Mapping[str, Any]) -> list[Entity]:
    """The validated entities of a snapshot, ascending id.

    Raises:
        SnapshotFormatError: malformed, a bad or unstamped entity, a name used twice, or
            a relation naming an entity the snapshot does not hold.
    """
    check_snapshot(snapshot)
    try:
        entities = sorted(
            (entity_from_json(data) for data in snapshot["entities"]), key=lambda e: e.id or 0
        )
    except EntityValidationError as exc:
        raise SnapshotFormatError(f"snapshot holds a bad entity: {exc}") from None
    names: dict[str, int] = {}
    for entity in entities:
        if entity.stamp is None:
            raise SnapshotFormatError(
                f"snapshot entity {entity.id} ({show(entity.name)}) has no stamp; snapshots "
                "hold stored entities, which always have one"
            )
        other = names.setdefault(entity.name, entity.id or 0)
        if other != entity.id:
            raise SnapshotFormatError(
                f"snapshot entities {other} and {entity.id} share the name {show(entity.name)}; "
                "names are unique in a store"
            )
    for entity in entities:
        if isinstance(entity, Relation):
            missing = [name for name in entity.referenced() if name not in names]
            if missing:
                raise SnapshotFormatError(
                    f"snapshot relation {show(entity.name)} names {show(missing)}, which the "
                    "snapshot does not hold"
                )
    return entities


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
