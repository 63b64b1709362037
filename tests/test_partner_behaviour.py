"""The reactive partner on real physics: it takes, gives, waits and interferes.

The robot's arm follows scripted joint paths (the demo's side grasp: mink postures and
minimum-jerk blends), so every outcome here is the simulator's contacts and welds, not a
script's timing: the partner lets go only when the robot's fingers hold the duck, and
grabs only when its hand is on it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest

from pps_bt.demo import reach_posture
from pps_bt.sim import PROPS, MotionError, SimError, UnknownNameError, UnknownPropError, World
from pps_bt.sim.hand import FINGERS
from pps_bt.sim.partner_behaviour import (
    INTERFERENCE_KINDS,
    BehaviourConfig,
    Interference,
    InterferencePlan,
    PartnerBehaviour,
    PartnerTrial,
    robot_holds,
)

Posture = dict[str, float]

TRIAL = PartnerTrial.sample(3)  # a drawn partner: 1.71 m, seat offset (1, 5 cm, -0.08 rad)


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    w = World(TRIAL.world_config(seed=0, partner_holds="duck"))
    yield w
    w.close()


def _blend(a: Posture, b: Posture, s: float) -> Posture:
    t = min(max(s, 0.0), 1.0)
    m = t**3 * (10 - 15 * t + 6 * t * t)
    return {k: a[k] + m * (b[k] - a[k]) for k in a.keys() & b.keys()}


def _run(
    world: World,
    partner: PartnerBehaviour,
    seconds: float,
    q: Callable[[float], Posture] | None = None,
    closure: Callable[[float], float] | None = None,
    until: Callable[[], bool] | None = None,
) -> None:
    """Step for ``seconds`` [s] (or until ``until()``): the partner reacts each period,
    the arm follows ``q(s)`` (s: share of the time gone) and the hand ``closure(t)``."""
    t0, n = world.time, round(seconds / world.control_dt)
    for _ in range(n):
        if until is not None and until():
            return
        if q is not None:
            world.set_joint_references(q((world.time - t0) / seconds))
        if closure is not None:
            world.set_hand_closure("right", closure(world.time - t0))
        partner.step()
        world.step()


def _grasp_postures(world: World) -> tuple[Posture, Posture, Posture]:
    """Home, pre-grasp and grasp postures of the demo's side grasp on the duck where it is."""
    home = world.joint_references()
    duck = world.prop_pose("duck")[:3, 3]
    R = world.hand_pose("right")[:3, :3]
    side, fingers = -R[:, 2], R[:, 0]  # duck -> palm; along the fingers
    grasp = duck + side * (PROPS["duck"].dimensions[1] / 2 + 0.004) - fingers * 0.03
    pre = reach_posture(home, grasp + side * 0.07, R)
    return home, pre, reach_posture({**home, **pre}, grasp, R)


def _robot_reaches_open(world: World, partner: PartnerBehaviour) -> tuple[Posture, Posture]:
    """The partner presents the duck; the robot's open hand goes round it."""
    _run(world, partner, 6.0, until=lambda: partner.state == "presenting")
    assert partner.state == "presenting"
    home, pre, goal = _grasp_postures(world)
    _run(world, partner, 1.8, q=lambda s: _blend(home, pre, s))
    _run(world, partner, 0.9, q=lambda s: _blend(pre, goal, s))
    return home, goal


def test_partner_keeps_the_duck_until_the_robot_closes_on_it(world: World) -> None:
    world.reset()
    partner = PartnerBehaviour(world)
    partner.give()
    home, goal = _robot_reaches_open(world, partner)
    # The open hand is round the duck, for 1.5 s: the partner does not let go.
    _run(world, partner, 1.5, q=lambda s: goal)
    assert world.human.holding()["right"] == "duck"
    assert partner.report().first("release") is None
    # The fingers close on it: the partner lets go, and the duck goes home with the robot.
    _run(world, partner, 1.5, q=lambda s: goal, closure=lambda t: min(1.0, t / 0.6))
    assert partner.report().kinds()[-2:] == ["release", "withdraw"]
    assert world.human.holding()["right"] is None
    _run(world, partner, 2.5, q=lambda s: _blend(goal, home, s))
    duck, palm = world.prop_pose("duck")[:3, 3], world.hand_pose("right")[:3, 3]
    assert np.linalg.norm(duck - palm) < 0.06
    assert robot_holds(world) == "duck"
    assert partner.state == "rest"  # its hand is back at rest and handed back
    assert world.human.steered() == {}


