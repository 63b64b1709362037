"""HandOnHeldObject, the perception stage that keeps what the robot holds at its palm:
it yields to the eyes (the object seen away from the palm is out of the hand) and writes
back a held object the tracker forgot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pps_bt.experiments.handover import HandOnHeldObject
from pps_bt.knowledge import OPC, Agent, BodyPart, Object

PALM = np.array([-0.45, 0.05, 0.10])


class Hands:
    """The backend's clock and hand poses: the right palm at PALM, the left far away [m]."""

    time = 0.0

    def hand_pose(self, side: str) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = PALM if side == "right" else (-0.2, -0.3, 0.0)
        return T


@dataclass
class Inputs:
    opc: OPC


def _world(holding: str | None) -> tuple[OPC, HandOnHeldObject]:
    opc = OPC(clock=lambda: 0.0)
    opc.add(Agent(name="icub", properties={"holding": holding} if holding else {}))
    opc.add(Agent(name="partner", body_parts={"right_hand": BodyPart((-0.9, 0.1, 0.1))}))
    opc.add(Object(name="octopus", position=(-0.33, 0.02, -0.07), label="octopus",
                   dimensions=(0.06, 0.06, 0.05), properties={"visibility": "missing"}))
    return opc, HandOnHeldObject(Hands())  # type: ignore[arg-type]


def _at(opc: OPC) -> np.ndarray:
    obj = opc.get("octopus")
    assert isinstance(obj, Object) and obj.position is not None
    return np.asarray(obj.position)


def test_a_held_object_is_kept_at_the_palm_until_it_is_seen_elsewhere():
    opc, stage = _world("octopus")
    stage.process(Inputs(opc))
    assert np.allclose(_at(opc), PALM)
    # the tracker sees it on the table, 30 cm from the palm: it is not in the hand
    opc.set("octopus", position=(-0.40, 0.30, -0.06), visibility="seen")
    stage.process(Inputs(opc))
    assert np.allclose(_at(opc), (-0.40, 0.30, -0.06))
    opc.set("octopus", visibility="occluded")                 # and stays out of it
    stage.process(Inputs(opc))
    assert np.allclose(_at(opc), (-0.40, 0.30, -0.06))


def test_a_held_object_the_tracker_forgot_is_written_back_at_the_palm():
    opc, stage = _world(None)
    stage.process(Inputs(opc))                                # not held: nothing written
    assert np.allclose(_at(opc), (-0.33, 0.02, -0.07))
    opc.set("icub", holding="octopus")
    opc.delete("octopus")                                     # unseen too long: forgotten
    stage.process(Inputs(opc))
    obj = opc.get("octopus")
    assert isinstance(obj, Object) and obj.label == "octopus" and obj.present
    assert np.allclose(_at(opc), PALM) and obj.dimensions == (0.06, 0.06, 0.05)


def test_the_partner_holds_it_once_their_hand_stayed_on_it():
    opc, stage = _world("octopus")
    hands = stage.world
    seen = []
    for k in range(10):
        hands.time = 0.1 * k  # type: ignore[misc]
        near = PALM + (0.0, 0.06, 0.0) if k in (1, 3, 4, 5, 6, 7, 8, 9) else PALM + (0, 0.3, 0)
        opc.set("partner", body_parts={"right_hand": BodyPart(tuple(near))})
        stage.process(Inputs(opc))
        seen.append(bool(opc.relations("partner", "holds", "octopus")))
    # a hand passing by (k = 1) is no grip; 0.5 s on the object (k = 3..8) is
    assert seen == [False] * 8 + [True] * 2
