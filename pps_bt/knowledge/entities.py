"""The typed items of the OPC: Entity and its kinds Object, Agent, Action and Relation.

Entities are frozen values: the store hands out the stored instance itself, and a change
(:meth:`Entity.evolve`, used by ``OPC.set``) makes a new one. Every field is validated when
the value is built, so a stored entity is always well formed. Positions are in metres in
the robot root frame (iCub convention: x backwards, y to the robot's right, z up);
orientations are unit quaternions ``(w, x, y, z)`` of the entity frame in that frame.

Besides its typed fields, every entity carries free ``properties`` (JSON-like values, see
:mod:`pps_bt.knowledge.properties`). ``id`` and ``stamp`` are filled by the store: a
value you build has ``id=None, stamp=None``; what ``OPC.get`` returns has both.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Literal

from pps_bt.knowledge.errors import EntityValidationError, PropertyTypeError
from pps_bt.knowledge.properties import (
    EMPTY,
    MAX_INT,
    MAX_PROPERTIES,
    MAX_SEQUENCE_LENGTH,
    PropertyValue,
    check_property_name,
    check_text,
    finite_float,
    finite_vector,
    freeze_properties,
    freeze_value,
    show,
    thaw_value,
)

__all__ = [
    "AREAS",
    "BODY_PART_NAMES",
    "Area",
    "KINDS",
    "Stamp",
    "BodyPart",
    "Entity",
    "Object",
    "Agent",
    "Action",
    "Relation",
    "entity_from_json",
]

Area = Literal["human", "robot", "shared", "unreachable"]
AREAS: tuple[str, ...] = ("human", "robot", "shared", "unreachable")
"""Where an object lies with respect to the two partners (thesis §4.2.3)."""

BODY_PART_NAMES: tuple[str, ...] = (
    "head",
    "shoulder_center",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_hand",
    "right_hand",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
"""The skeleton keypoints of thesis §3.2.2 (skeleton3D), as Agent body-part names.

