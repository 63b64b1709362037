"""Conditions on the OPC: one tick, SUCCESS or FAILURE, never RUNNING, never blocking.

Names and areas are templates filled from the task parameters (``"{object}"``). An
object is found by its OPC name or by its recognised ``label``. Wrap a condition in
:func:`~pps_bt.behaviors.idioms.wait_until` to wait for it (with a timeout).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pps_bt.behaviors.base import ContextBehaviour, Status
from pps_bt.behaviors.params import fill
from pps_bt.knowledge import OPC, Agent, Object

__all__ = [
    "HANDS",
    "HOLDING",
    "NoteHolding",
    "held_objects",
    "ObjectHeldBy",
    "ObjectInArea",
    "ObjectPresent",
    "PartnerHandInReach",
    "PartnerHolding",
    "PartnerPresent",
    "Reach",
    "find_object",
    "holding_hand",
    "hand_in_reach",
    "partner",
]

HANDS: tuple[str, ...] = ("right_hand", "left_hand")
"""The partner's hands (body-part names as perception writes them)."""


@dataclass(frozen=True)
class Reach:
    """Where the robot can meet a partner's hand: a ball in the robot root frame.

    Attributes:
        center_root: (3,) centre [m] (in front of the robot's chest: x is backwards).
        radius_m: its radius [m].
    """

    center_root: tuple[float, float, float] = (-0.30, 0.0, 0.15)
    radius_m: float = 0.35


def _plain(template: str) -> str:
    return template.replace("{", "").replace("}", "")


def find_object(opc: OPC, name: str) -> Object | None:
    """The present object named ``name`` (or labelled so), None when there is none."""
    if name in opc:
        entity = opc.get(name)
        if isinstance(entity, Object):
            return entity if entity.present else None
    for obj in opc.objects():
        if obj.label == name and obj.present:
            return obj
    return None


def partner(opc: OPC, name: str) -> Agent | None:
    """The agent ``name`` if it is in the OPC and present."""
    if name not in opc:
        return None
    entity = opc.get(name)
    return entity if isinstance(entity, Agent) and entity.present else None


def holding_hand(opc: OPC, agent: str, obj: str) -> str | None:
    """The hand of ``agent`` holding ``obj``: the object's ``holder`` property
    (``"partner/right_hand"``, as perception writes it) when it names ``agent``, else the
    hand nearest to the object; None when either is unknown."""
    person, thing = partner(opc, agent), find_object(opc, obj)
    if person is None or thing is None:
        return None
    holder = thing.properties.get("holder")
    if isinstance(holder, str) and holder.startswith(agent + "/"):
        hand = holder.split("/", 1)[1]
        if hand in person.body_parts:
            return hand
    if thing.position is None:
        return None
    p = np.asarray(thing.position)
    hands = [(float(np.linalg.norm(np.asarray(person.body_parts[h].position) - p)), h)
             for h in HANDS if h in person.body_parts]
    return min(hands)[1] if hands else None


def hand_in_reach(opc: OPC, agent: str, hands: Sequence[str], reach: Reach) -> str | None:
    """The first of ``hands`` of ``agent`` inside ``reach``, or None."""
    person = partner(opc, agent)
    if person is None:
        return None
    c = np.asarray(reach.center_root)
    for hand in hands:
        part = person.body_parts.get(hand)
        if part is not None and np.linalg.norm(np.asarray(part.position) - c) <= reach.radius_m:
            return hand
    return None


HOLDING = "holding"
"""Free property of the robot's agent: the name of the object it believes it holds (its
own sensors, a successful grasp); perception only sees people holding things."""


def _holds(opc: OPC, holder: str, obj: Object) -> bool:
    if holder in opc:
        agent = opc.get(holder)
        if isinstance(agent, Agent) and agent.properties.get(HOLDING) == obj.name:
            return True
    return any(r.subject == holder and r.verb == "holds" and r.object == obj.name
               for r in opc.relations())


def held_objects(opc: OPC) -> set[str]:
    """Names of the objects someone holds (``holds`` relations, agents' ``holding``)."""
    held = {r.object for r in opc.relations() if r.verb == "holds"}
    for agent in opc.agents():
        value = agent.properties.get(HOLDING)
        if isinstance(value, str):
            held.add(value)
    return held


class NoteHolding(ContextBehaviour):
    """Record in the OPC what the robot holds, once the skill that took or released it
    succeeded: the robot agent's ``holding`` property = the object (``holding=True``) or
    removed (False). SUCCESS the same tick; FAILURE when the robot agent is not stored."""

    def __init__(self, obj: str = "{object}", holding: bool = True,
                 name: str | None = None) -> None:
        super().__init__(name or (f"Note: holding {_plain(obj)}" if holding else
                                  f"Note: {_plain(obj)} released"))
        self.obj, self.holding = obj, holding

    def update(self) -> Status:
        """Write the robot's belief."""
        opc, robot = self.context.opc, self.context.robot_name
        if robot not in opc or not isinstance(opc.get(robot), Agent):
            self.feedback_message = f"no agent {robot!r} in the OPC to note it on"
            return Status.FAILURE
        name = fill(self.obj)
        found = find_object(opc, name)
        value = (found.name if found is not None else name) if self.holding else None
        opc.set(robot, source="tree", **{HOLDING: value})
        self.feedback_message = f"{robot} holds {value}" if value else f"{robot} holds nothing"
        return Status.SUCCESS


