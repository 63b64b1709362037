"""PPS stimuli from the OPC (the robot's working memory, :mod:`pps_bt.knowledge`).

Every body part of every agent the OPC holds (apart from the robot itself) and every
present object becomes a :class:`Stimulus` sphere with its valence and contactable flag
(thesis §3.2.2, §4.2.3-4.2.4). The OPC is read by duck typing, so any store offering the
same shape works:

* ``opc.agents()``: items with ``name``, ``body_parts`` (part name -> an item with
  ``position`` and ``confidence``, as :class:`pps_bt.knowledge.BodyPart`, or a
  ``(position, confidence)`` pair; position (3,) in the robot root frame [m]) and
  ``valence`` (one θ for the whole agent, or part name -> θ; in :mod:`pps_bt.knowledge`
  a free property); optional ``contactable`` (a bool, part name -> bool, or a collection
  of contactable part names) and ``present``.
* ``opc.objects()``: items with ``name``, ``position`` (3,) [m], ``dimensions`` (3,) [m],
  ``valence``, ``contactable``, ``present`` (absent reads True) and optionally
  ``velocity`` (3,) [m/s].

A property may also sit in an item's ``properties`` mapping. A missing valence is an
error (:class:`StimulusError`): PPS never treats what it cannot read as harmless (pass
``default_agent_valence`` to accept agents the perception wrote without one). A missing
``contactable`` reads False, the safe side of Eq. 4.2 (the valence can then only enlarge
the margin). An object without a position is not localised yet and gives no stimulus;
one without dimensions gets :data:`DEFAULT_OBJECT_RADIUS_M`.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

import numpy as np

from pps_bt.pps.errors import StimulusError
from pps_bt.pps.stimulus import Stimulus

__all__ = [
    "DEFAULT_BODY_PART_RADIUS_M",
    "DEFAULT_OBJECT_RADIUS_M",
    "BODY_PART_RADII_M",
    "body_part_radius",
    "object_radius",
    "stimuli_from_opc",
]

# Thesis §3.2.2/§3.2.3 (skeleton3D): body parts enter PPS as spheres of radius 0.035 m;
# Fig. 3.3's reading "from the RF origin to the centre of a hand" uses that radius.
DEFAULT_BODY_PART_RADIUS_M = 0.035
# Keyword in a body-part name -> sphere radius [m]. The head is our addition: a sphere
# enclosing an adult head is ~0.1 m in radius (head breadth ~0.15 m, length ~0.19-0.20 m in
# adult anthropometric surveys); 0.035 m would let the arm pass a hand's width from a face.
BODY_PART_RADII_M: Mapping[str, float] = {
    "head": 0.10,
    "hand": DEFAULT_BODY_PART_RADIUS_M,
}

# Objects of unknown size: a sphere of 5 cm radius encloses the thesis' hand-held toys and
# bottles seen end-on (octopus, duck, ladybug: ~10 cm across).
DEFAULT_OBJECT_RADIUS_M = 0.05

_MISSING = object()


def body_part_radius(part: str, radii: Mapping[str, float] | None = None) -> float:
    """Sphere radius [m] of a human body part: exact name in ``radii``, else the first
    keyword of ``radii`` contained in the name, else :data:`DEFAULT_BODY_PART_RADIUS_M`."""
    table = BODY_PART_RADII_M if radii is None else radii
    if part in table:
        return float(table[part])
    lowered = part.lower()
    for keyword, radius in table.items():
        if keyword in lowered:
            return float(radius)
    return DEFAULT_BODY_PART_RADIUS_M


def object_radius(dimensions: Any) -> float:
    """Radius [m] of the sphere that encloses a box of ``dimensions`` (3,) [m]: half its
    diagonal (conservative: the whole object stays inside the stimulus)."""
    d = np.asarray(dimensions, dtype=float)
    if d.shape != (3,) or not np.isfinite(d).all() or (d < 0).any():
        raise StimulusError(
            f"object dimensions must be 3 finite sizes >= 0 [m], got {dimensions!r}"
        )
    return 0.5 * float(np.linalg.norm(d))


def _get(item: Any, key: str, default: Any = _MISSING) -> Any:
    value = getattr(item, key, _MISSING)
    if value is _MISSING:
        props = getattr(item, "properties", None)
        if isinstance(props, Mapping):
            value = props.get(key, _MISSING)
    if value is _MISSING:
        if default is _MISSING:
            raise StimulusError(
                f"OPC item {getattr(item, 'name', item)!r} has no {key!r}; PPS cannot judge a "
                f"stimulus without it: set {key!r} on the item"
            )
        return default
    return value


def _per_part(value: Any, part: str, agent: str, key: str) -> Any:
    if isinstance(value, Mapping):
        if part not in value:
            raise StimulusError(
                f"agent {agent!r}: {key} names parts {sorted(value)} but not {part!r}; give every "
                f"body part a {key} or one {key} for the whole agent"
            )
        return value[part]
    return value


def _part_entry(entry: Any, agent: str, part: str) -> tuple[Any, float]:
    """(position, confidence) of a body-part entry: an item with those attributes or a pair."""
    if hasattr(entry, "position"):
        return entry.position, float(getattr(entry, "confidence", 1.0))
    try:
        position, confidence = entry
        return position, float(confidence)
    except (TypeError, ValueError):
        raise StimulusError(
            f"agent {agent!r} part {part!r}: expected (position, confidence), got {entry!r}"
        ) from None


def _contactable(value: Any, part: str) -> bool:
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, Mapping):
        return bool(value.get(part, False))
    if isinstance(value, Collection) and not isinstance(value, str):
        return part in value
    raise StimulusError(
        f"contactable must be a bool, a part -> bool map or a set of parts, got {value!r}"
    )


def stimuli_from_opc(
    opc: Any,
    radii: Mapping[str, float] | None = None,
    exclude_agents: Collection[str] = ("icub",),
    min_confidence: float = 0.0,
    default_agent_valence: float | None = None,
) -> tuple[Stimulus, ...]:
    """Every human body part and present object of the OPC as a PPS stimulus.

    Args:
        opc: a store with ``agents()`` and ``objects()`` (see the module docstring).
        radii: body-part radii [m] by name or keyword (:data:`BODY_PART_RADII_M` if None).
        exclude_agents: agent names that are not stimuli (the robot itself).
        min_confidence: body parts whose detection confidence is below this are skipped
            (perception already drops keypoints under 0.7, so by default all are kept).
        default_agent_valence: θ for agents that carry no valence; ``None`` (default)
            rejects them.

    Returns:
        Agents' parts first (named ``"agent/part"``), then objects, in the OPC's order.

    Raises:
        StimulusError: an item lacks a position or valence, or holds a bad value.
    """
    out: list[Stimulus] = []
    for agent in opc.agents():
        name = str(_get(agent, "name"))
        if name in exclude_agents or _get(agent, "present", True) is False:
            continue
        parts = _get(agent, "body_parts")
        if not isinstance(parts, Mapping):
            raise StimulusError(
                f"agent {name!r}: body_parts must map part -> (position, confidence)"
            )
        if default_agent_valence is None:
            valence = _get(agent, "valence")
        else:
            valence = _get(agent, "valence", default_agent_valence)
        contactable = _get(agent, "contactable", False)
        for part, entry in parts.items():
            position, confidence = _part_entry(entry, name, part)
            if confidence < min_confidence:
                continue
            out.append(Stimulus(
                name=f"{name}/{part}",
                p_root=position,
                radius=body_part_radius(str(part), radii),
                valence=_per_part(valence, part, name, "valence"),
                contactable=_contactable(contactable, part),
            ))
    for obj in opc.objects():
        name = str(_get(obj, "name"))
        position = _get(obj, "position")
        if _get(obj, "present", True) is False or position is None:
            continue
        velocity = _get(obj, "velocity", None)
        dimensions = _get(obj, "dimensions", None)
        out.append(Stimulus(
            name=name,
            p_root=position,
            radius=DEFAULT_OBJECT_RADIUS_M if dimensions is None else object_radius(dimensions),
            valence=_get(obj, "valence"),
            contactable=_contactable(_get(obj, "contactable", False), name),
            v_root=velocity,
        ))
    return tuple(out)
