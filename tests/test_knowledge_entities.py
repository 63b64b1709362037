"""Typed entities: validation at construction, JSON round trips, partial updates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError, PPSBTError
from pps_bt.knowledge import (
    Action,
    Agent,
    BodyPart,
    Entity,
    EntityValidationError,
    Object,
    PropertyTypeError,
    Relation,
    Stamp,
    entity_from_json,
)


def test_object_fields_are_validated_and_normalised() -> None:
    obj = Object(
        name="duck",
        position=np.array([-0.3, 0.1, 0.05]),
        orientation=(2.0, 0.0, 0.0, 0.0),
        dimensions=[0.08, 0.06, 0.07],
        colour="yellow",
        label="duck",
        label_confidence=0.9,
        valence=-1,
        contactable=True,
        area="shared",
    )
    assert obj.position == (-0.3, 0.1, 0.05)
    assert all(type(c) is float for c in obj.position)
    assert obj.orientation == (1.0, 0.0, 0.0, 0.0)  # normalised
    assert obj.dimensions == (0.08, 0.06, 0.07)
    assert obj.valence == -1.0 and obj.kind == "object"
    assert obj.id is None and obj.stamp is None


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"position": (0.0, math.nan, 0.0)}, "not finite"),
        ({"position": (0.0, math.inf, 0.0)}, "not finite"),
        ({"position": (0.0, 1.0)}, "needs 3"),
        ({"position": "abc"}, "not a sequence"),
        ({"position": (0.0, True, 0.0)}, "not a number"),
        ({"valence": 1.5}, "outside [-1.0, 1.0]"),
        ({"valence": -1.0001}, "outside"),
        ({"valence": math.nan}, "outside"),
        ({"label_confidence": 2.0}, "outside [0.0, 1.0]"),
        ({"orientation": (0.0, 0.0, 0.0, 0.0)}, "zero norm"),
        ({"dimensions": (0.1, -0.1, 0.1)}, "negative"),
        ({"area": "kitchen"}, "not one of"),
        ({"present": 1}, "True or False"),
        ({"lifetime_s": 0.0}, "positive finite"),
        ({"lifetime_s": math.inf}, "positive finite"),
        ({"name": ""}, "not a usable name"),
        ({"name": " duck"}, "not a usable name"),
    ],
)
def test_bad_object_fields_raise_naming_the_value(kwargs: dict, words: str) -> None:
    fields = {"name": "duck", **kwargs}
    with pytest.raises(EntityValidationError) as info:
        Object(**fields)
    assert words in str(info.value)
    assert isinstance(info.value, ConfigurationError) and isinstance(info.value, PPSBTError)


@pytest.mark.parametrize(
    "value",
    [{1, 2}, object(), b"bytes", math.nan, math.inf, 2**60, complex(1, 2), list(range(100))],
)
def test_unknown_property_types_are_refused(value: object) -> None:
    with pytest.raises(PropertyTypeError):
        Object(name="duck", properties={"weird": value})


@pytest.mark.parametrize(
    "key", ["not an identifier", "2start", "and", "relation", "kind", "valence"]
)
def test_bad_property_names_are_refused(key: str) -> None:
    with pytest.raises(EntityValidationError):
        Object(name="duck", properties={key: 1})


def test_nested_properties_are_frozen() -> None:
    emotions = {"happy": 0.8, "tags": ["calm", "curious"]}
    agent = Agent(name="partner", properties={"emotions": emotions, "beliefs": ["duck on table"]})
    emotions["happy"] = 0.0  # the caller's dict is copied
    assert agent.properties["emotions"]["happy"] == 0.8
    assert agent.properties["emotions"]["tags"] == ("calm", "curious")
    with pytest.raises(TypeError):
        agent.properties["emotions"]["happy"] = 1.0  # type: ignore[index]


def test_agent_body_parts_accept_pairs_and_check_them() -> None:
    agent = Agent(
        name="partner",
        body_parts={
            "head": ((-0.8, 0.0, 0.5), 0.95),
            "right_hand": BodyPart((-0.4, 0.2, 0.1), 0.8),
        },
    )
    assert agent.body_parts["head"] == BodyPart((-0.8, 0.0, 0.5), 0.95)
    position, confidence = agent.body_parts["right_hand"]
    assert position == (-0.4, 0.2, 0.1) and confidence == 0.8
    with pytest.raises(EntityValidationError):
        Agent(name="partner", body_parts={"head": ((0.0, math.nan, 0.0), 0.9)})
    with pytest.raises(EntityValidationError):
        Agent(name="partner", body_parts={"head": ((0.0, 0.0, 0.0), 1.5)})
    with pytest.raises(EntityValidationError):
        Agent(name="partner", body_parts={"left hand": ((0.0, 0.0, 0.0), 0.5)})


def test_relation_default_name_and_fields() -> None:
    rel = Relation(
        subject="robot", verb="gives", object="octopus", place="partner", manner="slowly"
    )
    assert rel.name == "robot gives octopus partner"
    assert rel.referenced() == ("robot", "octopus", "partner")
    assert Relation(subject="duck", verb="on", object="table1").name == "duck on table1"
    with pytest.raises(EntityValidationError):
        Relation(subject="duck", verb="", object="table1")
    with pytest.raises(EntityValidationError):
        Relation(subject="duck", verb="on", object="table1", time_s=math.nan)


@pytest.mark.parametrize(
    "entity",
    [
        Entity(name="thing", properties={"a": 1, "b": [1, "x", None], "c": {"d": True}}),
        Object(
            name="duck",
            position=(0.1, 0.2, 0.3),
            valence=0.5,
            area="human",
            lifetime_s=2.0,
            stamp=Stamp(3.0, "perception"),
        ),
        Agent(
            name="partner",
            body_parts={"head": ((0.0, 0.0, 1.0), 0.9)},
            properties={"emotions": {"happy": 0.5}},
        ),
        Action(name="give"),
        Relation(subject="partner", verb="holds", object="duck", time_s=1.5),
    ],
)
def test_json_round_trip_is_exact(entity: Entity) -> None:
    data = entity.to_json()
    import json

    assert json.loads(json.dumps(data)) == data  # plain JSON
    assert entity_from_json(data) == entity


def test_entity_from_json_rejects_unknown_kind_and_fields() -> None:
    with pytest.raises(EntityValidationError, match="unknown"):
        entity_from_json({"kind": "spaceship", "name": "x"})
    with pytest.raises(EntityValidationError, match="unknown fields"):
        entity_from_json({"kind": "object", "name": "x", "colour_rgb": [1, 0, 0]})


def test_evolve_changes_only_what_is_given_and_validates_it() -> None:
    duck = Object(name="duck", position=(0.1, 0.2, 0.3), properties={"score": 1})
    moved = duck.evolve({"position": (0.0, 0.0, 0.0), "score": None, "mood": "ok"})
    assert moved.position == (0.0, 0.0, 0.0) and duck.position == (0.1, 0.2, 0.3)
    assert dict(moved.properties) == {"mood": "ok"}
    assert moved.valence == duck.valence and moved.name == duck.name
    with pytest.raises(EntityValidationError, match="outside"):
        duck.evolve({"valence": 7})
    with pytest.raises(PropertyTypeError):
        duck.evolve({"blob": object()})
