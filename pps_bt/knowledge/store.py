"""The Object Properties Collector: the robot's working memory (thesis §4.2.3).

Perception writes agents and objects into it, behaviour trees read it to decide, the
planner reads obstacles from it and the PPS reads valences from it. It offers the verbs
of icub-main's objectsPropertiesCollector (add, get, set, del, ask, lifetime, change
broadcasts, a database file) over the typed entities of :mod:`pps_bt.knowledge.entities`:

* ``add`` / ``get`` / ``set`` (partial update) / ``delete`` / ``ask`` (see
  :mod:`pps_bt.knowledge.query` for the language), by id or by name;
* every write is stamped with the store clock (simulated time [s] in a run) and a source;
* per-item lifetime: an entity with ``lifetime_s`` is forgotten that long after its last
  write (an object that leaves the view is no longer refreshed by perception and goes);
  expiry is checked on every access and by :meth:`OPC.expire`;
* locks owned by a writer: while an entity is locked only its owner may change it;
* change events, delivered to subscribers in commit order;
* thread safety: one re-entrant lock around every verb; a :meth:`OPC.transaction` applies
  several changes at once or not at all, and readers never see half of it;
* persistence in SQLite (a file or ``":memory:"``), optionally with the full history, so
  :meth:`OPC.at` tells what the store held at any past instant;
* :meth:`OPC.snapshot` / :func:`~pps_bt.knowledge.snapshot.diff` as plain JSON.

Every failed verb raises before anything changes: the store, its file and its
subscribers see nothing of a rejected write.
"""

from __future__ import annotations

import functools
import heapq
import json
import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pps_bt.knowledge.entities import (
    KINDS,
    Action,
    Agent,
    Entity,
    Object,
    Relation,
    Stamp,
)
from pps_bt.knowledge.errors import (
    DanglingReferenceError,
    DuplicateNameError,
    EntityLockedError,
    EntityValidationError,
    HistoryDisabledError,
    ImmutablePropertyError,
    KnowledgeError,
    PropertyTypeError,
    ReadOnlyError,
    UnknownEntityError,
)
from pps_bt.knowledge.events import Event, EventType, Subscriber
from pps_bt.knowledge.events import EventBus as _EventBus
from pps_bt.knowledge.history import ChangeRecord, MemoryHistory, dumps_records
from pps_bt.knowledge.index import ColumnIndex
from pps_bt.knowledge.properties import MAX_TEXT_LENGTH, check_text, finite_float, show
from pps_bt.knowledge.query import Node, parse
from pps_bt.knowledge.snapshot import check_owner, make_snapshot, snapshot_entities, snapshot_locks
from pps_bt.knowledge.snapshot import diff as _diff
from pps_bt.knowledge.sqlite_backend import SQLiteBackend, dumps_entity

__all__ = ["OPC", "Ref", "LIFETIME_SOURCE"]

Ref = int | str
"""An entity reference: its integer id or its name."""

LIFETIME_SOURCE = "lifetime"
"""Source stamped on removals caused by an expired lifetime."""

_IMMUTABLE = ("id", "kind", "stamp", "properties")
_RELATION_IDENTITY = ("subject", "verb", "object")


_NOTHING: frozenset[str] = frozenset()


def _stamp(time_s: float, source: str) -> Stamp:
    """A Stamp from already-checked values, without re-running its validation (hot path)."""
    stamp = object.__new__(Stamp)
    object.__setattr__(stamp, "time_s", time_s)
    object.__setattr__(stamp, "source", source)
    return stamp


def _changed_names(spec: Any, new: Entity) -> frozenset[str]:
    """The names whose value differs, from an op's ``(entity before, names written)``."""
    if isinstance(spec, frozenset):
        return spec
    old, keys = spec
    typed = old.field_names()
    return frozenset(
        key
        for key in keys
        if (
            getattr(old, key) != getattr(new, key)
            if key in typed
            else old.properties.get(key) != new.properties.get(key)
        )
    )


