"""Stimuli from the OPC: the real pps_bt.knowledge store and duck-typed stand-ins."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from pps_bt.knowledge import OPC, Agent, Object
from pps_bt.pps import (
    BODY_PART_RADII_M,
    DEFAULT_BODY_PART_RADIUS_M,
    DEFAULT_OBJECT_RADIUS_M,
    StimulusError,
    body_part_radius,
    stimuli_from_opc,
)


@pytest.fixture()
def opc() -> OPC:
    store = OPC()
    store.add(Agent(name="partner",
                    body_parts={"right_hand": ((-0.5, 0.2, 0.1), 0.9),
                                "left_hand": ((-0.5, -0.2, 0.1), 0.8),
                                "head": ((-0.6, 0.0, 0.4), 1.0)},
                    properties={"valence": {"right_hand": -1.0, "left_hand": -0.5,
                                            "head": 1.0},
                                "contactable": ["right_hand"]}))
    store.add(Agent(name="icub", body_parts={"head": ((0.0, 0.0, 0.3), 1.0)},
                    properties={"valence": 0.0}))
    store.add(Object(name="duck", position=(-0.3, 0.1, 0.05), dimensions=(0.1, 0.08, 0.06),
                     valence=0.5, contactable=True))
    store.add(Object(name="gone", position=(0.0, 0.0, 0.0), present=False))
    store.add(Object(name="unlocalised"))
    store.add(Object(name="box", position=(-0.4, 0.0, 0.0)))
    return store


def test_real_opc(opc):
    stimuli = {s.name: s for s in stimuli_from_opc(opc)}
    assert set(stimuli) == {"partner/right_hand", "partner/left_hand", "partner/head", "duck",
                            "box"}
    rh, lh, head = (stimuli[f"partner/{p}"] for p in ("right_hand", "left_hand", "head"))
    assert (rh.valence, rh.contactable, rh.radius) == (-1.0, True, 0.035)
    assert (lh.valence, lh.contactable) == (-0.5, False)
    assert head.radius == BODY_PART_RADII_M["head"] == 0.10 and head.valence == 1.0
    np.testing.assert_allclose(rh.p_root, (-0.5, 0.2, 0.1))
    duck = stimuli["duck"]
    assert duck.radius == pytest.approx(0.5 * np.linalg.norm([0.1, 0.08, 0.06]))
    assert (duck.valence, duck.contactable) == (0.5, True)
    assert stimuli["box"].radius == DEFAULT_OBJECT_RADIUS_M


def test_confidence_filter(opc):
    names = {s.name for s in stimuli_from_opc(opc, min_confidence=0.85)}
    assert "partner/left_hand" not in names and "partner/right_hand" in names


def test_agent_without_valence_is_rejected_unless_defaulted():
    store = OPC()
    store.add(Agent(name="stranger", body_parts={"head": ((-0.6, 0.0, 0.4), 1.0)}))
    with pytest.raises(StimulusError, match="valence"):
        stimuli_from_opc(store)
    (s,) = stimuli_from_opc(store, default_agent_valence=0.0)
    assert s.valence == 0.0 and not s.contactable


@dataclass
class FakeAgent:
    name: str
    body_parts: dict[str, Any]
    valence: Any = 0.0
    present: bool = True


@dataclass
class FakeObject:
    name: str
    position: Any
    dimensions: Any
    valence: Any
    contactable: Any = False
    present: bool = True


@dataclass
class FakeOPC:
    agents_: list[Any] = field(default_factory=list)
    objects_: list[Any] = field(default_factory=list)

    def agents(self) -> list[Any]:
        return self.agents_

    def objects(self) -> list[Any]:
        return self.objects_


def test_duck_typed_store():
    fake = FakeOPC([FakeAgent("bob", {"hand_l": ((0.1, 0.2, 0.3), 1.0)}, valence=0.25)],
                   [FakeObject("cup", (0.0, 0.1, 0.2), (0.08, 0.08, 0.1), -0.3)])
    bob, cup = stimuli_from_opc(fake)
    assert bob.name == "bob/hand_l" and bob.radius == DEFAULT_BODY_PART_RADIUS_M
    assert bob.valence == 0.25 and not cup.contactable


@pytest.mark.parametrize(
    "bad",
    [
        FakeOPC([FakeAgent("bob", {"hand": ((np.nan, 0.0, 0.0), 1.0)})]),
        FakeOPC([FakeAgent("bob", {"hand": ((0.0, 0.0, 0.0), 1.0)}, valence=2.0)]),
        FakeOPC([FakeAgent("bob", {"hand": ((0.0, 0.0, 0.0), 1.0)}, valence={"head": 0.0})]),
        FakeOPC([FakeAgent("bob", {"hand": "nowhere"})]),
        FakeOPC([], [FakeObject("cup", (0.0, 0.0, 0.0), (0.1, 0.1, 0.1), None)]),
        FakeOPC([], [FakeObject("cup", (0.0, 0.0, 0.0), (-0.1, 0.1, 0.1), 0.0)]),
    ],
)
def test_bad_entities_are_rejected(bad):
    with pytest.raises(StimulusError):
        stimuli_from_opc(bad)


def test_object_missing_a_field_is_rejected():
    @dataclass
    class NoValence:
        name: str = "thing"
        position: tuple[float, float, float] = (0.0, 0.0, 0.0)
        dimensions: tuple[float, float, float] = (0.1, 0.1, 0.1)

    with pytest.raises(StimulusError, match="valence"):
        stimuli_from_opc(FakeOPC([], [NoValence()]))


def test_body_part_radii():
    assert body_part_radius("head") == 0.10
    assert body_part_radius("right_hand") == 0.035
    assert body_part_radius("left_elbow") == DEFAULT_BODY_PART_RADIUS_M
    assert body_part_radius("right_hand", {"right_hand": 0.05}) == 0.05
