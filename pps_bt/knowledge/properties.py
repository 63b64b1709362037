"""The values the OPC can store, in the one canonical form that a reopened store reads back.

Everything that enters the store is checked here (or in :mod:`~pps_bt.knowledge.entities`
with these helpers) and converted to plain Python values whose JSON text decodes to the
same values again, so that what a restart, a snapshot or ``pps-bt opc dump`` reads is
exactly what was written:

* **numbers**: finite ``float`` and ``int`` with ``|n| <= 2**53`` (:data:`MAX_INT`, so a
  float index tells them apart); NumPy scalars are converted; ``bool`` stays ``bool``;
* **text**: plain ``str`` (subclasses such as ``numpy.str_`` or a ``str`` enum are
  converted), at most :data:`MAX_TEXT_LENGTH` characters, encodable as UTF-8 (a lone
  surrogate, as ``os.fsdecode`` makes of a non-UTF-8 file name, is refused);
* **free properties** (JSON-like values): ``None``, ``bool``, numbers, text, sequences
  (kept as tuples, at most :data:`MAX_SEQUENCE_LENGTH` items; NumPy arrays are accepted)
  and mappings from identifier keys (kept read-only, at most :data:`MAX_SEQUENCE_LENGTH`
  entries), nested at most :data:`MAX_DEPTH` containers deep and holding at most
  :data:`MAX_ITEMS` values in all; at most :data:`MAX_PROPERTIES` per entity.

Anything else (objects, sets, bytes, NaN, infinities, values beyond a limit) is refused
with :class:`PropertyTypeError` (free properties) or :class:`EntityValidationError`
(typed fields), whose message names the field and the limit.

Property *names* are identifiers (``[A-Za-z_][A-Za-z0-9_]*``) so that a query can name
them, and none of the query keywords (:data:`RESERVED_NAMES`).
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, Union

import numpy as np

from pps_bt.knowledge.errors import EntityValidationError, PropertyTypeError

__all__ = [
    "PropertyValue",
    "EMPTY",
    "MAX_SEQUENCE_LENGTH",
    "MAX_DEPTH",
    "MAX_ITEMS",
    "MAX_PROPERTIES",
    "MAX_TEXT_LENGTH",
    "MAX_INT",
    "RESERVED_NAMES",
    "is_identifier",
    "check_property_name",
    "check_text",
    "finite_float",
    "freeze_value",
    "freeze_properties",
    "thaw_value",
    "finite_vector",
    "show",
]

PropertyValue = Union[  # noqa: UP007 - recursive alias needs the string form
    None, bool, int, float, str, tuple["PropertyValue", ...], Mapping[str, "PropertyValue"]
]

MAX_SEQUENCE_LENGTH = 64
"""Most items of one sequence (or entries of one mapping); bulk data belongs in bags."""

MAX_DEPTH = 16
"""Most containers (sequences, mappings) nested inside one another in a property value."""

MAX_ITEMS = 1024
"""Most values (containers and scalars together) in one property value."""

MAX_PROPERTIES = 128
"""Most free properties of one entity."""

MAX_TEXT_LENGTH = 4096
"""Most characters of any stored string: names, labels, sources, keys, property values."""

MAX_INT = 2**53
"""Largest magnitude of an ``int`` property: beyond it a float index could not tell values apart."""

EMPTY: Mapping[str, Any] = MappingProxyType({})
"""The empty read-only mapping, shared by every entity without properties (one object for
all of them instead of two each: fewer objects for Python's garbage collector to visit)."""

RESERVED_NAMES: frozenset[str] = frozenset(
    {"and", "or", "not", "has", "relation", "true", "false", "null", "self", "source"}
)
"""Words of the query grammar (and the ``source`` keyword of the write verbs)."""

_SEQUENCE_TYPES = (tuple, list, np.ndarray)
_SCALAR_TYPES = frozenset({type(None), bool, int, float, str})
_NUMBER_TYPES = frozenset({float, int, np.float64, np.float32, np.int64, np.int32})
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

_REPR = reprlib.Repr()
_REPR.maxstring = 60
_REPR.maxother = 60
_REPR.maxlevel = 3


def show(value: Any) -> str:
    """A short ``repr`` of ``value`` for error messages (safe on huge or deep values)."""
    try:
        return _REPR.repr(value)
    except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
        return f"<{type(value).__name__} object>"


def is_identifier(text: str) -> bool:
    """Whether ``text`` can be a property name or a bare word in a query."""
    return bool(_IDENTIFIER.match(text))


def check_text(
    value: Any, where: str, error: type[EntityValidationError] = PropertyTypeError
) -> str:
    """``value`` as a plain ``str`` the OPC can store, else ``error`` naming ``where``.

    A ``str`` subclass (``numpy.str_``, a ``str`` enum) becomes the plain string it holds.

    Raises:
        error: not a string, longer than :data:`MAX_TEXT_LENGTH`, or not encodable as
            UTF-8 (a lone surrogate).
    """
    if not isinstance(value, str):
        raise error(f"{where} = {show(value)} is not a string")
    # the plain text of a numpy.str_ or a str enum (str() of an enum is its member name)
    text: str = value if type(value) is str else str.__str__(value)
    if len(text) > MAX_TEXT_LENGTH:
        raise error(
            f"{where} is a string of {len(text)} characters, more than the limit "
            f"MAX_TEXT_LENGTH = {MAX_TEXT_LENGTH}; keep long text out of the OPC"
        )
    if not text.isascii():
        try:
            text.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise error(
                f"{where} = {show(text)} holds {text[exc.start]!r} at index {exc.start}, "
                "which UTF-8 cannot encode (a lone surrogate, e.g. from os.fsdecode of a "
                "non-UTF-8 name); decode such bytes with errors='replace'"
            ) from None
    return text


def check_property_name(name: object, where: str = "property") -> str:
    """``name`` as a plain ``str`` if it is a usable property name, else EntityValidationError."""
    if type(name) is not str:
        if not isinstance(name, str):
            raise EntityValidationError(
                f"{where} name {show(name)} is not a string; use an identifier"
            )
        name = str.__str__(name)
    if len(name) > MAX_TEXT_LENGTH:
        raise EntityValidationError(
            f"{where} name {show(name)} is {len(name)} characters long, more than "
            f"MAX_TEXT_LENGTH = {MAX_TEXT_LENGTH}"
        )
    if not is_identifier(name):
        raise EntityValidationError(
            f"{where} name {show(name)} is not an identifier; use letters, digits and '_' "
            "(not starting with a digit) so queries can name it"
        )
    if name in RESERVED_NAMES:
        raise EntityValidationError(
            f"{where} name {name!r} is a reserved query word; pick another name "
            f"(reserved: {sorted(RESERVED_NAMES)})"
        )
    return name


def finite_float(
    value: Any, where: str, error: type[EntityValidationError] = EntityValidationError
) -> float:
    """``value`` as a finite ``float`` (ints and NumPy numbers accepted, bools not)."""
    if type(value) is float and value - value == 0.0:  # finite float: the usual case
        return value
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | float | np.integer | np.floating
    ):
        raise error(f"{where} = {show(value)} is not a number")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise error(f"{where} = {show(value)} is not finite; give a finite number")
    return number