@functools.lru_cache(maxsize=512)
def _parse_cached(text: str) -> Node:
    return parse(text)


class _Txn:
    """Bookkeeping of one open transaction: how to undo it and what to publish."""

    __slots__ = ("undo", "ops", "dirty", "next_id")

    def __init__(self, next_id: int) -> None:  # the id counter to restore on rollback
        self.undo: list[tuple[int, Entity | None, str | None]] = []
        # (op, entity after, changed names or (entity before, names written), stamp)
        self.ops: list[tuple[EventType, Entity, Any, Stamp]] = []
        self.dirty: set[int] = set()
        self.next_id = next_id


class OPC:
    """The Object Properties Collector (see the module docstring).

    Args:
        path: SQLite database file (created if missing) or ``":memory:"``; ``None`` keeps
            everything in plain Python memory (fastest; nothing survives the process).
        history: keep every change with its time, for :meth:`at` and :meth:`history`.
            Once a database has history it keeps recording it.
        clock: returns the current time [s] (the simulator's clock in a run, a fake one in
            tests); stamps and lifetimes use it. Default: ``time.time``.
        read_only: open an existing database for inspection only: writes raise
            :class:`ReadOnlyError` and lifetimes are not applied (the writer's clock is
            not known here).
        busy_timeout_s: how long to wait for a database file held by someone else [s].

    Raises:
        CorruptDatabaseError: ``path`` is not an OPC database or is damaged (untouched).
        DatabaseLockedError: another process or OPC holds ``path``.
    """

    def __init__(
        self,
        path: str | Path | None = None,
        history: bool = False,
        clock: Callable[[], float] | None = None,
        *,
        read_only: bool = False,
        busy_timeout_s: float = 0.2,
    ) -> None:
        self._lock = threading.RLock()
        self._clock: Callable[[], float] = clock if clock is not None else time.time
        self._read_only = read_only
        self._entities: dict[int, Entity] = {}
        self._by_name: dict[str, int] = {}
        self._locks: dict[int, str] = {}
        self._referrers: dict[str, set[int]] = {}  # entity name -> ids of relations naming it
        self._index = ColumnIndex()
        self._expiry: list[tuple[float, int, int]] = []  # (deadline [s], id, version it was for)
        self._versions: dict[int, int] = {}  # id -> version of its current value
        self._version_counter = 0
        self._depth = 0  # how deeply the thread holding self._lock has entered it
        self._next_id = 1
        self._seq = 0
        self._txn: _Txn | None = None
        self._bus = _EventBus()
        self._backend: SQLiteBackend | None = None
        self._memory_history: MemoryHistory | None = None
        self._history = bool(history)
        if path is None:
            if read_only:
                raise KnowledgeError(
                    "read_only needs a database path; an in-memory OPC starts empty"
                )
            if history:
                self._memory_history = MemoryHistory()
            return
        if not isinstance(path, str | os.PathLike):
            raise KnowledgeError(
                f"path = {show(path)} is not a file path; give a str or pathlib.Path "
                "(or None for a store in memory)"
            )
        backend = SQLiteBackend(path, read_only=read_only, busy_timeout_s=busy_timeout_s)
        try:
            state = backend.load()
            self._backend = backend
            self._history = state.history if read_only else (self._history or state.history)
            self._next_id = state.next_id
            self._seq = state.last_seq
            for entity in state.entities:
                self._put(entity)
            self._locks = dict(state.locks)
            if read_only and clock is None:
                # the writer's clock is unknown here: "now" is the newest stamp stored
                stamps = [e.stamp.time_s for e in state.entities if e.stamp is not None]
                latest = max(stamps, default=0.0)
                self._clock = lambda: latest
            if self._history and not state.history and state.entities:
                self._record_baseline(state.entities)
        except BaseException:
            backend.close()
            self._backend = None
            raise

    def _record_baseline(self, entities: list[Entity]) -> None:
        """Start a history on a database that had none: what it holds counts as added."""
        with self.transaction():
            txn = self._begin()
            for entity in entities:
                assert entity.stamp is not None
                txn.ops.append(("added", entity, _NOTHING, entity.stamp))

    # -- context, size -------------------------------------------------------------------

    def close(self) -> None:
        """Release the database file (the store stays readable in memory)."""
        with self._locked():
            if self._backend is not None:
                self._backend.close()
                self._backend = None
                self._read_only = True

    def __enter__(self) -> OPC:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        with self._locked():
            self._expire_due()
            return len(self._entities)

    def __contains__(self, ref: object) -> bool:
        with self._locked():
            self._expire_due()
            if isinstance(ref, str):
                return ref in self._by_name
            return ref in self._entities

    @property
    def path(self) -> str | None:
        """The database path, or ``None`` for a plain in-memory store."""
        return None if self._backend is None else self._backend.path

    @property
    def keeps_history(self) -> bool:
        """Whether every change is recorded for :meth:`at`."""
        return self._history

    def now(self) -> float:
        """The store clock [s]."""
        now = self._clock()
        if type(now) is float and now - now == 0.0:  # finite float: the usual case
            return now
        return finite_float(now, "the OPC clock's time [s] (it must return finite seconds)")

    # -- transactions --------------------------------------------------------------------

    @contextmanager
    def transaction(self) -> Iterator[OPC]:
        """Apply every change made inside the block at once, or none if it raises.

        Other threads wait for the block to end (readers too, so ``with
        opc.transaction(): a = opc.get(...); b = opc.get(...)`` reads a consistent pair).
        Nested blocks join the outer one. Events are delivered after the commit.
        """
        with self._locked():
            if self._txn is not None:
                yield self
                return
            txn = self._txn = _Txn(self._next_id)
            try:
                yield self
                self._commit(txn)
            except BaseException:
                self._rollback(txn)
                raise
            finally:
                self._txn = None

    @contextmanager
    def _locked(self) -> Iterator[None]:
        """Hold the store lock; deliver queued events once the outermost holder lets go."""
        with self._lock:
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
                outermost = self._depth == 0
        if outermost:
            self._bus.drain()

    def _atomic(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` under the lock as one transaction (joining an open one).

        The body of :meth:`transaction` without the generator machinery: every write verb
        goes through here, so its cost is on the hot path.
        """
        lock = self._lock
        lock.acquire()
        self._depth += 1
        try:
            if self._txn is not None:
                return fn(*args)
            txn = self._txn = _Txn(self._next_id)
            try:
                result = fn(*args)
                self._commit(txn)
            except BaseException:
                self._rollback(txn)
                raise
            finally:
                self._txn = None
            return result
        finally:
            self._depth -= 1
            outermost = self._depth == 0
            lock.release()
            if outermost and self._bus.pending:
                self._bus.drain()

    def _read(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` under the lock after applying due expiries."""
        lock = self._lock
        lock.acquire()
        self._depth += 1
        try:
            if self._expiry:
                self._expire_due()
            return fn(*args)
        finally:
            self._depth -= 1
            outermost = self._depth == 0
            lock.release()
            if outermost and self._bus.pending:
                self._bus.drain()

    def _commit(self, txn: _Txn) -> None:
        """Write a transaction through, then queue its events; on failure nothing is kept.

        Everything that can fail (JSON texts, events, the database write) comes before the
        first change of what the store publishes, so :meth:`_rollback` restores it all.
        """
        if not txn.dirty and not txn.ops:
            return
        records = []
        seq = self._seq
        if self._history or self._bus.active:
            for op, entity, changed, stamp in txn.ops:
                seq += 1
                records.append((seq, op, entity, changed, stamp))
        events = (
            [
                Event(seq, op, entity.id or 0, entity, _changed_names(changed, entity), stamp)
                for seq, op, entity, changed, stamp in records
            ]
            if self._bus.active
            else None
        )
        if self._backend is not None:
            texts: dict[int, str] = {}  # JSON text of each entity value, made once per commit

            def text(entity: Entity) -> str:
                found = texts.get(id(entity))
                if found is None:
                    found = texts[id(entity)] = dumps_entity(entity)
                return found

            history = (
                [
                    (
                        seq,
                        stamp.time_s,
                        stamp.source,
                        op,
                        entity.id or 0,
                        None if op == "removed" else text(entity),
                    )
                    for seq, op, entity, _, stamp in records
                ]
                if self._history
                else []
            )
            upserts = [
                (self._entities[i], self._locks.get(i), text(self._entities[i]))
                for i in txn.dirty
                if i in self._entities
            ]
            deletes = [i for i in txn.dirty if i not in self._entities]
            self._backend.write(
                upserts,
                deletes,
                self._next_id if self._next_id != txn.next_id else None,
                history,
                self._history,
            )
        elif self._memory_history is not None:
            self._memory_history.append(
                (
                    seq,
                    stamp.time_s,
                    stamp.source,
                    op,
                    entity.id or 0,
                    None if op == "removed" else entity,
                )
                for seq, op, entity, _, stamp in records
            )
        if records:
            self._seq = records[-1][0]
        if events:
            self._bus.publish(events)

    def _rollback(self, txn: _Txn) -> None:
        for entity_id, old, old_owner in reversed(txn.undo):
            if entity_id in self._entities:
                self._drop(entity_id)
            if old is not None:
                self._put(old)
            if old_owner is None:
                self._locks.pop(entity_id, None)
            else:
                self._locks[entity_id] = old_owner
        self._next_id = txn.next_id

    def _begin(self) -> _Txn:
        assert self._txn is not None
        return self._txn

    def _remember(self, txn: _Txn, entity_id: int) -> None:
        """Save the state of ``entity_id`` before its first change in ``txn``."""
        if entity_id not in txn.dirty:
            txn.dirty.add(entity_id)
            txn.undo.append((entity_id, self._entities.get(entity_id), self._locks.get(entity_id)))

    # -- state primitives (no checks, no events) -----------------------------------------

    def _put(self, entity: Entity) -> None:
        assert entity.id is not None
        self._entities[entity.id] = entity
        self._by_name[entity.name] = entity.id
        self._index.insert(entity)
        if isinstance(entity, Relation):
            for name in entity.referenced():
                self._referrers.setdefault(name, set()).add(entity.id)
        self._schedule(entity)

    def _drop(self, entity_id: int) -> Entity:
        entity = self._entities.pop(entity_id)
        del self._by_name[entity.name]
        self._versions.pop(entity_id, None)
        self._index.remove(entity_id)
        if isinstance(entity, Relation):
            for name in entity.referenced():
                refs = self._referrers.get(name)
                if refs is not None:
                    refs.discard(entity_id)
                    if not refs:
                        del self._referrers[name]
        return entity

    def _schedule(self, entity: Entity) -> None:
        """Give the entity's current value a new version and queue its expiry, if any."""
        self._version_counter += 1
        version = self._versions[entity.id or 0] = self._version_counter
        if entity.lifetime_s is not None and entity.stamp is not None and not self._read_only:
            deadline = entity.stamp.time_s + entity.lifetime_s
            heapq.heappush(self._expiry, (deadline, entity.id or 0, version))

    def _expire_due(self, now: float | None = None) -> list[int]:
        """Remove the entities whose lifetime ran out by ``now``; returns the removed ids."""
        heap = self._expiry
        if not heap or self._read_only:
            return []
        if now is None:
            now = self.now()
        if heap[0][0] > now:
            return []
        result: list[int] = self._atomic(self._expire_locked, now)
        return result

    def _expire_locked(self, now: float) -> list[int]:
        heap = self._expiry
        removed: list[int] = []
        while heap and heap[0][0] <= now:
            deadline, entity_id, version = heapq.heappop(heap)
            if entity_id not in self._entities or self._versions.get(entity_id) != version:
                continue  # refreshed or deleted since it was scheduled
            stamp = _stamp(deadline, LIFETIME_SOURCE)
            removed.extend(self._remove(self._removal_order(entity_id), stamp))
        return removed

    # -- lookups -------------------------------------------------------------------------

    def _id(self, ref: Ref) -> int:
        if isinstance(ref, str):
            entity_id = self._by_name.get(ref)
            if entity_id is None:
                raise UnknownEntityError(
                    f"no entity named {show(ref)} in the OPC (never added, deleted or expired); "
                    f"check the name or ask() for it"
                )
            return entity_id
        if isinstance(ref, bool) or not isinstance(ref, int):
            raise UnknownEntityError(f"{show(ref)} is not an entity id (int) or name (str)")
        if ref not in self._entities:
            raise UnknownEntityError(
                f"no entity with id {ref} in the OPC (never added, deleted or expired); "
                "check the id or ask() for it"
            )
        return ref

    def _check_write(self, entity_id: int | None, source: str) -> str:
        """The writer's name as stored (a plain str), if it may write ``entity_id`` now."""
        if self._read_only:
            raise ReadOnlyError(
                "this OPC is read-only (opened for inspection or closed); open it writable"
            )
        if type(source) is not str or not source.isascii() or len(source) > MAX_TEXT_LENGTH:
            source = check_text(source, "source (the writer's name)", EntityValidationError)
        if entity_id is not None:
            owner = self._locks.get(entity_id)
            if owner is not None and owner != source:
                raise EntityLockedError(
                    f"entity {entity_id} ({self._entities[entity_id].name!r}) is locked by "
                    f"{owner!r}; "
                    f"writer {source!r} must wait for unlock() or write as its owner"
                )
        return source

    def id_of(self, name: str) -> int:
        """The id of the entity called ``name``."""
        with self._locked():
            self._expire_due()
            return self._id(name)

    def get(self, ref: Ref) -> Entity:
        """The stored entity with this id or name.

        Raises:
            UnknownEntityError: nothing stored under ``ref`` (or its lifetime ran out).
        """
        result: Entity = self._read(self._get, ref)
        return result

    def _get(self, ref: Ref) -> Entity:
        return self._entities[self._id(ref)]

    def ask(self, query: str) -> list[Entity]:
        """The entities satisfying ``query``, in ascending id order.

        Example: ``opc.ask("kind == object and valence < 0")``. The language is described
        in :mod:`pps_bt.knowledge.query`.

        Raises:
            QuerySyntaxError: malformed query, with the position of the error.
        """
        node = _parse_cached(query) if isinstance(query, str) else parse(query)
        result: list[Entity] = self._read(self._index.select, node)
        return result

    def all(self) -> list[Entity]:
        """Every stored entity, ascending id."""
        with self._locked():
            self._expire_due()
            return [self._entities[i] for i in sorted(self._entities)]

    def objects(self) -> list[Object]:
        """Every stored :class:`Object`."""
        return [e for e in self.ask("kind == object") if isinstance(e, Object)]

    def agents(self) -> list[Agent]:
        """Every stored :class:`Agent`."""
        return [e for e in self.ask("kind == agent") if isinstance(e, Agent)]

    def actions(self) -> list[Action]:
        """Every stored :class:`Action`."""
        return [e for e in self.ask("kind == action") if isinstance(e, Action)]

    def relations(
        self, subject: str | None = None, verb: str | None = None, object: str | None = None
    ) -> list[Relation]:  # noqa: A002 - the relation's term
        """Stored relations, optionally only those with the given subject/verb/object."""
        with self._locked():
            self._expire_due()
            return [
                r
                for r in (self._entities[i] for i in sorted(self._entities))
                if isinstance(r, Relation)
                and (subject is None or r.subject == subject)
                and (verb is None or r.verb == verb)
                and (object is None or r.object == object)
            ]

    def locked_by(self, ref: Ref) -> str | None:
        """The owner of the lock on an entity, or ``None``."""
        with self._locked():
            self._expire_due()
            return self._locks.get(self._id(ref))

    # -- writes --------------------------------------------------------------------------

    def add(self, entity: Entity, source: str = "unknown") -> int:
        """Store a new entity; returns its id.

        The stored copy gets the id and a stamp (store clock, ``source``). Its lifetime,
        if any, counts from now.

        Raises:
            PropertyTypeError: ``entity`` is not an :class:`Entity`.
            EntityValidationError: it already has an id (it is stored somewhere).
            DuplicateNameError: its name is taken.
            DanglingReferenceError: a relation names an entity that is not stored.
        """
        result: int = self._atomic(self._add, entity, source)
        return result

    def _add(self, entity: Entity, source: str) -> int:
        if self._expiry:
            self._expire_due()
        source = self._check_write(None, source)
        kind = getattr(entity, "kind", None)
        if not isinstance(kind, str) or type(entity) is not KINDS.get(kind):
            raise PropertyTypeError(
                "add() takes an Entity, Object, Agent, Action or Relation itself, not "
                f"{type(entity).__name__} (a reopened store could not rebuild a subclass; "
                "keep extra data in properties)"
            )
        if entity.id is not None:
            raise EntityValidationError(
                f"{entity.kind} {entity.name!r} already has id {entity.id}; use set() to change a "
                "stored entity, or add a copy with id=None"
            )
        self._check_name_free(entity.name, None)
        if isinstance(entity, Relation):
            self._check_references(entity)
        stamp = _stamp(self.now(), source)
        txn = self._begin()
        entity_id = self._next_id
        self._next_id += 1
        stored = entity._evolve({"id": entity_id}, stamp)
        self._remember(txn, entity_id)
        self._put(stored)
        txn.ops.append(("added", stored, _NOTHING, stamp))
        return entity_id

    def _check_name_free(self, name: str, entity_id: int | None) -> None:
        holder = self._by_name.get(name)
        if holder is not None and holder != entity_id:
            raise DuplicateNameError(
                f"the name {show(name)} is taken by entity {holder} "
                f"({self._entities[holder].kind}); "
                f"update it with set({holder}, ...) or choose another name"
            )

    def _check_references(self, relation: Relation) -> None:
        missing = [name for name in relation.referenced() if name not in self._by_name]
        if missing:
            raise DanglingReferenceError(
                f"relation {relation.name!r} names {missing}, which are not stored; add them first "
                "(relations link stored entities)"
            )

    def set(self, ref: Ref, source: str = "unknown", **props: Any) -> Entity:
        """Change some properties of a stored entity (a partial update); returns the new value.

        Typed fields are replaced (and validated); other names are free properties, set
        or, with ``None``, removed. With no properties it only refreshes the stamp (and
        so restarts the lifetime): "still seen".

        Raises:
            UnknownEntityError, EntityLockedError, ImmutablePropertyError,
            EntityValidationError, PropertyTypeError, DuplicateNameError,
            DanglingReferenceError: and nothing is changed.
        """
        result: Entity = self._atomic(self._set, ref, source, props)
        return result

    def _set(self, ref: Ref, source: str, props: dict[str, Any]) -> Entity:
        if self._expiry:
            self._expire_due()
        entity_id = self._id(ref)
        source = self._check_write(entity_id, source)
        old = self._entities[entity_id]
        is_relation = isinstance(old, Relation)
        for key in props:
            if key in _IMMUTABLE or (is_relation and key in _RELATION_IDENTITY):
                raise ImmutablePropertyError(
                    f"{key!r} of {old.kind} {old.name!r} cannot be changed by set(); "
                    + (
                        "delete the relation and add a new one"
                        if key in _RELATION_IDENTITY
                        else "it is kept by the store"
                    )
                )
        stamp = _stamp(self.now(), source)
        new = old._evolve(props, stamp)
        renamed = new.name != old.name
        if renamed:
            self._check_name_free(new.name, entity_id)
            if old.name in self._referrers:
                raise DanglingReferenceError(
                    f"renaming {old.name!r} would orphan relations "
                    f"{sorted(self._entities[i].name for i in self._referrers[old.name])}; "
                    "delete them first, rename, then add them again"
                )
        if is_relation:
            self._check_references(new)  # type: ignore[arg-type]
        txn = self._begin()
        self._remember(txn, entity_id)
        if renamed or is_relation:
            self._drop(entity_id)
            self._put(new)
        else:
            self._entities[entity_id] = new
            self._index.update(new, props)
            if new.lifetime_s is not None or old.lifetime_s is not None:
                self._schedule(new)
        # which names really changed is worked out only if an event needs it
        txn.ops.append(("changed", new, (old, tuple(props)), stamp))
        return new

    def delete(self, ref: Ref, source: str = "unknown") -> Entity:
        """Remove an entity, and the relations that name it; returns the removed entity.

        Raises:
            UnknownEntityError: nothing stored under ``ref``.
            EntityLockedError: it, or a relation naming it, is locked by another writer.
        """
        result: Entity = self._atomic(self._delete, ref, source)
        return result

    def _delete(self, ref: Ref, source: str) -> Entity:
        if self._expiry:
            self._expire_due()
        entity_id = self._id(ref)
        source = self._check_write(entity_id, source)
        entity = self._entities[entity_id]
        order = self._removal_order(entity_id)
        for rel_id in order:
            self._check_write(rel_id, source)
        self._remove(order, _stamp(self.now(), source))
        return entity

    def _removal_order(self, entity_id: int) -> list[int]:
        """``entity_id`` and the relations naming it (also through other relations),
        each after the relations that name it: the order in which they are removed."""
        def referrers(i: int) -> Iterator[int]:
            return iter(sorted(self._referrers.get(self._entities[i].name, ())))

        order: list[int] = []
        seen = {entity_id}
        stack = [(entity_id, referrers(entity_id))]
        while stack:  # depth first, without recursion: chains of relations may be long
            current, pending = stack[-1]
            for rel_id in pending:
                if rel_id not in seen and rel_id in self._entities:
                    seen.add(rel_id)
                    stack.append((rel_id, referrers(rel_id)))
                    break
            else:
                stack.pop()
                order.append(current)
        return order

    def _remove(self, order: list[int], stamp: Stamp) -> list[int]:
        """Remove the entities of a :meth:`_removal_order`; returns their ids."""
        txn = self._begin()
        for entity_id in order:
            entity = self._entities[entity_id]
            self._remember(txn, entity_id)
            self._drop(entity_id)
            self._locks.pop(entity_id, None)
            txn.ops.append(("removed", entity, _NOTHING, stamp))
        return order

    def lock(self, ref: Ref, owner: str) -> None:
        """Lock an entity for ``owner``: other writers' set/delete raise until unlock.

        Raises:
            EntityLockedError: another owner holds the lock.
        """
        self._atomic(self._lock_as, ref, owner, True)

    def unlock(self, ref: Ref, owner: str) -> None:
        """Release ``owner``'s lock on an entity (nothing happens if it is not locked).

        Raises:
            EntityLockedError: the lock belongs to someone else.
        """
        self._atomic(self._lock_as, ref, owner, False)

    def _lock_as(self, ref: Ref, owner: str, locked: bool) -> None:
        if self._expiry:
            self._expire_due()
        entity_id = self._id(ref)
        owner = check_owner(owner)
        self._check_write(entity_id, owner)
        if locked or entity_id in self._locks:
            self._remember(self._begin(), entity_id)
            if locked:
                self._locks[entity_id] = owner
            else:
                del self._locks[entity_id]

    def expire(self, now: float | None = None) -> list[int]:
        """Forget every entity whose lifetime has run out by ``now`` [s] (default: the clock).

        Returns the removed ids (relations naming them included), in removal order.
        """
        if now is not None:
            now = finite_float(now, "expire(now) [s]")
        with self._locked():
            return self._expire_due(now)

    # -- events --------------------------------------------------------------------------

    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Call ``callback(event)`` for every later change, in commit order.

        Returns a function that unsubscribes. Callbacks run outside the store lock (they
        may read or write the store); an exception in one is logged and does not stop
        the others.
        """
        return self._bus.subscribe(callback)

    # -- snapshots, history --------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The whole store as plain JSON (format in :mod:`pps_bt.knowledge.snapshot`)."""
        with self._locked():
            self._expire_due()
            now = self.now()
            return make_snapshot(
                now, (self._entities[i].to_json() for i in sorted(self._entities)), self._locks
            )

    @staticmethod
    def diff(
        a: Mapping[str, Any], b: Mapping[str, Any], ignore: tuple[str, ...] = ()
    ) -> dict[str, Any]:
        """What changed from snapshot ``a`` to ``b``; see :func:`pps_bt.knowledge.snapshot.diff`."""
        return _diff(a, b, ignore)

    def at(self, time_s: float) -> dict[str, Any]:
        """What the store held at ``time_s`` [s] on its clock, as a snapshot (no locks).

        Raises:
            HistoryDisabledError: the store does not keep its history.
        """
        time_s = finite_float(time_s, "at(time_s) [s]")
        with self._locked():
            if not self._history:
                raise HistoryDisabledError(
                    "this OPC does not keep its history; create it with OPC(path, history=True)"
                )
            if self._backend is not None:
                state = self._backend.state_at(float(time_s))
            else:
                assert self._memory_history is not None
                state = self._memory_history.state_at(float(time_s))
            return make_snapshot(float(time_s), state.values(), {})

    def history(self) -> list[ChangeRecord]:
        """Every recorded change, in commit order.

        Raises:
            HistoryDisabledError: the store does not keep its history.
        """
        with self._locked():
            if not self._history:
                raise HistoryDisabledError(
                    "this OPC does not keep its history; create it with OPC(path, history=True)"
                )
            if self._backend is not None:
                return self._backend.records()
            assert self._memory_history is not None
            return self._memory_history.records()

    def export_history(self, path: str | Path) -> int:
        """Write the history as JSON lines to ``path``; returns the number of records."""
        records = self.history()
        try:
            Path(path).write_text(dumps_records(records), encoding="utf-8")
        except OSError as exc:
            raise KnowledgeError(
                f"the history cannot be written to {show(str(path))} ({exc}); give the path "
                "of a file in an existing, writable folder"
            ) from None
        return len(records)

    @classmethod
    def from_snapshot(
        cls,
        snapshot: Mapping[str, Any],
        path: str | Path | None = None,
        history: bool = False,
        clock: Callable[[], float] | None = None,
    ) -> OPC:
        """A store holding exactly a snapshot's entities (same ids, stamps and locks).

        Use it to ask questions of a past state: ``OPC.from_snapshot(opc.at(12.4)).ask(...)``.
        The target database, if given, must hold no entities.

        Raises:
            SnapshotFormatError: the snapshot is malformed: not the documented form, a bad
                or unstamped entity, a name used twice, a relation to an entity it does
                not hold, a lock on one (nothing is created).
        """
        entities = snapshot_entities(snapshot)
        locks = snapshot_locks(snapshot)
        store = cls(path, history=history, clock=clock)
        try:
            if store._entities:
                raise KnowledgeError(
                    f"{show(str(path))} holds entities; restore a snapshot into a new database"
                )
            with store.transaction():
                txn = store._begin()
                for entity in entities:
                    assert entity.id is not None and entity.stamp is not None  # checked above
                    store._remember(txn, entity.id)
                    store._put(entity)
                    txn.ops.append(("added", entity, _NOTHING, entity.stamp))
                store._locks.update(locks)
                top = max([e.id or 0 for e in entities], default=0)
                store._next_id = max(store._next_id, top + 1)
        except BaseException:
            store.close()
            raise
        return store

    def dumps(self) -> str:
        """The snapshot as one JSON line."""
        return json.dumps(self.snapshot(), sort_keys=True)
