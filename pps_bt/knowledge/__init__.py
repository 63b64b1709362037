"""knowledge: the Object Properties Collector (OPC), the robot's working memory (§4.2.3).

Typed entities (:class:`Object`, :class:`Agent`, :class:`Action`, :class:`Relation`) in a
thread-safe store with the OPC verbs (add, get, set, delete, ask, lifetime, locks, change
events), transactions, SQLite persistence with an optional full history, and plain-JSON
snapshots and diffs. Positions are in metres in the robot root frame; times in seconds on
the store clock (simulated time in a run)::

    from pps_bt.knowledge import OPC, Object, Agent, Relation

    opc = OPC("run.db", history=True, clock=sim.time)
    duck = opc.add(Object(name="duck", position=(-0.3, 0.1, 0.05), valence=0.5, lifetime_s=1.0),
                   source="perception")
    opc.add(Agent(name="partner", body_parts={"right_hand": ((-0.5, 0.2, 0.1), 0.9)}))
    opc.add(Relation(subject="partner", verb="holds", object="duck"))
    opc.ask("kind == object and relation(partner, holds, self)")
    opc.at(12.4)  # what the robot believed at t = 12.4 s
"""

from pps_bt.knowledge.entities import (
    AREAS,
    BODY_PART_NAMES,
    KINDS,
    Action,
    Agent,
    Area,
    BodyPart,
    Entity,
    Object,
    Relation,
    Stamp,
    entity_from_json,
)
from pps_bt.knowledge.errors import (
    CorruptDatabaseError,
    DanglingReferenceError,
    DatabaseError,
    DatabaseLockedError,
    DuplicateNameError,
    EntityLockedError,
    EntityValidationError,
    HistoryDisabledError,
    ImmutablePropertyError,
    KnowledgeError,
    PropertyTypeError,
    QuerySyntaxError,
    ReadOnlyError,
    SnapshotFormatError,
    UnknownEntityError,
)
from pps_bt.knowledge.events import Event, EventType
from pps_bt.knowledge.history import ChangeRecord
from pps_bt.knowledge.query import evaluate, parse
from pps_bt.knowledge.snapshot import SNAPSHOT_FORMAT, diff
from pps_bt.knowledge.store import LIFETIME_SOURCE, OPC, Ref

__all__ = [
    "AREAS",
    "BODY_PART_NAMES",
    "KINDS",
    "LIFETIME_SOURCE",
    "SNAPSHOT_FORMAT",
    "OPC",
    "Ref",
    "Action",
    "Agent",
    "Area",
    "BodyPart",
    "ChangeRecord",
    "Entity",
    "Event",
    "EventType",
    "Object",
    "Relation",
    "Stamp",
    "diff",
    "entity_from_json",
    "evaluate",
    "parse",
    "CorruptDatabaseError",
    "DanglingReferenceError",
    "DatabaseError",
    "DatabaseLockedError",
    "DuplicateNameError",
    "EntityLockedError",
    "EntityValidationError",
    "HistoryDisabledError",
    "ImmutablePropertyError",
    "KnowledgeError",
    "PropertyTypeError",
    "QuerySyntaxError",
    "ReadOnlyError",
    "SnapshotFormatError",
    "UnknownEntityError",
]