def freeze_value(value: Any, where: str) -> PropertyValue:
    """The canonical, immutable copy of ``value`` if the OPC can store it.

    Args:
        value: the value to check.
        where: a dotted path naming the value in error messages (``"object.size[2]"``).

    Raises:
        PropertyTypeError: the value (or something inside it) has an unsupported type,
            is a NaN/infinite float, an oversized int or string, or goes beyond
            :data:`MAX_SEQUENCE_LENGTH`, :data:`MAX_DEPTH` or :data:`MAX_ITEMS`.
    """
    kind = type(value)
    if kind is float:
        if value - value == 0.0:
            return value  # type: ignore[no-any-return]
    elif kind is str:
        if value.isascii() and len(value) <= MAX_TEXT_LENGTH:
            return value  # type: ignore[no-any-return]
    elif value is None or kind is bool:
        return value  # type: ignore[no-any-return]
    elif kind is int and -MAX_INT <= value <= MAX_INT:
        return value  # type: ignore[no-any-return]
    return _freeze(value, where, 0, [MAX_ITEMS])


def _freeze(value: Any, where: str, depth: int, budget: list[int]) -> PropertyValue:
    """:func:`freeze_value` at nesting ``depth``; ``budget[0]``: values still allowed."""
    budget[0] -= 1
    if budget[0] < 0:
        raise PropertyTypeError(
            f"{where}: the property value holds more than MAX_ITEMS = {MAX_ITEMS} values; "
            "keep bulk data out of the OPC (record it in a bag)"
        )
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return check_text(value, where)
    if isinstance(value, int):
        if abs(value) > MAX_INT:
            raise PropertyTypeError(
                f"{where} = {show(value)} is beyond +-2**53 (MAX_INT); store it as a string "
                "or a float"
            )
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise PropertyTypeError(f"{where} = {value} is not finite; give a finite number")
        return float(value)
    if isinstance(value, np.generic) and not isinstance(value, np.ndarray):
        item = value.item()
        if isinstance(item, np.generic):  # long double, and the like: no Python equivalent
            raise PropertyTypeError(
                f"{where} = {show(value)} has type {type(value).__name__}, which has no plain "
                "Python value; convert it to float or int"
            )
        budget[0] += 1
        return _freeze(item, where, depth, budget)
    if isinstance(value, Mapping | list | tuple | np.ndarray):
        if depth >= MAX_DEPTH:
            raise PropertyTypeError(
                f"{where} is nested more than MAX_DEPTH = {MAX_DEPTH} containers deep; "
                "flatten the value"
            )
        if isinstance(value, np.ndarray):
            if value.ndim == 0:
                budget[0] += 1
                return _freeze(value[()], where, depth, budget)
            if value.size > MAX_ITEMS:
                raise PropertyTypeError(
                    f"{where} is an array of {value.size} values, more than MAX_ITEMS = "
                    f"{MAX_ITEMS}; keep bulk data out of the OPC (record it in a bag)"
                )
            value = value.tolist()
        if len(value) > MAX_SEQUENCE_LENGTH:
            raise PropertyTypeError(
                f"{where} has {len(value)} items, more than MAX_SEQUENCE_LENGTH = "
                f"{MAX_SEQUENCE_LENGTH}; keep bulk data out of the OPC (record it in a bag)"
            )
        if isinstance(value, Mapping):
            frozen: dict[str, PropertyValue] = {}
            for key, item in value.items():
                key = check_property_name(key, f"{where} key")
                frozen[key] = _freeze(item, f"{where}.{key}", depth + 1, budget)
            return MappingProxyType(frozen) if frozen else EMPTY
        return tuple(
            _freeze(item, f"{where}[{i}]", depth + 1, budget) for i, item in enumerate(value)
        )
    raise PropertyTypeError(
        f"{where} = {show(value)} has type {type(value).__name__}, which the OPC cannot "
        "store; use None, bool, int, float, str, a list/tuple or a dict of those"
    )


