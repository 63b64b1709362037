r"""The PPS context switch of thesis Eq. 4.2, as a decorator.

While the robot gives an object to, or takes one from, the partner's hand, that hand
(and the object) must not repel the robot's hand; the partner's other hand and head
still must. Eq. 4.2 modulates a taxel's activation by the stimulus' valence θ:

.. math::

    a_m = \begin{cases} \min(a,\ a(1+\theta)) & \text{contactable} \\
                        \max(a,\ a(1+\theta)) & \text{otherwise} \end{cases}

so the decorator writes into the OPC, for as long as its child runs: the partner's
``contactable`` = the working hand only, the partner's ``valence`` = a per-part map with
``hand_valence`` (−1 by default: no activation) for that hand and the partner's own θ for
the other parts; the object ``contactable`` with ``object_valence``. It re-asserts these
on every tick (perception rewrites the partner each frame; a valence it writes meanwhile
becomes the other parts' θ) and restores what was there on ``terminate`` (success,
failure or preemption alike). PPS reads them through
:func:`pps_bt.pps.stimuli_from_opc`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import py_trees

from pps_bt.behaviors.base import ContextDecorator, Status
from pps_bt.behaviors.conditions import find_object, holding_hand, partner
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.behaviors.idioms import feedback
from pps_bt.behaviors.params import fill
from pps_bt.knowledge import Agent

__all__ = ["PPSContext", "PPS_SOURCE"]

PPS_SOURCE = "tree.pps_context"
"""The OPC writer name of the context switch."""

_ABSENT = object()


class PPSContext(ContextDecorator):
    """Make one partner hand (and the object) contactable while ``child`` runs.

    Args:
        child: the give or take subtree.
        hand: ``right_hand``/``left_hand``; None: the hand nearest ``obj`` when the
            decorator starts (the one holding it, or the one closest to it).
        obj: the object handed over (template), or None.
        hand_valence: θ of the working hand in [−1, 0] (−1: it never activates the PPS).
        object_valence: θ of the object in [−1, 0].
    """

    def __init__(self, child: py_trees.behaviour.Behaviour, hand: str | None = None,
                 obj: str | None = "{object}", hand_valence: float = -1.0,
                 object_valence: float = -1.0, name: str = "PPS context") -> None:
        super().__init__(name, child)
        for label, value in (("hand_valence", hand_valence), ("object_valence", object_valence)):
            if not -1.0 <= value <= 0.0:
                raise BehaviorConfigError(
                    f"{label} = {value} must lie in [-1, 0] (Eq. 4.2 only shrinks the PPS of "
                    f"a contactable stimulus)")
        self.hand, self.obj = hand, obj
        self.hand_valence, self.object_valence = hand_valence, object_valence
        self.active_hand: str | None = None
        self._obj_name: str | None = None
        self._saved_agent: dict[str, Any] | None = None
        self._written: object = _ABSENT
        self._saved_object: tuple[str, bool, float] | None = None

    def initialise(self) -> None:
        """Pick the hand, apply the context (remembering what it replaces)."""
        self._obj_name = fill(self.obj) if self.obj is not None else None
        self.active_hand = self.hand
        self._saved_agent, self._saved_object, self._written = None, None, _ABSENT
        self._apply()

    def _base_valence(self, agent: Agent) -> dict[str, float]:
        saved = (self._saved_agent or {}).get("valence", _ABSENT)
        parts = list(agent.body_parts)
        if isinstance(saved, Mapping):
            return {p: float(saved.get(p, 0.0)) for p in parts}
        theta = float(saved) if isinstance(saved, int | float) else 0.0
        return {p: theta for p in parts}

    def _apply(self) -> None:
        """Write the context; the first write remembers what was there (so a partner or
        an object that shows up only later is restored too)."""
        opc = self.context.opc
        agent = partner(opc, self.context.partner_name)
        if agent is not None and self.active_hand is None and self._obj_name is not None:
            self.active_hand = holding_hand(opc, agent.name, self._obj_name)
        if agent is not None and self.active_hand is not None:
            props = agent.properties
            if self._saved_agent is None:
                self._saved_agent = {k: props.get(k, _ABSENT) for k in ("contactable", "valence")}
            elif props.get("valence", _ABSENT) != self._written:
                # someone else (perception) wrote a valence since: it is the new base,
                # and what terminate restores
                self._saved_agent["valence"] = props.get("valence", _ABSENT)
            valence = self._base_valence(agent)
            if self.active_hand in valence:
                valence[self.active_hand] = self.hand_valence
            self._written = valence
            if (props.get("contactable") != (self.active_hand,)
                    or props.get("valence") != valence):  # write only what changed
                opc.set(agent.name, source=PPS_SOURCE, contactable=[self.active_hand],
                        valence=valence)
        found = find_object(opc, self._obj_name) if self._obj_name is not None else None
        if found is not None:
            if self._saved_object is None:
                self._saved_object = (found.name, found.contactable, found.valence)
            if found.contactable is not True or found.valence != self.object_valence:
                opc.set(found.name, source=PPS_SOURCE, contactable=True,
                        valence=self.object_valence)

    def update(self) -> Status:
        """Re-assert the context; pass the child's status through."""
        self._apply()
        status = self.decorated.status
        hand = self.active_hand or "no hand"
        self.feedback_message = f"{hand} contactable; {feedback(self.decorated)}"
        return status

    def terminate(self, new_status: Status) -> None:
        """Restore the OPC values seen at the start."""
        if self._context is None:
            return
        opc = self._context.opc
        agent = partner(opc, self._context.partner_name)
        if agent is not None and self._saved_agent is not None:
            restore = {k: (None if v is _ABSENT else v) for k, v in self._saved_agent.items()}
            opc.set(agent.name, source=PPS_SOURCE, **restore)
        if self._saved_object is not None and self._saved_object[0] in opc:
            name, contactable, valence = self._saved_object
            opc.set(name, source=PPS_SOURCE, contactable=contactable, valence=valence)
        self._saved_agent, self._saved_object = None, None