Perception writes these; other identifiers are accepted too (an agent may carry extra
parts), so readers should not assume every agent has all of them.
"""

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}
_ALL_FIELDS: dict[type, tuple[str, ...]] = {}
_META_NAMES = ("kind", "id", "stamp", "properties")


def _field_set(cls: type[Entity]) -> frozenset[str]:
    names = _FIELD_SETS.get(cls)
    if names is None:
        names = _FIELD_SETS[cls] = frozenset((*cls.field_names(), "id", "stamp"))
    return names


_FIELD_SETS: dict[type, frozenset[str]] = {}


def _empty_mapping() -> Mapping[str, Any]:
    return EMPTY


def _check_name(value: Any, where: str) -> str:
    if isinstance(value, str):
        text = check_text(value, where, EntityValidationError)
        if text and text == text.strip() and text.isprintable():
            return text
    raise EntityValidationError(
        f"{where} = {show(value)} is not a usable name; give a non-empty printable string "
        "without leading/trailing spaces"
    )


def _check_unit_interval(value: Any, low: float, high: float, where: str) -> float:
    if type(value) is float and low <= value <= high:  # the usual case (NaN fails here)
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise EntityValidationError(
            f"{where} = {show(value)} is not a number in [{low}, {high}]"
        )
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not low <= number <= high:  # NaN fails too
        raise EntityValidationError(
            f"{where} = {show(value)} is outside [{low}, {high}]; clip or fix it"
        )
    return number


_QUATERNION_TOLERANCE = 1e-12
"""A quaternion whose squared norm is within this of 1 is kept as given: normalising is
then idempotent, so a stored orientation reads back bit for bit."""


def _unit_quaternion(value: Any, where: str) -> tuple[float, ...]:
    q = finite_vector(value, 4, where)
    squared = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    if abs(squared - 1.0) <= _QUATERNION_TOLERANCE:
        return q
    scale = max(abs(c) for c in q)  # scaled first: the squares of 1e200 overflow
    if scale > 0.0:
        scaled = [c / scale for c in q]
        norm = math.sqrt(sum(c * c for c in scaled))
        if scale * norm >= 1e-9:
            return tuple(c / norm for c in scaled)
    raise EntityValidationError(
        f"{where} = {show(value)} has (almost) zero norm; give a unit quaternion (w, x, y, z)"
    )


def _check_bool(value: Any, where: str) -> bool:
    if type(value).__name__ == "bool_":  # numpy bool
        value = bool(value)
    if not isinstance(value, bool):
        raise EntityValidationError(f"{where} = {show(value)} is not True or False")
    return value


def _check_optional_text(value: Any, where: str) -> str | None:
    if value is None:
        return None
    return _check_name(value, where)


@dataclass(frozen=True, slots=True)  # slots: one object per write, not two
class Stamp:
    """When and by whom an entity was last written.

    Attributes:
        time_s: time of the write on the store's clock [s] (simulated time in a run).
        source: who wrote it (``"perception.objects"``, ``"tree"``, ...).
    """

    time_s: float
    source: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", finite_float(self.time_s, "stamp time_s [s]"))
        object.__setattr__(
            self, "source", check_text(self.source, "stamp source", EntityValidationError)
        )


@dataclass(frozen=True)
class BodyPart:
    """One localised part of an agent's body (a skeleton keypoint).

    Attributes:
        position: (3,) centre of the part [m], robot root frame.
        confidence: how much the detector believes it, in [0, 1] (thesis §3.2.2 keeps
            keypoints above 0.7).
    """

    position: Vec3
    confidence: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", finite_vector(self.position, 3, "body part position"))
        object.__setattr__(
            self,
            "confidence",
            _check_unit_interval(self.confidence, 0.0, 1.0, "body part confidence"),
        )

    def __iter__(self) -> Iterator[Any]:
        """``position, confidence = part`` works as with the pair it may be built from."""
        return iter((self.position, self.confidence))


@dataclass(frozen=True, kw_only=True)
class Entity:
    """Anything the robot knows about: the base of every OPC item.

    Attributes:
        name: unique name in the store (``"duck"``, ``"partner"``); relations refer to
            entities by name.
        id: integer id given by the store at ``add`` (``None`` before).
        properties: free extra properties (JSON-like values; see ``properties`` module).
        lifetime_s: the store forgets the entity this long after its last write [s];
            ``None`` keeps it until deleted. Objects that may leave the view get one.
        stamp: time and source of the last write (set by the store).
    """

    kind: ClassVar[str] = "entity"

    name: str = ""
    id: int | None = None
    properties: Mapping[str, PropertyValue] = field(default_factory=_empty_mapping)
    lifetime_s: float | None = None
    stamp: Stamp | None = None

    def __post_init__(self) -> None:
        cls = type(self)
        names = _ALL_FIELDS.get(cls)
        if names is None:
            names = _ALL_FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls))
        for name in names:
            object.__setattr__(self, name, self._checked(name, getattr(self, name)))
        clash = (
            set(self.properties).intersection((*self.field_names(), *_META_NAMES))
            if self.properties
            else ()
        )
        if clash:
            raise EntityValidationError(
                f"properties {sorted(clash)} of {self.kind} {show(self.name)} are typed fields; "
                f"pass them as {type(self).__name__}({sorted(clash)[0]}=...)"
            )

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The typed fields a user may give (all but id, properties and stamp)."""
        names = _FIELD_NAMES.get(cls)
        if names is None:
            names = tuple(
                f.name
                for f in dataclasses.fields(cls)
                if f.name not in ("id", "properties", "stamp")
            )
            _FIELD_NAMES[cls] = names
        return names

    def _normalize(self, name: str, value: Any) -> Any:
        """Validate one field value and return its stored (immutable) form."""
        where = name
        if name == "name":
            return _check_name(value, where)
        if name == "id":
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_INT
            ):
                raise EntityValidationError(
                    f"{where} = {show(value)} is not a positive integer id (at most 2**53)"
                )
            return value if value is None else int(value)
        if name == "properties":
            return freeze_properties(value, self.kind)
        if name == "lifetime_s":
            if value is None:
                return None
            try:
                seconds = finite_float(value, where)
            except EntityValidationError:
                seconds = -1.0
            if seconds <= 0:
                raise EntityValidationError(
                    f"{where} = {show(value)} must be a positive finite time [s]; "
                    "use None to keep forever"
                )
            return seconds
        if name == "stamp":
            if value is not None and not isinstance(value, Stamp):
                raise EntityValidationError(f"{where} = {show(value)} is not a Stamp")
            return value
        raise EntityValidationError(f"{type(self).__name__} has no field {name!r}")

    def _checked(self, name: str, value: Any) -> Any:
        """:meth:`_normalize`, with the entity named in the error message."""
        try:
            return self._normalize(name, value)
        except EntityValidationError as exc:
            raise type(exc)(f"{self.kind} {show(self.name)}: {exc}") from None

    def evolve(self, changes: Mapping[str, Any]) -> Entity:
        """A copy with some fields or free properties changed; only those are revalidated.

        Keys that are typed fields replace them; any other key is a free property, set to
        the value or removed when the value is ``None``.
        """
        return self._evolve(changes, None)

    def _evolve(self, changes: Mapping[str, Any], stamp: Stamp | None) -> Entity:
        """:meth:`evolve`, also setting a store-made ``stamp`` without re-checking it."""
        typed = _field_set(type(self))
        new_props: dict[str, Any] | None = None
        updates: dict[str, Any] = {}
        if stamp is not None:
            updates["stamp"] = stamp
        normalize = self._normalize
        for key, value in changes.items():
            if type(key) is not str:
                key = check_property_name(key, f"{self.kind} field")
            if key in typed:
                try:
                    updates[key] = normalize(key, value)
                except EntityValidationError as exc:
                    raise type(exc)(f"{self.kind} {show(self.name)}: {exc}") from None
            else:
                if new_props is None:
                    new_props = dict(self.properties)
                key = check_property_name(key, f"{self.kind} property")
                if key in _META_NAMES:
                    raise EntityValidationError(
                        f"{key!r} is kept by the store and cannot be a property of "
                        f"{show(self.name)}"
                    )
                if value is None:
                    new_props.pop(key, None)
                else:
                    new_props[key] = freeze_value(value, f"{self.kind}.{key}")
        if new_props is not None:
            if len(new_props) > MAX_PROPERTIES:
                raise PropertyTypeError(
                    f"{self.kind} {show(self.name)} would have {len(new_props)} properties, more "
                    f"than MAX_PROPERTIES = {MAX_PROPERTIES}; group them into mappings"
                )
            updates["properties"] = MappingProxyType(new_props) if new_props else EMPTY
        clone = object.__new__(type(self))
        clone.__dict__.update(self.__dict__)
        clone.__dict__.update(updates)
        return clone

    def to_json(self) -> dict[str, Any]:
        """The plain JSON form (lists, dicts, numbers, strings) of this entity."""
        out: dict[str, Any] = {"kind": self.kind, "id": self.id}
        for name in self.field_names():
            out[name] = self._json_field(name, getattr(self, name))
        out["properties"] = thaw_value(self.properties)
        out["stamp"] = (
            None
            if self.stamp is None
            else {"time_s": self.stamp.time_s, "source": self.stamp.source}
        )
        return out

    def _json_field(self, name: str, value: Any) -> Any:
        return thaw_value(value)

    def query_view(self) -> dict[str, Any]:
        """What a query sees: every field and free property at top level (JSON form)."""
        out = self.to_json()
        extra = out.pop("properties")
        out.update(extra)
        return out

    @classmethod
    def _from_json_fields(cls, data: Mapping[str, Any]) -> dict[str, Any]:
        return {name: data[name] for name in cls.field_names() if name in data}