def freeze_properties(
    properties: Mapping[str, Any] | None, where: str
) -> Mapping[str, PropertyValue]:
    """A read-only, validated copy of a free-property mapping (``None`` -> empty)."""
    if properties is None or properties is EMPTY:
        return EMPTY
    if not isinstance(properties, Mapping):
        raise PropertyTypeError(
            f"{where}.properties = {show(properties)} is not a mapping; pass a dict "
            "name -> value"
        )
    if len(properties) > MAX_PROPERTIES:
        raise PropertyTypeError(
            f"{where}.properties has {len(properties)} entries, more than MAX_PROPERTIES = "
            f"{MAX_PROPERTIES}; group them into mappings or keep them out of the OPC"
        )
    out: dict[str, PropertyValue] = {}
    for key, value in properties.items():
        key = check_property_name(key, f"{where} property")
        out[key] = freeze_value(value, f"{where}.{key}")
    return MappingProxyType(out) if out else EMPTY


def thaw_value(value: Any) -> Any:
    """The plain JSON form of a frozen value (tuples -> lists, mappings -> dicts)."""
    kind = type(value)
    if kind in _SCALAR_TYPES:
        return value
    if kind is tuple:
        if _SCALAR_TYPES.issuperset(map(type, value)):
            return list(value)
        return [thaw_value(item) for item in value]
    if kind is MappingProxyType:
        return {key: thaw_value(item) for key, item in value.items()}
    if isinstance(value, Mapping):
        return {key: thaw_value(item) for key, item in value.items()}
    if isinstance(value, tuple | list):
        return [thaw_value(item) for item in value]
    return value


def finite_vector(value: Any, size: int, where: str) -> tuple[float, ...]:
    """``value`` as a tuple of ``size`` finite floats, or EntityValidationError naming it."""
    if (
        type(value) in _SEQUENCE_TYPES
        and len(value) == size
        and _NUMBER_TYPES.issuperset(map(type, value))
    ):
        try:
            fast = tuple(map(float, value))
        except OverflowError:  # an int beyond the float range: the slow path names it
            fast = (math.nan,)
        if math.isfinite(sum(fast)):  # NaN and inf propagate; an overflow takes the slow path
            return fast
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise EntityValidationError(
            f"{where} = {show(value)} is not a sequence of {size} numbers; pass e.g. a tuple"
        )
    if len(value) != size:
        raise EntityValidationError(
            f"{where} = {show(value)} has {len(value)} items; it needs {size}"
        )
    out = []
    for item in value:
        if isinstance(item, bool | np.bool_) or not isinstance(
            item, int | float | np.integer | np.floating
        ):
            raise EntityValidationError(
                f"{where} = {show(value)} holds {show(item)}, which is not a number"
            )
        try:
            number = float(item)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise EntityValidationError(
                f"{where} = {show(value)} is not finite; give finite numbers (measure again "
                "or drop it)"
            )
        out.append(number)
    return tuple(out)
