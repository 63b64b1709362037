"""The handover region and what the handover skills read of the partner from the OPC.

Shared by :mod:`pps_bt.skills.give` (offer, release) and :mod:`pps_bt.skills.receive`
(take):

* :class:`HandoverRegion`: where a robot hand meets a partner's hand, one ball per arm in
  the robot root frame (x backwards, y to the robot's right, z up) [m]. An offer goes to
  the point of the ball nearest the partner's hand; an object in the partner's hand is
  taken when it lies within the ball grown by ``take_margin_m``.
* :func:`grips`: whether the robot's own hand holds something, judged against the curl an
  *empty* hand reaches at the same closure (:func:`empty_curl`): a hand closed to 0.75
  curls to 0.85 on nothing, short of :attr:`HandSense.empty_curl` (0.93), so a dropped
  object is only noticed with the closure known.
* :func:`part_position`, :func:`object_position`, :func:`holds`: one OPC read each, every
  control period (the OPC is what perception wrote: the partner's hands and the object
  move). They accept any store with ``in``, ``get(name)`` and ``relations()`` (the
  :class:`pps_bt.knowledge.OPC`); an absent entity, one marked not ``present`` or one
  without a position reads as None.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pps_bt.robot import Side
from pps_bt.skills.hand_sense import HandFeel, HandSense
from pps_bt.skills.skill import SkillGoalError

__all__ = ["EMPTY_CURL", "HandoverRegion", "empty_curl", "grips", "holds", "object_position",
           "part_position"]

EMPTY_CURL: tuple[tuple[float, float], ...] = (
    (0.0, 0.026), (0.2, 0.134), (0.3, 0.252), (0.4, 0.39), (0.5, 0.533), (0.6, 0.671),
    (0.7, 0.796), (0.75, 0.85), (0.8, 0.9), (0.85, 0.937), (0.9, 0.972), (1.0, 0.985))
"""(closure, curl) of an empty hand: :class:`HandSense` curl 0.8 s after the closure
command, measured on the simulated iCub right hand (:mod:`pps_bt.sim.hand`) at rest."""


def empty_curl(closure: float) -> float:
    """The finger curl of an empty hand closed to ``closure`` in [0, 1] (interpolated in
    :data:`EMPTY_CURL`)."""
    c, k = zip(*EMPTY_CURL, strict=True)
    return float(np.interp(float(closure), c, k))


def grips(feel: HandFeel, sense: HandSense, closure: float | None, open_curl: float = 0.3,
          margin: float = 0.08, palm_pressure: float = 0.05) -> bool:
    """Whether the fingers are stopped on something: curl ``margin`` short of what an
    empty hand reaches at ``closure`` (None: the closure is unknown, only
    :attr:`HandSense.empty_curl` bounds it), and either at least ``open_curl`` or the palm
    pressed over ``palm_pressure`` (a wide object, the bottle from the side, stops the
    fingers at a curl of 0.2-0.3 against the palm)."""
    top = sense.empty_curl if closure is None else min(sense.empty_curl,
                                                       empty_curl(closure) - margin)
    return (open_curl <= feel.curl or feel.palm_pressure > palm_pressure) and feel.curl < top


def _vec3(value: Iterable[float], what: str) -> tuple[float, float, float]:
    v = np.asarray(list(value), dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise SkillGoalError(f"{what} must be 3 finite numbers [m], got {value!r}")
    return float(v[0]), float(v[1]), float(v[2])


@dataclass(frozen=True)
class HandoverRegion:
    """Where the robot's hands meet a partner's hand (balls in the root frame).

    The default centres are the handover point of the simulated partner (in front of the
    robot's chest, 12 cm to the side of the arm), which the iCub's arm reaches with the
    side grasp of :mod:`pps_bt.demo` (palm facing inwards).

    Attributes:
        center_right: (3,) centre of the right arm's ball [m].
        center_left: (3,) centre of the left arm's ball (the right one mirrored) [m].
        radius_m: radius of both balls [m].
        take_margin_m: an object further than this outside the ball is out of the
            robot's reach for a take [m].
    """

    center_right: tuple[float, float, float] = (-0.40, 0.12, 0.10)
    center_left: tuple[float, float, float] = (-0.40, -0.12, 0.10)
    radius_m: float = 0.08
    take_margin_m: float = 0.12

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_right", _vec3(self.center_right, "center_right"))
        object.__setattr__(self, "center_left", _vec3(self.center_left, "center_left"))
        for name in ("radius_m", "take_margin_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise SkillGoalError(f"HandoverRegion.{name} must be finite and >= 0, got {v}")

    def center(self, side: Side) -> np.ndarray:
        """(3,) the ball centre of arm ``side`` [m]."""
        return np.array(self.center_right if side == "right" else self.center_left)

    def nearest(self, side: Side, p_root: np.ndarray) -> np.ndarray:
        """(3,) the point of arm ``side``'s ball nearest ``p_root`` (3,) [m] (itself when
        inside)."""
        c = self.center(side)
        d = np.asarray(p_root, dtype=float) - c
        n = float(np.linalg.norm(d))
        out: np.ndarray = c + d if n <= self.radius_m else c + d * (self.radius_m / n)
        return out

    def outside_m(self, side: Side, p_root: np.ndarray) -> float:
        """How far ``p_root`` (3,) lies outside arm ``side``'s ball [m] (0 inside)."""
        d = float(np.linalg.norm(np.asarray(p_root, dtype=float) - self.center(side)))
        return max(d - self.radius_m, 0.0)


def _entity(opc: Any, name: str) -> Any:
    if opc is None or name not in opc:
        return None
    entity = opc.get(name)
    return entity if getattr(entity, "present", True) is not False else None


def part_position(opc: Any, agent: str, part: str) -> np.ndarray | None:
    """(3,) position of ``agent``'s body part ``part`` [m], or None when unknown."""
    person = _entity(opc, agent)
    parts = getattr(person, "body_parts", None)
    if not parts or part not in parts:
        return None
    p = np.asarray(parts[part].position, dtype=float)
    return p if p.shape == (3,) and np.isfinite(p).all() else None


def object_position(opc: Any, name: str) -> np.ndarray | None:
    """(3,) position of the object ``name`` [m], or None when unknown or not seen."""
    obj = _entity(opc, name)
    pos = getattr(obj, "position", None)
    if pos is None:
        return None
    p = np.asarray(pos, dtype=float)
    return p if p.shape == (3,) and np.isfinite(p).all() else None


def holds(opc: Any, holder: str, obj: str) -> bool:
    """Whether the OPC says ``holder`` (an agent) holds ``obj``: the object's ``holder``
    property (``"partner/right_hand"``, as perception writes it) names it, or a
    ``holds`` relation ``(holder, holds, obj)`` exists."""
    if opc is None:
        return False
    thing = _entity(opc, obj)
    who = getattr(thing, "properties", {}).get("holder") if thing is not None else None
    if isinstance(who, str) and (who == holder or who.startswith(holder + "/")):
        return True
    relations = getattr(opc, "relations", None)
    if relations is None:
        return False
    return any(r.subject == holder and r.verb == "holds" and r.object == obj
               for r in relations())
