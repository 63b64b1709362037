"""The robot's answer to an intent, from what the OPC says (thesis §4.3.1, §4.3.2).

The reply is chosen by where the requested object is in the robot's knowledge, not by
the words alone: "help me put the DUCK in the basket" gets "I don't have the DUCK. You
have the DUCK. Please give it to me!" when the OPC says the partner holds it, and "I
don't know where the DUCK is." when no duck is stored. Each :class:`Reply` also names the
action the robot commits to (``give``, ``receive``, ``receive_and_drop``, ...) so a tree
acts on exactly what it said, and ``None`` for every refusal: a reply never promises what
the knowledge does not support.

What is read: objects (``present``, ``area``, ``label`` or ``name``), who holds what
(``Relation(agent, "holds", object)``, as :mod:`pps_bt.perception.object_tracker` writes
it; the object's ``holder`` property ``"partner/right_hand"`` as a fallback) and what lies
in the basket (``Relation(object, "in", "basket")`` or the ``in_basket`` property).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pps_bt.dialogue.errors import TeachError
from pps_bt.dialogue.intent import Intent
from pps_bt.dialogue.vocabulary import Vocabulary
from pps_bt.knowledge import OPC, KnowledgeError, Object

__all__ = ["ROBOT_AGENT", "PARTNER_AGENT", "TEACH_SOURCE", "Action", "Reply", "WorldView",
           "reply", "respond", "teach"]

ROBOT_AGENT = "icub"
"""The robot's agent name in the OPC (the PPS excludes it from its stimuli too)."""
PARTNER_AGENT = "partner"
"""The first person perception writes (:mod:`pps_bt.perception.opc_writer`)."""
TEACH_SOURCE = "dialogue.teach"
"""The writer's name on a label taught by the partner."""
MAX_LABEL_LENGTH = 64

Action = Literal["give", "pick_and_drop", "drop", "receive", "receive_and_drop", "stop",
                 "label"]


@dataclass(frozen=True)
class Reply:
    """What the robot says and what it commits to doing.

    Attributes:
        text: the line the robot says.
        intent: the intent it answers.
        action: the task the robot starts, ``None`` for a refusal or a plain answer.
        object: the OPC name of the object acted on (``None`` when none).
    """

    text: str
    intent: Intent
    action: Action | None = None
    object: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The reply as plain JSON values."""
        return {"text": self.text, "action": self.action, "object": self.object}


@dataclass(frozen=True)
class WorldView:
    """The part of the OPC a reply depends on, read once.

    Args:
        opc: the store.
        vocabulary: maps stored labels to canonical names ("rubber duck" -> duck).
        robot: the robot's agent name; partner: the partner's.
    """

    opc: OPC
    vocabulary: Vocabulary = Vocabulary()
    robot: str = ROBOT_AGENT
    partner: str = PARTNER_AGENT

    def canonical(self, obj: Object) -> str:
        """The canonical name of a stored object: its label (or name) through the
        vocabulary's synonyms."""
        raw = (obj.label or obj.name).lower()
        for name, phrases in self.vocabulary.objects.items():
            if raw == name or raw in phrases:
                return name
        return raw

    def find(self, name: str) -> Object | None:
        """The present object the canonical ``name`` refers to (label first, then name)."""
        matches = [o for o in self.opc.objects() if o.present and self.canonical(o) == name]
        matches.sort(key=lambda o: (-o.label_confidence, o.name))
        return matches[0] if matches else None

    def holder(self, obj: Object) -> str | None:
        """The agent holding ``obj``, or ``None``."""
        for r in self.opc.relations(verb="holds", object=obj.name):
            return r.subject
        holder = obj.properties.get("holder")
        if isinstance(holder, str) and holder:
            return holder.split("/")[0]
        return None

    def held_by(self, agent: str) -> list[Object]:
        """The present objects ``agent`` holds, by name."""
        held = [o for o in self.opc.objects() if o.present and self.holder(o) == agent]
        return sorted(held, key=lambda o: o.name)

    def in_basket(self, obj: Object) -> bool:
        """Whether ``obj`` lies in the basket."""
        return bool(self.opc.relations(obj.name, "in", "basket")) or (
            obj.properties.get("in_basket") is True)