def test_partner_takes_what_the_robot_offers(world: World) -> None:
    world.reset()
    partner = PartnerBehaviour(world)
    partner.give()
    home, goal = _robot_reaches_open(world, partner)
    _run(world, partner, 1.5, q=lambda s: goal, closure=lambda t: min(1.0, t / 0.6))
    _run(world, partner, 2.5, q=lambda s: _blend(goal, home, s))
    assert robot_holds(world) == "duck"
    # The robot brings the duck back out and holds it still: the partner takes it.
    partner.take()
    _run(world, partner, 2.0, q=lambda s: _blend(home, goal, s))
    assert partner.report().first("grab") is None  # not while it moves
    _run(world, partner, 5.0, q=lambda s: goal, until=lambda: partner.state == "holding_on")
    events = partner.report()
    grab, reach = events.first("grab"), events.first("reach")
    assert grab is not None and reach is not None and grab.time_s > reach.time_s
    assert world.human.holding()["right"] == "duck"
    # Grabbed where its hand is on the duck's surface, not through the robot's fingers.
    hand = world.human.parts()["right_hand"][0]
    T = world.prop_pose("duck")
    local = np.abs(T[:3, :3].T @ (hand - T[:3, 3])) - 0.5 * np.asarray(PROPS["duck"].dimensions)
    assert 0.02 < np.linalg.norm(np.maximum(local, 0.0)) < 0.035 + 0.016
    robot_hand = [
        world.model.body(i).name
        for i in range(world.model.nbody)
        if world.model.body(i).name.startswith(
            ("icub/r_hand_dh", *(f"icub/r_{f}_" for f in FINGERS))
        )
    ]
    assert len(robot_hand) == 1 + 2 + 4 * 3  # palm, thumb, four fingers
    assert sum(world.contacts("human_right_hand", b) for b in robot_hand) == 0
    # The robot opens its hand and goes home: the duck stays in the partner's hand.
    _run(world, partner, 0.6, q=lambda s: goal, closure=lambda t: max(0.0, 1 - t / 0.4))
    _run(world, partner, 2.5, q=lambda s: _blend(goal, home, s))
    assert partner.report().kinds()[-1] == "withdraw"
    assert partner.state == "keeping"
    duck = world.prop_pose("duck")[:3, 3]
    hand = world.human.parts()["right_hand"][0]
    assert world.human.holding()["right"] == "duck"
    assert np.linalg.norm(duck - hand) < 0.12  # in the hand, not on the floor
    assert np.linalg.norm(world.prop_velocity("duck")[:3]) < 0.05
    assert robot_holds(world) is None


def test_partner_withdraws_holding_when_the_robot_never_takes(world: World) -> None:
    world.reset()
    partner = PartnerBehaviour(world, BehaviourConfig(patience_s=1.5))
    partner.give()
    _run(world, partner, 6.0, until=lambda: partner.state == "keeping")
    events = partner.report()
    assert events.kinds() == ["offer", "gave_up", "withdraw"]
    assert events.events[-1].detail == "holding"
    _run(world, partner, 2.0)  # the robot's hand stays home: still no letting go
    assert world.human.holding()["right"] == "duck"
    duck = world.prop_pose("duck")[:3, 3]
    assert np.linalg.norm(duck - world.human.parts()["right_hand"][0]) < 0.12


def test_a_seeded_plan_is_reproducible() -> None:
    draws = [InterferencePlan.draw(np.random.default_rng(s), share=0.3) for s in range(200)]
    again = [InterferencePlan.draw(np.random.default_rng(s), share=0.3) for s in range(200)]
    assert draws == again
    share = np.mean([bool(p.interferences) for p in draws])
    assert 0.2 < share < 0.4
    kinds = {p.interferences[0].kind for p in draws if p.interferences}
    assert kinds == set(INTERFERENCE_KINDS)
    assert PartnerTrial.sample(11) == PartnerTrial.sample(11)
    assert PartnerTrial.sample(11) != PartnerTrial.sample(12)


def test_same_plan_same_events(world: World) -> None:
    plan = InterferencePlan.draw(np.random.default_rng(1), share=1.0)
    assert plan.interferences
    runs = []
    for _ in range(2):
        world.reset()
        partner = PartnerBehaviour(world, plan=plan)
        partner.give()
        _run(world, partner, 2.5)
        runs.append(partner.report().events)
    assert runs[0] == runs[1]


def _interfere(
    world: World, kind: str, goal: str = "idle", seconds: float = 3.0, at_s: float = 0.3
) -> tuple[PartnerBehaviour, list[dict[str, np.ndarray]]]:
    world.reset()
    spec = Interference(kind, at_s=at_s, hold_s=1.0)  # type: ignore[arg-type]
    partner = PartnerBehaviour(world, plan=InterferencePlan((spec,)))
    getattr(partner, goal)()
    seen = []
    for _ in range(round(seconds / world.control_dt)):
        partner.step()
        world.step()
        parts = {k: p for k, (p, _) in world.human.parts().items()}
        parts["touch"] = np.array(max(world.skin_pressures().values()))
        parts["robot_hand"] = world.hand_pose("right")[:3, 3]
        seen.append(parts)
    return partner, seen


