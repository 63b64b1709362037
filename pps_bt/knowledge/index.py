"""A column index over the stored entities, so that ``ask`` does not scan them one by one.

Every entity occupies a *slot*. Each property path a query has named (``valence``,
``position[2]``, ``body_parts.head.confidence``, ``stamp.time_s``, ...) becomes a column
of three arrays over the slots: ``has`` (bool: the path exists and is not null), ``num``
(float64: the value if it is a number, NaN otherwise) and ``cat`` (int32: a code of the
value if it is a string or a bool, -1 otherwise). A query is then a few vectorised NumPy
operations on these arrays (one boolean mask per condition, combined with ``&``, ``|``,
``~``), which is what makes an ask over 10k entities take tens of microseconds instead of
milliseconds. Order comparisons on strings and relation patterns, which the arrays cannot
answer, are evaluated in Python on the candidates only. The results agree with
:func:`pps_bt.knowledge.query.evaluate` (the tests check it with hypothesis).

Costs are paid where they are cheapest:

* a column is built the first time a query names its path (one pass over the entities);
* a write only marks its slot dirty; the next query re-reads, for the dirty slots only,
  the columns whose top-level name was written (an entity written 100 times between two
  queries is re-indexed once).

The index is not thread-safe on its own: the store calls it under its lock.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from pps_bt.knowledge.entities import BodyPart, Entity, Relation, Stamp
from pps_bt.knowledge.query import (
    COMPARISONS,
    And,
    Compare,
    Has,
    Node,
    Not,
    Or,
    Path,
    RelationPattern,
    compare,
    path_key,
    relation_matches,
    resolve,
)

__all__ = ["ColumnIndex", "top_level_value", "resolve_stored"]

_INITIAL_CAPACITY = 64


def top_level_value(entity: Entity, name: str) -> Any:
    """The stored value at top-level ``name`` of ``entity`` (``None`` if absent)."""
    if name == "kind":
        return entity.kind
    if name in entity.field_names() or name in ("id", "stamp"):
        return getattr(entity, name)
    return entity.properties.get(name)


def resolve_stored(entity: Entity, path: Path) -> Any:
    """The value at ``path`` of a stored entity (``None`` if absent).

    Walks the stored forms the way :func:`pps_bt.knowledge.query.resolve` walks the JSON
    view: sequences by index, mappings by key, :class:`BodyPart` as ``{position,
    confidence}`` and :class:`Stamp` as ``{time_s, source}``.
    """
    value = top_level_value(entity, path[0])  # type: ignore[arg-type]
    for part in path[1:]:
        if value is None:
            return None
        kind = type(value)
        if isinstance(part, int):
            value = value[part] if (kind is tuple or kind is list) and part < len(value) else None
        elif kind is MappingProxyType or kind is dict:
            value = value.get(part)
        elif kind is BodyPart:
            value = getattr(value, part) if part in ("position", "confidence") else None
        elif kind is Stamp:
            value = getattr(value, part) if part in ("time_s", "source") else None
        elif isinstance(value, Mapping):
            value = value.get(part)
        else:
            return None
    return value


class _Column:
    __slots__ = ("path", "has", "num", "cat")

    def __init__(self, path: Path, capacity: int) -> None:
        self.path = path
        self.has = np.zeros(capacity, dtype=bool)
        self.num = np.full(capacity, np.nan)
        self.cat = np.full(capacity, -1, dtype=np.int32)

    def grow(self, capacity: int) -> None:
        extra = capacity - len(self.has)
        self.has = np.concatenate([self.has, np.zeros(extra, dtype=bool)])
        self.num = np.concatenate([self.num, np.full(extra, np.nan)])
        self.cat = np.concatenate([self.cat, np.full(extra, -1, dtype=np.int32)])


class ColumnIndex:
    """Slots and property columns of the stored entities (see the module docstring)."""

    def __init__(self) -> None:
        self._capacity = _INITIAL_CAPACITY
        self._high = 0  # slots [0, _high) have been used
        self._free: list[int] = []
        self._ids = np.zeros(self._capacity, dtype=np.int64)  # 0 = free slot
        self._entities = np.empty(self._capacity, dtype=object)
        self._slot_of: dict[int, int] = {}
        self._columns: dict[str, _Column] = {}
        self._by_top: dict[str, list[_Column]] = {}  # top-level name -> its columns
        self._codes: dict[Any, int] = {}
        self._relations: dict[int, Relation] = {}
        self._pending: dict[int, set[str] | None] = {}  # slot -> names to re-read (None: all)

    def __len__(self) -> int:
        return len(self._slot_of)

    @property
    def column_count(self) -> int:
        """How many property paths are indexed."""
        return len(self._columns)

    # -- writing -------------------------------------------------------------------------

    def insert(self, entity: Entity) -> None:
        """Index a stored entity (its ``id`` is set and not indexed yet)."""
        assert entity.id is not None and entity.id not in self._slot_of
        if self._free:
            slot = self._free.pop()
        else:
            if self._high == self._capacity:
                self._grow()
            slot = self._high
            self._high += 1
        self._slot_of[entity.id] = slot
        self._ids[slot] = entity.id
        self._entities[slot] = entity
        self._pending[slot] = None
        if isinstance(entity, Relation):
            self._relations[entity.id] = entity

    def update(self, entity: Entity, changed: Iterable[str]) -> None:
        """Note a new value of a stored entity whose top-level ``changed`` names were written."""
        assert entity.id is not None
        slot = self._slot_of[entity.id]
        self._entities[slot] = entity
        if slot in self._pending:
            names = self._pending[slot]
            if names is not None:
                names.update(changed)
        else:
            self._pending[slot] = set(changed)
        if isinstance(entity, Relation):
            self._relations[entity.id] = entity

    def remove(self, entity_id: int) -> None:
        """Drop an entity from the index."""
        slot = self._slot_of.pop(entity_id)
        self._pending.pop(slot, None)
        for column in self._columns.values():
            column.has[slot] = False
            column.num[slot] = np.nan
            column.cat[slot] = -1
        self._ids[slot] = 0
        self._entities[slot] = None
        self._relations.pop(entity_id, None)
        self._free.append(slot)

    def flush(self) -> None:
        """Bring the columns of every slot written since the last query up to date."""
        pending = self._pending
        if not pending:
            return
        self._pending = {}
        if not self._columns:
            return
        everything = list(self._columns.values())
        by_column: dict[int, tuple[_Column, list[int]]] = {}
        for slot, names in pending.items():
            if names is None:
                columns: Iterable[_Column] = everything
            else:
                columns = [c for name in (*names, "stamp") for c in self._by_top.get(name, ())]
            for column in columns:
                entry = by_column.get(id(column))
                if entry is None:
                    entry = by_column[id(column)] = (column, [])
                entry[1].append(slot)
        for column, slots in by_column.values():
            self._fill(column, slots)

    def _fill(self, column: _Column, slots: list[int]) -> None:
        """Write the values of ``column`` for ``slots`` (one fancy-indexed store per array)."""
        has, nums, cats = [], [], []
        entities = self._entities
        path = column.path
        nan = np.nan
        for slot in slots:
            value = resolve_stored(entities[slot], path)
            kind = type(value)
            has.append(value is not None)
            if kind is str or kind is bool:
                nums.append(nan)
                cats.append(self._code(value))
            elif kind is float or kind is int:
                nums.append(value)
                cats.append(-1)
            else:
                nums.append(nan)
                cats.append(-1)
        column.has[slots] = has
        column.num[slots] = nums
        column.cat[slots] = cats

    def _column(self, path: Path) -> _Column:
        """The column of ``path``, built over every entity the first time it is asked for."""
        key = path_key(path)
        column = self._columns.get(key)
        if column is None:
            self.flush()  # existing columns first, then build this one from scratch
            column = self._columns[key] = _Column(path, self._capacity)
            self._by_top.setdefault(str(path[0]), []).append(column)
            slots = list(self._slot_of.values())
            if slots:
                self._fill(column, slots)
        return column

    def _grow(self) -> None:
        self._capacity *= 2
        ids = np.zeros(self._capacity, dtype=np.int64)
        ids[: len(self._ids)] = self._ids
        self._ids = ids
        entities = np.empty(self._capacity, dtype=object)
        entities[: len(self._entities)] = self._entities
        self._entities = entities
        for column in self._columns.values():
            column.grow(self._capacity)

    def _code(self, value: str | bool) -> int:
        code = self._codes.get(value)
        if code is None:
            code = self._codes[value] = len(self._codes)
        return code

    # -- querying ------------------------------------------------------------------------

    def select(self, node: Node) -> list[Entity]:
        """The indexed entities that satisfy ``node``, in ascending id order."""
        self._prepare(node)
        self.flush()
        slots = np.flatnonzero(self._mask(node))
        if len(slots) == 0:
            return []
        ids = self._ids[slots]
        if len(slots) > 1 and np.any(ids[1:] < ids[:-1]):
            slots = slots[np.argsort(ids, kind="stable")]
        result: list[Entity] = self._entities[slots].tolist()
        return result

    def _prepare(self, node: Node) -> None:
        """Make sure every path ``node`` names has a column."""
        if isinstance(node, Compare | Has):
            self._column(node.path)
        elif isinstance(node, And | Or):
            for item in node.items:
                self._prepare(item)
        elif isinstance(node, Not):
            self._prepare(node.item)
        elif node.uses_self:
            self._column(("name",))

    def _mask(self, node: Node) -> np.ndarray:
        """Boolean mask over slots ``[0, high)`` of the entities satisfying ``node``."""
        n = self._high
        if isinstance(node, Compare):
            return self._compare(node, n)
        if isinstance(node, Has):
            return self._columns[path_key(node.path)].has[:n].copy()
        if isinstance(node, And):
            out = self._mask(node.items[0])
            for item in node.items[1:]:
                if not out.any():
                    break
                out &= self._mask(item)
            return out
        if isinstance(node, Or):
            out = self._mask(node.items[0])
            for item in node.items[1:]:
                out |= self._mask(item)
            return out
        if isinstance(node, Not):
            return np.asarray(
                np.logical_and(self._ids[:n] != 0, ~self._mask(node.item)), dtype=bool
            )
        return self._relation(node, n)

    def _compare(self, node: Compare, n: int) -> np.ndarray:
        column = self._columns[path_key(node.path)]
        value, op = node.value, node.op
        if isinstance(value, float):
            num = column.num[:n]
            if op == "!=":
                return np.asarray(
                    np.logical_and(column.has[:n], np.not_equal(num, value)), dtype=bool
                )
            return np.asarray(COMPARISONS[op](num, value), dtype=bool)
        code = self._codes.get(value)
        cat = column.cat[:n]
        if op == "==":
            return np.zeros(n, dtype=bool) if code is None else cat == code
        if op == "!=":
            return column.has[:n].copy() if code is None else column.has[:n] & (cat != code)
        if isinstance(value, bool):
            return np.zeros(n, dtype=bool)
        # order on strings: codes carry no order; test the string-valued slots in Python
        out = np.zeros(n, dtype=bool)
        for slot in np.flatnonzero(column.has[:n] & (cat >= 0)):
            view = self._entities[slot].query_view()
            out[slot] = compare(resolve(view, node.path), op, value)
        return out

    def _relation(self, node: RelationPattern, n: int) -> np.ndarray:
        out = np.zeros(n, dtype=bool)
        if not node.uses_self:
            for rel_id, rel in self._relations.items():
                if relation_matches(node, (rel.subject, rel.verb, rel.object), None):
                    out[self._slot_of[rel_id]] = True
            return out
        names: set[str] = set()
        for rel in self._relations.values():
            triple = (rel.subject, rel.verb, rel.object)
            for candidate in set(triple):
                if relation_matches(node, triple, candidate):
                    names.add(candidate)
        codes = [self._codes[name] for name in names if name in self._codes]
        if not codes:
            return out
        return np.isin(self._columns["name"].cat[:n], codes)