def _a(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


_REFUSALS: dict[str, str] = {
    "empty": "Sorry, I did not hear anything.",
    "garbage": "Sorry, I did not understand. Could you say it again?",
    "too_long": "Sorry, that is too long for me. One short request, please.",
    "unsure": "Sorry, I am not sure what you mean. Could you say it again?",
    "unknown_request": "Sorry, I cannot do that. I can give you an object, take one from "
                       "you, or put one in the basket.",
    "no_object": "Which object do you mean?",
    "two_requests": "One thing at a time, please. What should I do first?",
    "negated": "OK, I will not do that.",
    "question": "Sorry, I cannot answer questions yet. Please ask me to give, take or "
                "put an object in the basket.",
    "not_a_container": "I can only put things in the basket.",
    "bad_label": "Sorry, I cannot use that as a name.",
}


def reply(opc: OPC, intent: Intent, vocabulary: Vocabulary | None = None,
          robot: str = ROBOT_AGENT, partner: str = PARTNER_AGENT) -> Reply:
    """The robot's answer to ``intent`` given what ``opc`` holds; reads only (a ``teach``
    intent is answered as if the label were written: use :func:`respond` to write it)."""
    world = WorldView(opc, vocabulary or Vocabulary(), robot, partner)
    if intent.kind == "unknown":
        if intent.refusal == "unknown_object" and intent.word:
            return Reply(f"I don't know what {_a(intent.word.upper())} is.", intent)
        return Reply(_REFUSALS.get(intent.refusal or "", _REFUSALS["unknown_request"]),
                     intent)
    if intent.kind == "greet":
        if "thanks" in intent.matched:
            return Reply("You're welcome!", intent)
        return Reply("Hello! What can I do for you?", intent)
    if intent.kind == "stop":
        return Reply("OK, I stop.", intent, "stop")
    if intent.kind == "teach":
        label = (intent.object or "").upper()
        held = world.held_by(partner)
        if not held:
            return Reply(f"Please show me the {label} in your hand first.", intent)
        if len(held) > 1:
            return Reply(f"You hold {len(held)} things. Please show me only the {label}.",
                         intent)
        return Reply(f"Now I know: this is {_a(label)}.", intent, "label", held[0].name)
    if intent.kind == "take":
        return _take(world, intent)
    if intent.kind == "give":
        return _give(world, intent)
    return _put(world, intent)


def _give(world: WorldView, intent: Intent) -> Reply:
    assert intent.object is not None
    name = intent.object.upper()
    obj = world.find(intent.object)
    if obj is None:
        return Reply(f"I don't know where the {name} is.", intent)
    holder = world.holder(obj)
    if holder == world.robot:
        return Reply(f"I have the {name}, here it is.", intent, "give", obj.name)
    if holder == world.partner:
        return Reply(f"You have the {name} already.", intent)
    if holder is not None:
        return Reply(f"The {name} is with someone else.", intent)
    if world.in_basket(obj):
        return Reply(f"The {name} is in the basket. I cannot reach it there.", intent)
    if obj.area in {"robot", "shared"}:
        return Reply(f"I have the {name} on my table. I will give it to you.", intent,
                     "give", obj.name)
    if obj.area == "human":
        return Reply(f"The {name} is on your side. You can take it yourself.", intent)
    return Reply(f"I cannot reach the {name}.", intent)


def _put(world: WorldView, intent: Intent) -> Reply:
    if intent.object is None:
        held = world.held_by(world.partner)
        if len(held) != 1:
            return Reply("Please show me what to put in the basket." if not held else
                         "You hold more than one thing. Which one goes in the basket?",
                         intent)
        shown = held[0]
        if shown.label:
            name = world.canonical(shown).upper()
            return Reply(f"You have the {name}. Please give it to me!", intent,
                         "receive_and_drop", shown.name)
        return Reply("Please give it to me!", intent, "receive_and_drop", shown.name)
    name = intent.object.upper()
    obj = world.find(intent.object)
    if obj is None:
        return Reply(f"I don't know where the {name} is.", intent)
    holder = world.holder(obj)
    if world.in_basket(obj):
        return Reply(f"The {name} is already in the basket.", intent)
    if holder == world.robot:
        return Reply(f"I have the {name}. I will put it in the basket.", intent, "drop",
                     obj.name)
    if holder == world.partner:
        return Reply(f"I don't have the {name}. You have the {name}. Please give it to me!",
                     intent, "receive_and_drop", obj.name)
    if holder is not None:
        return Reply(f"The {name} is with someone else.", intent)
    if obj.area in {"robot", "shared"}:
        return Reply(f"The {name} is on my table. I will put it in the basket.", intent,
                     "pick_and_drop", obj.name)
    if obj.area == "human":
        return Reply(f"I don't have the {name}. Please give it to me!", intent)
    return Reply(f"I cannot reach the {name}.", intent)


def _take(world: WorldView, intent: Intent) -> Reply:
    held = world.held_by(world.partner)
    if intent.object is None:
        if len(held) == 1:
            what = f"the {world.canonical(held[0]).upper()}" if held[0].label else "it"
            return Reply(f"Thank you, I will take {what}.", intent, "receive", held[0].name)
        if not held:
            return Reply("I don't see anything in your hand.", intent)
        return Reply("You hold more than one thing. Which one should I take?", intent)
    name = intent.object.upper()
    mine = [o for o in held if world.canonical(o) == intent.object]
    if mine:
        return Reply(f"Thank you, I will take the {name}.", intent, "receive", mine[0].name)
    if held:
        other = world.canonical(held[0]).upper()
        return Reply(f"You have the {other}, not the {name}.", intent)
    return Reply(f"I don't see the {name} in your hand.", intent)


def teach(opc: OPC, label: str, agent: str = PARTNER_AGENT,
          source: str = TEACH_SOURCE) -> str:
    """Attach ``label`` to the object ``agent`` holds; returns that object's OPC name.

    The label goes in ``label`` (with ``label_confidence`` 1: the partner said so); the
    label it replaces is kept in the free property ``previous_labels`` (oldest first), so
    nothing stored is lost. One atomic write: on any error the store is unchanged.

    Raises:
        TeachError: ``label`` is not a short name of letters, or ``agent`` holds no object
            (or several).
    """
    if not isinstance(label, str):
        raise TeachError(f"label = {label!r} is not a string; give a name such as 'duck'")
    clean = " ".join(label.lower().split())
    if not clean or len(clean) > MAX_LABEL_LENGTH or not all(
            w.replace("-", "").isalpha() for w in clean.split()):
        raise TeachError(
            f"label = {label!r} is not usable; give 1 to {MAX_LABEL_LENGTH} characters of "
            "letters (words, hyphens), e.g. 'teddy bear'")
    world = WorldView(opc, robot=ROBOT_AGENT, partner=agent)
    held = world.held_by(agent)
    if len(held) != 1:
        names = [o.name for o in held]
        raise TeachError(
            f"{agent!r} holds {len(held)} objects {names}; the label {clean!r} needs exactly "
            "one object in the partner's hand (perception writes Relation(partner, holds, "
            "object))")
    obj = held[0]
    previous = obj.properties.get("previous_labels", ())
    history = list(previous) if isinstance(previous, list | tuple) else []
    if obj.label and obj.label != clean:
        history = [*history, obj.label][-32:]
    kept = {"previous_labels": history} if history else {}
    try:
        opc.set(obj.name, source=source, label=clean, label_confidence=1.0, **kept)
    except KnowledgeError as exc:
        raise TeachError(f"the OPC refused the label {clean!r} on {obj.name!r}: {exc}") from exc
    return obj.name


def respond(opc: OPC, intent: Intent, vocabulary: Vocabulary | None = None,
            robot: str = ROBOT_AGENT, partner: str = PARTNER_AGENT,
            source: str = TEACH_SOURCE) -> Reply:
    """:func:`reply`, and for a ``teach`` intent with one object in the partner's hand,
    the label written to the OPC (:func:`teach`)."""
    answer = reply(opc, intent, vocabulary, robot, partner)
    if answer.action == "label" and intent.object is not None:
        try:
            teach(opc, intent.object, partner, source)
        except TeachError:
            return Reply("Sorry, I cannot use that as a name.", intent)
    return answer
