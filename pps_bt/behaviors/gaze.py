"""LookAt: point the robot's gaze at an OPC entity."""

from __future__ import annotations

from pps_bt.behaviors.base import ContextBehaviour, Status
from pps_bt.behaviors.conditions import find_object, holding_hand, partner
from pps_bt.behaviors.params import fill

__all__ = ["LookAt"]


class LookAt(ContextBehaviour):
    """Fixate an OPC entity: ``backend.set_gaze(p_root)`` once; SUCCESS the same tick.

    Args:
        target: an object's name or label (template), or an agent's name; None: the
            partner (``context.partner_name``).
        part: for an agent, the body part (``head``, ``right_hand``); ``"holding"``: the
            hand nearest ``obj``. Ignored for objects.
        obj: the object whose holding hand ``part="holding"`` means.

    FAILURE (with the reason) when the entity is not in the OPC or not localised, or the
    context has no gaze.
    """

    def __init__(self, target: str | None = "{object}", part: str = "head",
                 obj: str = "{object}", name: str | None = None) -> None:
        plain = (target or "partner").replace("{", "").replace("}", "")
        super().__init__(name or f"Look at {plain}")
        self.target, self.part, self.obj = target, part, obj
        self.p_root: tuple[float, float, float] | None = None

    def update(self) -> Status:
        """Send the fixation point [m, root frame]."""
        context = self.context
        name = fill(self.target) if self.target is not None else context.partner_name
        position = None
        agent = partner(context.opc, name)
        if agent is not None:
            part = self.part
            if part == "holding":
                part = holding_hand(context.opc, name, fill(self.obj)) or "head"
            body = agent.body_parts.get(part)
            position = body.position if body is not None else None
        else:
            found = find_object(context.opc, name)
            position = found.position if found is not None else None
        if position is None:
            self.feedback_message = f"cannot look at {name}: not localised in the OPC"
            return Status.FAILURE
        if context.gaze is None:
            self.feedback_message = "no gaze to command"
            return Status.FAILURE
        self.p_root = (float(position[0]), float(position[1]), float(position[2]))
        context.gaze.set_gaze(self.p_root)
        self.feedback_message = f"looking at {name}"
        return Status.SUCCESS