@dataclass(frozen=True, kw_only=True)
class Object(Entity):
    """A physical object the robot perceives (a toy, a bottle, the table).

    Attributes:
        position: (3,) centre [m], robot root frame; ``None`` while not localised.
        orientation: (4,) unit quaternion (w, x, y, z) of the object frame in the robot
            root frame; normalised at construction.
        dimensions: (3,) extent along the object's axes [m], each >= 0; ``None`` if unknown.
        colour: colour name (``"yellow"``) or ``None``.
        label: recognised class (``"duck"``) or ``None``.
        label_confidence: recogniser confidence in [0, 1].
        valence: θ ∈ [-1, 1], how threatening (< 0) or desirable (> 0) the object is; it
            modulates the PPS (a_m = a·(1 + θ), thesis Eq. 3.1).
        contactable: whether the robot may touch it (thesis Eq. 4.2 then shrinks the PPS
            instead of growing it). False by default: the safer (larger-PPS) choice.
        present: whether the object is currently seen.
        area: where it lies: ``human``, ``robot``, ``shared``, ``unreachable`` or ``None``.
    """

    kind: ClassVar[str] = "object"

    position: Vec3 | None = None
    orientation: Quat = (1.0, 0.0, 0.0, 0.0)
    dimensions: Vec3 | None = None
    colour: str | None = None
    label: str | None = None
    label_confidence: float = 1.0
    valence: float = 0.0
    contactable: bool = False
    present: bool = True
    area: Area | None = None

    def _normalize(self, name: str, value: Any) -> Any:
        where = name
        if name == "position":
            return None if value is None else finite_vector(value, 3, where + " [m]")
        if name == "orientation":
            return _unit_quaternion(value, where + " (w, x, y, z)")
        if name == "dimensions":
            if value is None:
                return None
            dims = finite_vector(value, 3, where + " [m]")
            if min(dims) < 0:
                raise EntityValidationError(
                    f"{where} = {show(value)} has a negative size; sizes are >= 0 [m]"
                )
            return dims
        if name in ("colour", "label"):
            return _check_optional_text(value, where)
        if name == "label_confidence":
            return _check_unit_interval(value, 0.0, 1.0, where)
        if name == "valence":
            return _check_unit_interval(value, -1.0, 1.0, where)
        if name in ("contactable", "present"):
            return _check_bool(value, where)
        if name == "area":
            if value is None:
                return None
            if not isinstance(value, str) or value not in AREAS:
                raise EntityValidationError(
                    f"{where} = {show(value)} is not one of {AREAS} (or None)"
                )
            return AREAS[AREAS.index(value)]  # the plain str, not a subclass equal to it
        return super()._normalize(name, value)