class ObjectPresent(ContextBehaviour):
    """SUCCESS while the object is in the OPC, present and localised."""

    def __init__(self, obj: str = "{object}", name: str | None = None) -> None:
        super().__init__(name or f"{_plain(obj)} present?")
        self.obj = obj

    def update(self) -> Status:
        """Look the object up in the OPC."""
        name = fill(self.obj)
        found = find_object(self.context.opc, name)
        if found is None or found.position is None:
            self.feedback_message = f"no {name} in the OPC"
            return Status.FAILURE
        self.feedback_message = f"{name} at {tuple(round(x, 3) for x in found.position)} m"
        return Status.SUCCESS


class ObjectInArea(ContextBehaviour):
    """SUCCESS while the object lies in ``area`` (human, robot, shared, unreachable)."""

    def __init__(self, obj: str = "{object}", area: str = "robot",
                 name: str | None = None) -> None:
        super().__init__(name or f"{_plain(obj)} in {area} area?")
        self.obj, self.area = obj, area

    def update(self) -> Status:
        """Compare the object's ``area`` with the wanted one."""
        name, area = fill(self.obj), fill(self.area)
        found = find_object(self.context.opc, name)
        if found is None:
            self.feedback_message = f"no {name} in the OPC"
            return Status.FAILURE
        if found.area != area:
            self.feedback_message = f"{name} is in area {found.area}, not {area}"
            return Status.FAILURE
        self.feedback_message = f"{name} in area {area}"
        return Status.SUCCESS


class ObjectHeldBy(ContextBehaviour):
    """SUCCESS while the OPC says ``holder`` holds the object: the relation ``holder holds
    object`` or the holder's ``holding`` property (what the robot notes of itself).

    ``holder`` None: the robot (``context.robot_name``).
    """

    def __init__(self, obj: str = "{object}", holder: str | None = None,
                 name: str | None = None) -> None:
        super().__init__(name or f"{holder or 'robot'} holds {_plain(obj)}?")
        self.obj, self.holder = obj, holder

    def update(self) -> Status:
        """Look for the relation."""
        opc = self.context.opc
        name = fill(self.obj)
        holder = fill(self.holder) if self.holder is not None else self.context.robot_name
        found = find_object(opc, name)
        if found is None:
            self.feedback_message = f"no {name} in the OPC"
            return Status.FAILURE
        if not _holds(opc, holder, found):
            self.feedback_message = f"{holder} does not hold the {name}"
            return Status.FAILURE
        self.feedback_message = f"{holder} holds the {name}"
        return Status.SUCCESS


class PartnerHolding(ObjectHeldBy):
    """SUCCESS while the partner (``context.partner_name``) holds the object."""

    def __init__(self, obj: str = "{object}", name: str | None = None) -> None:
        super().__init__(obj, None, name or f"partner holds {_plain(obj)}?")

    def update(self) -> Status:
        """Look for ``partner holds object``."""
        self.holder = self.context.partner_name
        return super().update()


class PartnerPresent(ContextBehaviour):
    """SUCCESS while the partner is in the OPC and present."""

    def __init__(self, name: str = "partner present?") -> None:
        super().__init__(name)

    def update(self) -> Status:
        """Look the partner up."""
        who = self.context.partner_name
        if partner(self.context.opc, who) is None:
            self.feedback_message = f"{who} is not in view"
            return Status.FAILURE
        self.feedback_message = f"{who} in view"
        return Status.SUCCESS


class PartnerHandInReach(ContextBehaviour):
    """SUCCESS while a partner hand is inside the robot's :class:`Reach`.

    Args:
        hand: ``right_hand``/``left_hand``; None: the hand holding ``obj`` when ``obj``
            is given, else either hand.
        obj: the object whose holding hand is meant (template), or None.
        reach: where the robot can meet the hand.
    """

    def __init__(self, hand: str | None = None, obj: str | None = None,
                 reach: Reach | None = None, name: str | None = None) -> None:
        super().__init__(name or f"{hand or 'partner hand'} in reach?")
        self.hand, self.obj = hand, obj
        self.reach = reach or Reach()

    def hands(self) -> tuple[str, ...]:
        """The hands that count now."""
        if self.hand is not None:
            return (self.hand,)
        if self.obj is not None:
            held = holding_hand(self.context.opc, self.context.partner_name, fill(self.obj))
            return (held,) if held is not None else ()
        return HANDS

    def update(self) -> Status:
        """Check the hands' positions against the reach."""
        hands = self.hands()
        hit = hand_in_reach(self.context.opc, self.context.partner_name, hands, self.reach)
        if hit is None:
            self.feedback_message = f"no partner hand of {list(hands)} within reach"
            return Status.FAILURE
        self.feedback_message = f"{hit} within reach"
        return Status.SUCCESS