def test_head_leans_in_toward_the_robot_hand(world: World) -> None:
    partner, seen = _interfere(world, "head_lean_in")
    gap = [float(np.linalg.norm(s["head"] - s["robot_hand"])) for s in seen]
    assert min(gap) < gap[0] - 0.10  # 15 cm asked; the lean is on a sphere about the hip
    assert gap[-1] > min(gap) + 0.05  # and it leans back after the hold
    assert partner.report().kinds() == ["interfere:head_lean_in", "interfere_end:head_lean_in"]
    # While offering far out the partner already leans: leaning in still brings the head
    # closer, and the offering hand still gets to the handover point.
    handover = np.asarray(BehaviourConfig().handover_point)
    gaps, hands = {}, {}
    for kind in ("head_lean_in", None):
        world.reset()
        plan = InterferencePlan(() if kind is None else (Interference(kind, 2.0, 1.0),))
        partner = PartnerBehaviour(world, plan=plan)
        partner.give()
        partner.look_at_robot_hand()
        _run(world, partner, 2.8)
        gaze = partner.gaze_point
        assert gaze is not None  # it looks at the robot's hand
        assert np.linalg.norm(gaze - world.hand_pose("right")[:3, 3]) < 0.005
        head = world.human.parts()["head"][0]
        gaps[kind] = float(np.linalg.norm(head - world.hand_pose("right")[:3, 3]))
        hands[kind] = float(np.linalg.norm(world.human.parts()["right_hand"][0] - handover))
    assert gaps["head_lean_in"] < gaps[None] - 0.08
    assert hands["head_lean_in"] < 0.01 and hands[None] < 0.01


def test_left_hand_goes_in_the_way_and_the_push_is_felt(world: World) -> None:
    _, seen = _interfere(world, "left_hand_in_way", goal="give")
    start = seen[0]["left_hand"]
    moved = max(float(np.linalg.norm(s["left_hand"] - start)) for s in seen)
    assert moved > 0.2
    _, seen = _interfere(world, "push_arm")
    assert max(float(s["touch"]) for s in seen) > 0.1  # the forearm's skin feels the hand
    assert all(float(s["touch"]) == 0.0 for s in seen[:10])


def test_pull_back_and_walk_away(world: World) -> None:
    partner, seen = _interfere(world, "pull_back", goal="give", seconds=6.0)
    assert "interfere:pull_back" in partner.report().kinds()
    x = [float(s["right_hand"][0]) for s in seen]
    handover = BehaviourConfig().handover_point[0]
    assert min(x[-25:]) > handover - 0.01  # back at the handover point after the pull
    assert min(x) < handover - 0.08  # drawn back toward the partner meanwhile
    assert world.human.holding()["right"] == "duck"
    # It leaves while it presents the duck at the handover point, 0.6 m from its rest.
    partner, seen = _interfere(world, "walk_away", goal="give", seconds=14.0, at_s=2.0)
    assert partner.report().kinds()[:4] == ["offer", "interfere:walk_away", "left", "returned"]
    far = min(float(s["hip_center"][0]) for s in seen)
    assert far < -2.0  # gone from the tables
    assert abs(float(seen[-1]["hip_center"][0]) - float(seen[0]["hip_center"][0])) < 0.05
    assert world.human.holding()["right"] == "duck"  # it took the duck along, and back
    # No jump: the hand went to rest before the partner stood up and walked off (what it
    # moves beyond the hips in a period is the arm's swing, at most 3 cm).
    step = {
        k: np.linalg.norm(np.diff([s[k] for s in seen], axis=0), axis=1)
        for k in ("right_hand", "hip_center")
    }
    assert max(step["right_hand"] - step["hip_center"]) < 0.04


def test_bad_arguments_raise(world: World) -> None:
    with pytest.raises(MotionError, match="unknown interference"):
        Interference("sneeze", 1.0)  # type: ignore[arg-type]
    with pytest.raises(MotionError, match="at_s"):
        Interference("push_arm", -1.0)
    with pytest.raises(MotionError, match="share"):
        InterferencePlan.draw(np.random.default_rng(0), share=1.5)
    with pytest.raises(MotionError, match="patience_s"):
        BehaviourConfig(patience_s=0.0)
    world.reset()
    with pytest.raises(UnknownPropError, match="duck"):
        world.partner_grab("unicorn", "right")  # the message lists the world's props
    with pytest.raises(UnknownNameError, match="'right' or 'left'"):
        world.partner_release("duck", "middle")  # type: ignore[arg-type]
    assert world.human.holding()["right"] == "duck"  # nothing changed
    partner = PartnerBehaviour(world)
    world.reset()
    with pytest.raises(SimError, match="reset"):
        partner.step()
