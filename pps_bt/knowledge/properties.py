"""Property values: what the OPC can store, frozen so that stored entities never change.

A property value is JSON-like: ``None``, ``bool``, ``int`` (|n| <= 2**53, so it survives a
round trip through a float), finite ``float``, ``str``, a sequence of values (kept as a
tuple, at most :data:`MAX_SEQUENCE_LENGTH` items; NumPy arrays are accepted) or a mapping
from identifier keys to values (kept as a read-only mapping). Anything else (objects,
sets, bytes, NaN, infinities) is refused with :class:`PropertyTypeError`, because it could
not be persisted, compared in a query, or exported as plain JSON.

Property *names* are identifiers (``[A-Za-z_][A-Za-z0-9_]*``) so that a query can name
them, and none of the query keywords (:data:`RESERVED_NAMES`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, Union

import numpy as np

from pps_bt.knowledge.errors import EntityValidationError, PropertyTypeError

__all__ = [
    "PropertyValue",
    "MAX_SEQUENCE_LENGTH",
    "MAX_INT",
    "RESERVED_NAMES",
    "is_identifier",
    "check_property_name",
    "freeze_value",
    "freeze_properties",
    "thaw_value",
    "finite_vector",
]

PropertyValue = Union[  # noqa: UP007 - recursive alias needs the string form
    None, bool, int, float, str, tuple["PropertyValue", ...], Mapping[str, "PropertyValue"]
]

MAX_SEQUENCE_LENGTH = 64
"""Longest sequence a property may hold; bulk data (point clouds, images) belongs in bags."""

MAX_INT = 2**53
"""Largest magnitude of an ``int`` property: beyond it a float index could not tell values apart."""

RESERVED_NAMES: frozenset[str] = frozenset(
    {"and", "or", "not", "has", "relation", "true", "false", "null", "self", "source"}
)
"""Words of the query grammar (and the ``source`` keyword of the write verbs)."""

_SEQUENCE_TYPES = (tuple, list, np.ndarray)
_SCALAR_TYPES = frozenset({type(None), bool, int, float, str})
_NUMBER_TYPES = frozenset({float, int, np.float64, np.float32, np.int64, np.int32})
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def is_identifier(text: str) -> bool:
    """Whether ``text`` can be a property name or a bare word in a query."""
    return bool(_IDENTIFIER.match(text))


def check_property_name(name: object, where: str = "property") -> str:
    """Return ``name`` if it is a usable property name, else raise EntityValidationError."""
    if not isinstance(name, str) or not is_identifier(name):
        raise EntityValidationError(
            f"{where} name {name!r} is not an identifier; use letters, digits and '_' "
            "(not starting with a digit) so queries can name it"
        )
    if name in RESERVED_NAMES:
        raise EntityValidationError(
            f"{where} name {name!r} is a reserved query word; pick another name "
            f"(reserved: {sorted(RESERVED_NAMES)})"
        )
    return name


def freeze_value(value: Any, where: str) -> PropertyValue:
    """An immutable copy of ``value`` if the OPC can store it.

    Args:
        value: the value to check.
        where: a dotted path naming the value in error messages (``"duck.size[2]"``).

    Raises:
        PropertyTypeError: the value (or something inside it) has an unsupported type,
            or is a NaN/infinite float, an oversized int, or an oversized sequence.
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        if abs(value) > MAX_INT:
            raise PropertyTypeError(
                f"{where} = {value} is beyond +-2**53; store it as a string or a float"
            )
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise PropertyTypeError(f"{where} = {value} is not finite; give a finite number")
        return float(value)
    if isinstance(value, np.generic):
        return freeze_value(value.item(), where)
    if isinstance(value, np.ndarray):
        return freeze_value(value.tolist(), where)
    if isinstance(value, Mapping):
        frozen: dict[str, PropertyValue] = {}
        for key, item in value.items():
            check_property_name(key, f"{where} key")
            frozen[key] = freeze_value(item, f"{where}.{key}")
        return MappingProxyType(frozen)
    if isinstance(value, list | tuple):
        if len(value) > MAX_SEQUENCE_LENGTH:
            raise PropertyTypeError(
                f"{where} has {len(value)} items, more than {MAX_SEQUENCE_LENGTH}; "
                "keep bulk data out of the OPC (record it in a bag)"
            )
        return tuple(freeze_value(item, f"{where}[{i}]") for i, item in enumerate(value))
    raise PropertyTypeError(
        f"{where} = {value!r} has type {type(value).__name__}, which the OPC cannot store; "
        "use None, bool, int, float, str, a list/tuple or a dict of those"
    )


def freeze_properties(
    properties: Mapping[str, Any] | None, where: str
) -> Mapping[str, PropertyValue]:
    """A read-only, validated copy of a free-property mapping (``None`` -> empty)."""
    if properties is None:
        return MappingProxyType({})
    if not isinstance(properties, Mapping):
        raise PropertyTypeError(
            f"{where}.properties = {properties!r} is not a mapping; pass a dict name -> value"
        )
    out: dict[str, PropertyValue] = {}
    for key, value in properties.items():
        check_property_name(key, f"{where} property")
        out[key] = freeze_value(value, f"{where}.{key}")
    return MappingProxyType(out)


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
        fast = tuple(map(float, value))
        if math.isfinite(sum(fast)):  # NaN and inf propagate; an overflow takes the slow path
            return fast
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise EntityValidationError(
            f"{where} = {value!r} is not a sequence of {size} numbers; pass e.g. a tuple"
        )
    if len(value) != size:
        raise EntityValidationError(f"{where} = {value!r} has {len(value)} items; it needs {size}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int | float | np.integer | np.floating):
            raise EntityValidationError(
                f"{where} = {value!r} holds {item!r}, which is not a number"
            )
        number = float(item)
        if not math.isfinite(number):
            raise EntityValidationError(
                f"{where} = {value!r} is not finite; give finite numbers (measure again or drop it)"
            )
        out.append(number)
    return tuple(out)
