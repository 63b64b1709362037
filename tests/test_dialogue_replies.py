"""Replies from the OPC in each state of the §4.3 dialogues, and teaching a label."""

from __future__ import annotations

import pytest

from pps_bt.dialogue import (
    IntentParser,
    TeachError,
    Vocabulary,
    reply,
    respond,
    teach,
)
from pps_bt.knowledge import OPC, Agent, Object, Relation

PARSER = IntentParser()


def scene(**objects: tuple[str | None, str | None]) -> OPC:
    """An OPC with the partner, the robot and ``name=(area, holder)`` objects."""
    opc = OPC(clock=lambda: 1.0)
    opc.add(Agent(name="partner"), source="test")
    opc.add(Agent(name="icub"), source="test")
    for name, (area, holder) in objects.items():
        opc.add(Object(name=name, label=name, area=area, position=(0.3, 0.0, 0.1)),  # type: ignore[arg-type]
                source="test")
        if holder is not None:
            opc.add(Relation(subject=holder, verb="holds", object=name), source="test")
    return opc


def say(opc: OPC, text: str) -> tuple[str, str | None, str | None]:
    answer = reply(opc, PARSER.parse(text))
    return answer.text, answer.action, answer.object


DUCK = "Hi iCub, help me put the DUCK in the basket!"
OCTOPUS = "Hi iCub, can you give me the OCTOPUS?"


def test_put_duck_in_basket_section_4_3_1() -> None:
    # the partner holds the duck: the thesis line, and the robot commits to receive+drop
    assert say(scene(duck=("human", "partner")), DUCK) == (
        "I don't have the DUCK. You have the DUCK. Please give it to me!",
        "receive_and_drop", "duck")
    # the robot already holds it
    assert say(scene(duck=("robot", "icub")), DUCK) == (
        "I have the DUCK. I will put it in the basket.", "drop", "duck")
    # on the robot's table
    assert say(scene(duck=("robot", None)), DUCK)[1:] == ("pick_and_drop", "duck")
    # already in the basket
    opc = scene(duck=("robot", None), basket=("robot", None))
    opc.add(Relation(subject="duck", verb="in", object="basket"), source="test")
    assert say(opc, DUCK) == ("The DUCK is already in the basket.", None, None)
    # nowhere
    assert say(scene(), DUCK) == ("I don't know where the DUCK is.", None, None)


def test_give_octopus_section_4_3_2() -> None:
    assert say(scene(octopus=("robot", None)), OCTOPUS) == (
        "I have the OCTOPUS on my table. I will give it to you.", "give", "octopus")
    assert say(scene(octopus=("robot", "icub")), OCTOPUS) == (
        "I have the OCTOPUS, here it is.", "give", "octopus")
    assert say(scene(octopus=("human", "partner")), OCTOPUS) == (
        "You have the OCTOPUS already.", None, None)
    assert say(scene(octopus=("human", None)), OCTOPUS)[1] is None
    assert say(scene(octopus=("unreachable", None)), OCTOPUS) == (
        "I cannot reach the OCTOPUS.", None, None)
    assert say(scene(duck=("robot", None)), OCTOPUS) == (
        "I don't know where the OCTOPUS is.", None, None)
    # an object no longer present is not offered
    opc = scene(octopus=("robot", None))
    opc.set("octopus", source="test", present=False)
    assert say(opc, OCTOPUS)[0] == "I don't know where the OCTOPUS is."


def test_a_label_stored_under_a_synonym_or_an_id_is_found() -> None:
    opc = scene()
    opc.add(Object(name="obj_7", label="rubber duck", area="robot"), source="test")
    assert say(opc, "give me the duck")[1:] == ("give", "obj_7")
    # the holder property of perception's object tracker counts too
    opc.add(Object(name="obj_8", label="bottle", area="human",
                   properties={"holder": "partner/right_hand"}), source="test")
    assert say(opc, "take the bottle")[1:] == ("receive", "obj_8")


def test_take_and_the_other_kinds() -> None:
    opc = scene(duck=("human", "partner"), bottle=("robot", None))
    assert say(opc, "take it") == ("Thank you, I will take the DUCK.", "receive", "duck")
    assert say(opc, "take the bottle") == ("You have the DUCK, not the BOTTLE.", None, None)
    assert say(scene(), "take it") == ("I don't see anything in your hand.", None, None)
    assert say(opc, "stop") == ("OK, I stop.", "stop", None)
    assert say(opc, "hello")[0] == "Hello! What can I do for you?"
    assert say(opc, "give me the banana") == ("I don't know what a BANANA is.", None, None)
    assert say(opc, "give me the apple")[0] == "I don't know what an APPLE is."
    assert say(opc, "")[0] == "Sorry, I did not hear anything."
    assert say(opc, "xkcd qwfp")[0].startswith("Sorry, I did not understand")
    assert say(opc, "give me the duck and the bottle")[0].startswith("One thing at a time")
    # no refusal ever commits to an action
    for text in ("give me it", "don't give me the duck", "where is the duck?", "duck"):
        assert reply(opc, PARSER.parse(text)).action is None, text


def test_teach_labels_the_object_in_the_partners_hand() -> None:
    opc = scene(thing=("human", "partner"), octopus=("robot", None))
    answer = respond(opc, PARSER.parse("this is a sponge"))
    assert (answer.text, answer.action, answer.object) == (
        "Now I know: this is a SPONGE.", "label", "thing")
    stored = opc.get("thing")
    assert stored.label == "sponge" and stored.label_confidence == 1.0  # type: ignore[attr-defined]
    assert stored.stamp is not None and stored.stamp.source == "dialogue.teach"
    assert stored.properties["previous_labels"] == ("thing",)  # the old label is kept
    assert stored.position == (0.3, 0.0, 0.1)  # type: ignore[attr-defined]
    assert opc.get("octopus").label == "octopus"  # type: ignore[attr-defined]
    # taught twice: both earlier labels kept
    teach(opc, "sea sponge")
    assert opc.get("thing").properties["previous_labels"] == ("thing", "sponge")
    # reply() alone never writes
    reply(opc, PARSER.parse("this is a cup"))
    assert opc.get("thing").label == "sea sponge"  # type: ignore[attr-defined]
    # the new name is understood once added to the vocabulary
    vocabulary = Vocabulary.from_opc(opc)
    assert IntentParser(vocabulary).parse("take the sea sponge").object == "sea sponge"


@pytest.mark.parametrize("label", ["", "   ", "du(k", "x" * 65, "42", 7])
def test_a_bad_teach_is_refused_and_loses_nothing(label: object) -> None:
    opc = scene(thing=("human", "partner"))
    before = opc.snapshot()
    with pytest.raises(TeachError, match="label"):
        teach(opc, label)  # type: ignore[arg-type]
    assert opc.snapshot() == before


def test_teach_without_exactly_one_object_in_hand_is_refused() -> None:
    opc = scene(octopus=("robot", None))
    before = opc.snapshot()
    with pytest.raises(TeachError, match="holds 0 objects"):
        teach(opc, "sponge")
    assert opc.snapshot() == before
    assert respond(opc, PARSER.parse("this is a sponge")).text == (
        "Please show me the SPONGE in your hand first.")
    two = scene(a=("human", "partner"), b=("human", "partner"))
    with pytest.raises(TeachError, match="holds 2 objects"):
        teach(two, "sponge")