def _body_part(value: Any, where: str) -> BodyPart:
    if isinstance(value, BodyPart):
        return value
    if isinstance(value, Mapping) and set(value) <= {"position", "confidence"}:
        try:
            return BodyPart(**value)
        except TypeError as exc:
            raise EntityValidationError(f"{where} = {show(value)}: {exc}") from None
    if isinstance(value, tuple | list) and len(value) == 2:
        return BodyPart(value[0], value[1])
    raise EntityValidationError(
        f"{where} = {show(value)} is not a body part; give BodyPart(position, confidence) "
        "or a (position, confidence) pair"
    )


@dataclass(frozen=True, kw_only=True)
class Agent(Entity):
    """Something with self-motion: the human partner, the robot itself.

    Attributes:
        body_parts: part name (see :data:`BODY_PART_NAMES`: ``head``, ``shoulder_center``,
            ``left_shoulder``, ``right_hand``, ...) -> :class:`BodyPart` (position [m]
            robot root frame, confidence in [0, 1]). A ``(position, confidence)`` pair is accepted.
        present: whether the agent is currently seen.

    Emotions, beliefs and the like are free properties
    (``properties={"emotions": {"happy": 0.8}}``).
    """

    kind: ClassVar[str] = "agent"

    body_parts: Mapping[str, BodyPart] = field(default_factory=_empty_mapping)
    present: bool = True

    def _normalize(self, name: str, value: Any) -> Any:
        where = name
        if name == "body_parts":
            if not isinstance(value, Mapping):
                raise EntityValidationError(
                    f"{where} = {show(value)} is not a mapping name -> body part"
                )
            if len(value) > MAX_SEQUENCE_LENGTH:
                raise EntityValidationError(
                    f"{where} has {len(value)} parts, more than MAX_SEQUENCE_LENGTH = "
                    f"{MAX_SEQUENCE_LENGTH}"
                )
            parts = {}
            for part, item in value.items():
                part = check_property_name(part, f"{where} key")
                parts[part] = _body_part(item, f"{where}[{part!r}]")
            return MappingProxyType(parts) if parts else EMPTY
        if name == "present":
            return _check_bool(value, where)
        return super()._normalize(name, value)

    def _json_field(self, name: str, value: Any) -> Any:
        if name == "body_parts":
            return {
                part: {"position": list(bp.position), "confidence": bp.confidence}
                for part, bp in value.items()
            }
        return super()._json_field(name, value)


