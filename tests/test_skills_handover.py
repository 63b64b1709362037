"""The handover skills on real physics with the reactive simulated partner.

Offer and release (robot → human) and take (human → robot) of the duck. The partner is
:class:`~pps_bt.sim.partner_behaviour.PartnerBehaviour`: it reaches for an offered object
only when the robot's fingers grip it and it stays still, and lets go of the one it
offers only once the robot has gripped it for 0.3 s. The skills see the world through an
OPC that :class:`TruthOPC` fills from ground truth every period (the integration feeds it
from perception), with the working hand and the object contactable as the tree's PPS
context writes them; outcomes are checked against the simulator's ground truth.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest

from pps_bt.knowledge import OPC, Agent, BodyPart, Object
from pps_bt.sim import PROPS, World, WorldConfig
from pps_bt.sim.partner_behaviour import BehaviourConfig, PartnerBehaviour, robot_holds
from pps_bt.skills import FailureReason, Observation, SkillGoalError, SkillStatus
from pps_bt.skills.arm import ArmConfig, ReactiveArm
from pps_bt.skills.give import OfferGoal, OfferSkill, ReleaseGoal, ReleaseSkill
from pps_bt.skills.receive import TakeConfig, TakeGoal, TakeSkill

PARTS = ("head", "right_hand", "left_hand", "right_shoulder", "left_shoulder")


class TruthOPC:
    """An OPC with the partner's body parts and the props written from ground truth.

    :meth:`update` once per period: the partner (``partner``) with the parts of
    :data:`PARTS`, ``working_hand`` contactable with valence −1 and the others at 0 (what
    the tree's PPS context writes), every prop with its position, dimensions and a
    ``holder`` property (``partner/right_hand`` while the partner holds it); the handed
    object contactable with valence −1.
    """

    def __init__(self, world: World, working_hand: str = "right_hand",
                 obj: str = "duck") -> None:
        self.world, self.hand, self.obj = world, working_hand, obj
        self.hidden: set[str] = set()  # what perception has lost (props, "partner")
        self.head_from: tuple[str, np.ndarray] | None = None  # (prop, offset): head seen there
        self.opc = OPC(clock=lambda: world.time)
        self.opc.add(Agent(name="partner", body_parts=self._parts()), source="test")
        for name in world.prop_names:
            self.opc.add(Object(name=name, position=self._where(name),
                                dimensions=PROPS[name].dimensions,
                                contactable=name == obj, valence=-1.0 if name == obj else 0.0),
                         source="test")
        self.update()

    def _parts(self) -> dict[str, BodyPart]:
        parts = {p: np.asarray(v[0]) for p, v in self.world.human.parts().items()}
        if self.head_from is not None:
            parts["head"] = self.world.prop_pose(self.head_from[0])[:3, 3] + self.head_from[1]
        return {p: BodyPart(tuple(float(v) for v in parts[p]), 1.0) for p in PARTS}

    def _where(self, name: str) -> tuple[float, float, float]:
        p = self.world.prop_pose(name)[:3, 3]
        return float(p[0]), float(p[1]), float(p[2])

    def update(self) -> None:
        held = self.world.human.holding()
        valence = {p: (-1.0 if p == self.hand else 0.0) for p in PARTS}
        self.opc.set("partner", source="test", body_parts=self._parts(),
                     contactable=[self.hand], valence=valence,
                     present="partner" not in self.hidden)
        for name in self.world.prop_names:
            holder = next((f"partner/{s}_hand" for s, h in held.items() if h == name), None)
            self.opc.set(name, source="test", position=self._where(name), holder=holder,
                         present=name not in self.hidden)


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    # the duck alone: the other props of Table 2 would be PPS stimuli of the resting arm
    w = World(WorldConfig(seed=0, eyes=False, props=("duck",), partner_holds="duck"))
    yield w
    w.close()


class Scene:
    """One episode: the world reset, the right arm, the partner and the OPC."""

    def __init__(self, world: World, partner: BehaviourConfig | None = None) -> None:
        world.reset(0)
        self.world = world
        self.truth = TruthOPC(world)
        self.opc = self.truth.opc
        self.arm = ReactiveArm(world, ArmConfig(side="right"), stimuli=self.opc)
        self.partner = PartnerBehaviour(world, partner)

    def tick(self) -> None:
        """One control period: the OPC, the arm, the partner, the physics."""
        self.truth.update()
        self.arm.step()
        self.partner.step()
        self.world.step()

    def drive(self, skill: OfferSkill | ReleaseSkill | TakeSkill, max_s: float = 20.0,
              each: Callable[[], None] | None = None) -> SkillStatus:
        t_end = self.world.time + max_s
        while self.world.time < t_end:
            self.truth.update()
            self.arm.step()
            status = skill.step(Observation.from_backend(self.world))
            if each is not None:
                each()
            self.partner.step()
            self.world.step()
            if status.done:
                return status
        raise AssertionError(f"{skill.name} still {skill.status} ({skill.phase}) after {max_s} s")

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        for _ in range(round(seconds / self.world.control_dt)):
            if until is not None and until():
                return
            self.tick()

    def put_duck_in_hand(self) -> float:
        """The partner lets go of the duck, which is held in the robot's open right hand
        (the side grasp: palm on its flank) while the fingers close force-limited; returns
        the closure the grip holds at."""
        w = self.world
        self.arm.ignore_stimuli(("duck",))  # as the grasp that put it there leaves them
        self.arm.exempt_touch(("hand", "fingertips"))
        w.partner_release("duck", "right")
        closure = 0.0
        for _ in range(40):
            T = w.hand_pose("right")
            p = T[:3, 3] + T[:3, :3] @ np.array([0.015, 0.0, PROPS["duck"].dimensions[1] / 2
                                                  + 0.004])
            if closure < 0.5:
                w.set_prop_pose("duck", p)
            closure = min(0.75, closure + 0.03)
            w.set_hand_closure("right", closure)
            self.tick()
        self.run(0.5)
        assert robot_holds(w) == "duck" and w.human.holding()["right"] is None
        return closure


@pytest.fixture()
def scene(world: World) -> Scene:
    return Scene(world)


def _hand_rest(scene: Scene) -> np.ndarray:
    return np.asarray(scene.world.human.parts()["right_hand"][0])


def test_offer_goal_is_checked() -> None:
    with pytest.raises(SkillGoalError, match="side"):
        OfferGoal("middle")  # type: ignore[arg-type]
    with pytest.raises(SkillGoalError, match="p_root_hand"):
        OfferGoal("right", p_root_hand=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(SkillGoalError, match="closure"):
        ReleaseGoal("right", closure=1.5)


def test_offered_duck_is_taken_by_the_partner_and_release_verifies_it(scene: Scene) -> None:
    closure = scene.put_duck_in_hand()
    T_rest = scene.arm.hand_pose
    scene.partner.take()
    offer = OfferSkill(scene.arm, scene.opc)
    offer.start(OfferGoal("right", object_name="duck", closure=closure))
    assert scene.drive(offer) is SkillStatus.SUCCEEDED, offer.result
    r = offer.result
    assert r is not None and r.value is not None
    assert robot_holds(scene.world) == "duck"
    # the tree waits here until the OPC says the partner holds it; the arm holds still
    scene.run(8.0, until=lambda: scene.world.human.holding()["right"] == "duck")
    assert scene.world.human.holding()["right"] == "duck", scene.partner.report().kinds()
    release = ReleaseSkill(scene.arm, scene.opc)
    release.start(ReleaseGoal("right", object_name="duck", T_root_rest=T_rest,
                              closure=closure))
    assert scene.drive(release) is SkillStatus.SUCCEEDED, release.result
    rr = release.result
    assert rr is not None and rr.value is not None and rr.value.taken
    scene.run(1.0)
    # ground truth: the partner has the duck, the robot's hand is empty and at rest
    assert robot_holds(scene.world) is None
    assert scene.world.human.holding()["right"] == "duck"
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - T_rest[:3, 3]) < 0.03


def test_release_without_a_taker_reports_the_fall(scene: Scene) -> None:
    closure = scene.put_duck_in_hand()
    release = ReleaseSkill(scene.arm, scene.opc)
    release.start(ReleaseGoal("right", object_name="duck", closure=closure))
    assert scene.drive(release) is SkillStatus.FAILED
    r = release.result
    assert r is not None and r.reason is FailureReason.NOT_TAKEN, r.message
    assert "fell" in r.message
    assert robot_holds(scene.world) is None


def test_offer_with_an_empty_hand_is_not_held(scene: Scene) -> None:
    scene.world.partner_release("duck", "right")
    offer = OfferSkill(scene.arm, scene.opc)
    offer.start(OfferGoal("right", object_name="duck"))
    assert scene.drive(offer, max_s=1.0) is SkillStatus.FAILED
    assert offer.result is not None and offer.result.reason is FailureReason.NOT_HELD


def test_offer_to_a_partner_hand_out_of_reach_fails_partner_away(scene: Scene) -> None:
    scene.put_duck_in_hand()
    p0 = scene.arm.hand_pose[:3, 3].copy()
    offer = OfferSkill(scene.arm, scene.opc)
    offer.start(OfferGoal("right", object_name="duck",
                          p_root_hand=np.array([-1.4, 0.3, 0.1])))
    assert scene.drive(offer, max_s=2.0) is SkillStatus.FAILED
    assert offer.result is not None and offer.result.reason is FailureReason.PARTNER_AWAY
    scene.run(0.5)
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - p0) < 0.02  # held, not moved
    assert robot_holds(scene.world) == "duck"


def test_partner_gone_mid_offer_fails_partner_away_and_keeps_the_duck(scene: Scene) -> None:
    scene.put_duck_in_hand()
    offer = OfferSkill(scene.arm, scene.opc)
    offer.start(OfferGoal("right", object_name="duck"))

    def leave() -> None:
        if scene.world.time > 2.2:  # under way: the partner leaves (perception loses them)
            scene.truth.hidden.add("partner")

    assert scene.drive(offer, max_s=10.0, each=leave) is SkillStatus.FAILED
    r = offer.result
    assert r is not None and r.reason is FailureReason.PARTNER_AWAY, r.message
    scene.tick()
    p_end = scene.arm.hand_pose[:3, 3].copy()
    scene.run(1.0)
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - p_end) < 0.015  # held there
    assert robot_holds(scene.world) == "duck"


def test_duck_lost_on_the_way_is_not_held(scene: Scene) -> None:
    closure = scene.put_duck_in_hand()
    offer = OfferSkill(scene.arm, scene.opc)
    offer.start(OfferGoal("right", object_name="duck", closure=closure))

    def drop() -> None:
        if scene.world.time > 2.0:  # knocked out of the hand under way
            scene.world.set_prop_pose("duck", (-0.3, 0.4, -0.3))

    assert scene.drive(offer, max_s=10.0, each=drop) is SkillStatus.FAILED
    r = offer.result
    assert r is not None and r.reason is FailureReason.NOT_HELD, r.message
    assert "on the way" in r.message and robot_holds(scene.world) is None


def test_cancel_mid_offer_holds_within_a_period(scene: Scene) -> None:
    scene.put_duck_in_hand()
    offer = OfferSkill(scene.arm, scene.opc)
    offer.start(OfferGoal("right", object_name="duck"))
    for _ in range(30):  # 0.6 s: under way
        scene.truth.update()
        scene.arm.step()
        assert offer.step(Observation.from_backend(scene.world)) is SkillStatus.RUNNING
        scene.partner.step()
        scene.world.step()
    assert offer.phase == "offer"
    offer.cancel()
    assert offer.status is SkillStatus.CANCELLED
    scene.tick()
    p_cancel = scene.arm.hand_pose[:3, 3].copy()
    scene.run(1.0)
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - p_cancel) < 0.015
    assert robot_holds(scene.world) == "duck"


# ----------------------------------------------------------------------------- take
def test_robot_takes_the_duck_from_the_partners_hand(scene: Scene) -> None:
    T_start = scene.arm.hand_pose
    scene.partner.give()  # reaches out with the duck: the skill tracks it on the way
    take = TakeSkill(scene.arm, scene.opc)
    take.start(TakeGoal("duck"))
    assert scene.drive(take, max_s=20.0) is SkillStatus.SUCCEEDED, take.result
    r = take.result
    assert r is not None and r.value is not None
    assert r.value.side == "right" and r.value.verdict == "held" and r.value.pull_stops == 0
    assert r.value.T_hand_object is not None
    scene.run(1.0)
    # ground truth: the duck is gripped by the robot's hand, back at the start, and the
    # partner's hand is empty
    w = scene.world
    assert robot_holds(w) == "duck" and w.human.holding()["right"] is None
    assert np.linalg.norm(w.prop_pose("duck")[:3, 3] - scene.arm.hand_pose[:3, 3]) < 0.08
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - T_start[:3, 3]) < 0.03
    assert [e.kind for e in scene.partner.report().events].count("release") == 1


def test_partner_withdrawing_the_duck_fails_partner_away_and_backs_off(world: World) -> None:
    scene = Scene(world, BehaviourConfig(patience_s=0.5))  # offers, then keeps it
    T_start = scene.arm.hand_pose
    scene.partner.give()
    take = TakeSkill(scene.arm, scene.opc)
    take.start(TakeGoal("duck"))
    assert scene.drive(take, max_s=20.0) is SkillStatus.FAILED
    r = take.result
    assert r is not None and r.reason is FailureReason.PARTNER_AWAY, r.message
    scene.run(3.0)
    assert world.human.holding()["right"] == "duck" and robot_holds(world) is None
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - T_start[:3, 3]) < 0.03


def test_partner_who_does_not_let_go_gets_it_back_on_timeout(world: World) -> None:
    scene = Scene(world, BehaviourConfig(hold_confirm_s=60.0, patience_s=60.0))
    scene.partner.give()
    take = TakeSkill(scene.arm, scene.opc, TakeConfig(let_go_s=1.0))
    take.start(TakeGoal("duck"))
    grip: list[np.ndarray] = []

    def note_grip() -> None:
        if take.phase == "hold" and not grip:
            grip.append(scene.arm.hand_pose[:3, 3].copy())
        if grip:  # never pulled while the partner holds it
            assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - grip[0]) < 0.03

    assert scene.drive(take, max_s=20.0, each=note_grip) is SkillStatus.FAILED
    r = take.result
    assert r is not None and r.reason is FailureReason.TIMEOUT, r.message
    assert grip and "let go" in r.message
    scene.run(2.0)
    assert world.human.holding()["right"] == "duck" and robot_holds(world) is None


def test_object_lost_from_view_fails_lost_track(scene: Scene) -> None:
    scene.partner.give()
    take = TakeSkill(scene.arm, scene.opc)
    take.start(TakeGoal("duck"))
    scene.truth.hidden.add("duck")
    assert scene.drive(take, max_s=3.0) is SkillStatus.FAILED
    assert take.result is not None and take.result.reason is FailureReason.LOST_TRACK


def test_head_leaning_over_the_object_holds_the_hand_off_stalled(scene: Scene) -> None:
    # the partner's head seen leaning in over the duck (as a short partner's does): the PPS
    # keeps the fingertips from it, and the take gives up rather than pinch the duck
    scene.truth.head_from = ("duck", np.array([-0.27, -0.115, 0.115]))
    scene.partner.give()
    take = TakeSkill(scene.arm, scene.opc)
    take.start(TakeGoal("duck"))
    assert scene.drive(take, max_s=20.0) is SkillStatus.FAILED
    r = take.result
    assert r is not None and r.reason is FailureReason.STALLED, r.message
    assert r.value is not None and r.value.approach_error_m > 0.015
    scene.run(2.0)
    assert scene.world.human.holding()["right"] == "duck" and robot_holds(scene.world) is None


def test_cancel_mid_take_holds_the_open_hand_within_a_period(scene: Scene) -> None:
    scene.partner.give()
    take = TakeSkill(scene.arm, scene.opc)
    take.start(TakeGoal("duck"))
    scene.drive(take, max_s=20.0, each=lambda: take.cancel() if take.phase == "approach"
                else None)
    assert take.status is SkillStatus.CANCELLED
    scene.tick()
    p_cancel = scene.arm.hand_pose[:3, 3].copy()
    scene.run(1.0)
    assert np.linalg.norm(scene.arm.hand_pose[:3, 3] - p_cancel) < 0.015
    assert scene.world.human.holding()["right"] == "duck" and robot_holds(scene.world) is None