@dataclass(frozen=True, kw_only=True)
class Action(Entity):
    """Something that can be done (``give``, ``take``, ``point``): the verb of relations."""

    kind: ClassVar[str] = "action"


@dataclass(frozen=True, kw_only=True)
class Relation(Entity):
    """A fact linking entities: ``subject verb object`` with optional complements.

    ``Relation(subject="partner", verb="holds", object="duck")``,
    ``Relation(subject="duck", verb="on", object="table1")``,
    ``Relation(subject="robot", verb="gives", object="octopus", place="partner")``.
    Subject, object and place name stored entities (the store checks it); the name
    defaults to ``"subject verb object[ place]"``, so the same fact cannot be stored twice.

    Attributes:
        subject: name of the entity that does or is.
        verb: the relation word (``holds``, ``on``, ``gives``).
        object: name of the entity acted on.
        place: name of a place/recipient entity, or ``None``.
        time_s: when the fact holds or happened [s] on the store's clock, or ``None``.
        manner: free text (``"slowly"``) or ``None``.
    """

    kind: ClassVar[str] = "relation"

    subject: str = ""
    verb: str = ""
    object: str = ""
    place: str | None = None
    time_s: float | None = None
    manner: str | None = None

    def __post_init__(self) -> None:
        if not self.name:  # the terms are checked first, so that an error names them
            for term in ("subject", "verb", "object", "place"):
                object.__setattr__(self, term, self._checked(term, getattr(self, term)))
            parts = [self.subject, self.verb, self.object]
            if self.place is not None:
                parts.append(self.place)
            object.__setattr__(self, "name", " ".join(parts))
        super().__post_init__()

    def referenced(self) -> tuple[str, ...]:
        """Names of the entities this relation needs (subject, object, place)."""
        return (self.subject, self.object) + ((self.place,) if self.place is not None else ())

    def _normalize(self, name: str, value: Any) -> Any:
        where = name
        if name in ("subject", "verb", "object"):
            return _check_name(value, where)
        if name in ("place", "manner"):
            return _check_optional_text(value, where)
        if name == "time_s":
            if value is None:
                return None
            return finite_float(value, where + " [s]")
        return super()._normalize(name, value)


KINDS: dict[str, type[Entity]] = {
    cls.kind: cls for cls in (Entity, Object, Agent, Action, Relation)
}
"""Entity class of each ``kind``."""


def entity_from_json(data: Mapping[str, Any]) -> Entity:
    """Rebuild an entity from :meth:`Entity.to_json` output, validating every field.

    Raises:
        EntityValidationError: unknown kind, unknown field, or a field out of range.
    """
    if not isinstance(data, Mapping):
        raise PropertyTypeError(f"entity JSON {show(data)} is not an object")
    kind = data.get("kind")
    cls = KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise EntityValidationError(
            f"entity kind {show(kind)} is unknown; known kinds: {sorted(KINDS)}"
        )
    allowed = set(cls.field_names()) | {"kind", "id", "properties", "stamp"}
    unknown = set(data) - allowed
    if unknown:
        raise EntityValidationError(
            f"{kind} JSON has unknown fields {sorted(map(show, unknown))}; "
            f"known: {sorted(allowed)}"
        )
    stamp = data.get("stamp")
    if stamp is not None:
        if not isinstance(stamp, Mapping) or set(stamp) != {"time_s", "source"}:
            raise EntityValidationError(
                f"stamp {show(stamp)} is not {{'time_s': s, 'source': str}}"
            )
        stamp = Stamp(stamp["time_s"], stamp["source"])
    return cls(
        id=data.get("id"),
        properties=data.get("properties") or {},
        stamp=stamp,
        **cls._from_json_fields(data),
    )
