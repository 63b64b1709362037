"""Losing the object and getting it back, tick by tick against scripted worlds: the grip
guard during the offer, the re-detect / re-plan / re-grasp / give again, an object that
fell out of reach, retries running out, and the drop judged by where perception sees
the object (landed next to the basket: picked up and dropped again)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from behaviors_cases import (
    FailureReason,
    Outcome,
    give_world,
    holds,
    manual,
    receive_world,
    release,
    setup_all,
    tick,
)

from pps_bt.behaviors import (
    GIVE_SUBTASKS,
    TAKEN,
    AfterLoss,
    GoalInputs,
    GripGuard,
    HandoverConfig,
    ObjectLoss,
    PlacedIn,
    Region,
    give_tree,
    receive_tree,
    set_task,
)
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.behaviors.testing import ScriptedSpeech
from pps_bt.knowledge import Agent, Object

FAST = HandoverConfig(find_timeout_s=1.0, take_timeout_s=1.0, partner_timeout_s=2.0,
                      settle_s=0.5, placed_watch_s=1.0)
ON_TABLE = (-0.28, -0.10, 0.02)          # where the dropped octopus lands [m, root frame]
BASKET = Region("basket", (-0.30, 0.36, -0.02), (0.085, 0.085, 0.09), hides_contents=True)


class Grip:
    """The scripted hand: lost or holding, read by the trees' grip test."""

    def __init__(self) -> None:
        self.lost = False
        self.checks = 0

    def __call__(self, inputs: GoalInputs) -> str | None:
        self.checks += 1
        return "the right hand feels nothing (finger curl 0.97)" if self.lost else None


def _said(result: Any) -> list[str]:
    return [text for _, who, text in result.transcript if who == "robot"]


def _holding(opc: Any) -> Any:
    agent = opc.get("icub")
    assert isinstance(agent, Agent)
    return agent.properties.get("holding")


def _give_with_drops(drops: int, land: tuple[float, float, float] = ON_TABLE,
                     area: str = "robot") -> tuple[Any, Any, Grip]:
    """Give world whose first ``drops`` offers end with the octopus slipping out 0.3 s
    after the offer (the partner never takes those); the next offer is taken."""
    w, skills = give_world(partner_takes_after_s=None)
    grip = Grip()

    def grasped(goal: Any) -> None:
        grip.lost = False
        holds(w.opc, "icub", "octopus")

    def slip() -> None:
        grip.lost = True
        w.opc.set("octopus", position=land, area=area)

    offers = [Outcome(5, effect=lambda g: w.at(w.backend.time + 0.3, slip))
              for _ in range(drops)]
    offers.append(Outcome(5, effect=lambda g: w.at(w.backend.time + 0.5, lambda: holds(
        w.opc, "partner", "octopus"))))
    skills = dataclasses.replace(
        skills, grip=grip,
        grasp=w.spec("grasp", [Outcome(5, effect=grasped)] * (drops + 1),
                     goal=lambda inputs: inputs.candidate),
        offer=w.spec("offer", offers))
    return w, skills, grip


def test_a_drop_while_waiting_for_the_partner_is_said_and_the_task_runs_again():
    w, skills, grip = _give_with_drops(1)
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success", result.message
    said = _said(result)
    assert said.count("I have the OCTOPUS on my table. I will give it to you.") == 2
    assert "I dropped the OCTOPUS." in said
    assert said.index("I dropped the OCTOPUS.") == 1
    assert "You did not take the OCTOPUS. I will put it back." not in said
    assert len(w.plans) == 2 and w.skills["grasp"].starts == 2     # re-planned, re-grasped
    assert w.skills["offer"].starts == 2 and w.skills["put_back"].starts == 0
    assert w.skills["release"].starts == 1                         # only once it was taken
    # the second plan came after the settling time past the drop, from where it fell
    assert w.plans[1] >= w.plans[0] + FAST.settle_s
    assert result.outcomes(*GIVE_SUBTASKS)["Give"] == "SUCCESS"


def test_the_loss_clears_the_robots_belief_that_it_holds_the_object():
    w, skills, grip = _give_with_drops(1)
    seen: list[tuple[float, Any, bool]] = []
    w.runtime.add_reactive(lambda obs: seen.append((obs.time, _holding(w.opc), any(
        r.subject == "icub" for r in w.opc.relations(verb="holds")))), name="watch")
    w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    lost_at = next(t for t, held, rel in seen if t > 1.0 and held is None and not rel)
    assert any(t < lost_at and held == "octopus" for t, held, _ in seen)
    assert any(t > lost_at and held == "octopus" for t, held, _ in seen)   # grasped again


def test_a_drop_out_of_reach_fails_cleanly_with_the_reason():
    w, skills, _ = _give_with_drops(1, land=(-0.90, 0.0, 0.02), area="human")
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "failure"
    assert "fell out of reach" in result.message and "human" in result.message
    assert _said(result)[-1] == "The OCTOPUS fell out of my reach."
    assert w.skills["grasp"].starts == 1 and w.skills["put_back"].starts == 0


def test_drops_every_time_end_after_the_fetch_attempts():
    cfg = dataclasses.replace(FAST, fetch_attempts=2)
    w, skills, _ = _give_with_drops(5)
    result = w.runtime.run(give_tree(skills, cfg), time_limit_s=60.0)
    assert result.outcome == "failure"
    assert "lost the object: the right hand feels nothing" in result.message
    assert _said(result).count("I dropped the OCTOPUS.") == 2
    assert w.skills["grasp"].starts == 2 and w.skills["put_back"].starts == 0


def test_without_a_grip_test_a_silent_drop_is_not_noticed():
    """The guard is what notices: the same world without it waits for the partner and
    puts back (the old behaviour), which is why the assembly gives one."""
    w, skills, _ = _give_with_drops(1)
    skills = dataclasses.replace(skills, grip=None)
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert "I dropped the OCTOPUS." not in _said(result)
    assert w.skills["grasp"].starts == 1


def test_one_bad_reading_is_not_a_drop():
    m = manual(speech=ScriptedSpeech([]))
    set_task(object="octopus")
    m.opc.add(Object(name="octopus", position=(-0.3, 0.0, 0.02)), source="test")
    readings = iter([None, "bad", None, "bad", "bad"])
    loss = ObjectLoss()

    from pps_bt.behaviors.conditions import PartnerHolding
    from pps_bt.behaviors.idioms import WaitUntil

    guard = setup_all(GripGuard(WaitUntil(PartnerHolding(), 10.0),
                                lambda inputs: next(readings), loss), m)
    assert [tick(guard) for _ in range(4)] == ["RUNNING"] * 4
    assert not loss.pending
    assert tick(guard) == "FAILURE"
    assert loss.pending and loss.count == 1 and guard.feedback_message == "lost the grip: bad"
    with pytest.raises(BehaviorConfigError):
        GripGuard(guard, lambda inputs: None, loss, confirm_ticks=0)


# ---------------------------------------------------------------------------- placement
def _placed(position: tuple[float, float, float] | None, visibility: str | None,
            region: Region = BASKET) -> tuple[list[str], ObjectLoss, Any]:
    m = manual(speech=ScriptedSpeech([]))
    set_task(object="duck")
    if position is not None:
        props = {} if visibility is None else {"visibility": visibility}
        m.opc.add(Object(name="duck", position=position, properties=props), source="test")
    loss = ObjectLoss()
    node = setup_all(PlacedIn(region, loss, watch_s=1.0, settle_s=0.2, confirm_ticks=2), m)
    out = []
    for _ in range(14):
        out.append(tick(node))
        m.clock.t += 0.1
        if out[-1] != "RUNNING":
            break
    return out, loss, node


def test_seen_in_the_basket_is_a_success():
    out, loss, node = _placed((-0.31, 0.35, 0.0), "seen")
    assert out[-1] == "SUCCESS" and len(out) == 4 and not loss.pending


def test_seen_outside_the_basket_is_a_loss():
    out, loss, node = _placed((-0.30, 0.15, 0.0), "seen")
    assert out[-1] == "FAILURE" and loss.pending and "outside the basket" in loss.why


def test_not_seen_counts_as_inside_only_for_a_region_that_hides_its_contents():
    out, loss, node = _placed((-0.30, 0.15, 0.0), "missing")  # a stale sighting
    assert out[-1] == "SUCCESS" and len(out) == 11 and "hides" in node.feedback_message
    open_box = dataclasses.replace(BASKET, hides_contents=False)
    out, loss, node = _placed((-0.30, 0.15, 0.0), "missing", open_box)
    assert out[-1] == "FAILURE" and not loss.pending


def test_a_region_checks_its_values():
    with pytest.raises(BehaviorConfigError):
        Region("basket", (0.0, 0.0), (0.1, 0.1, 0.1))  # type: ignore[arg-type]
    with pytest.raises(BehaviorConfigError):
        Region("basket", (0.0, 0.0, 0.0), (0.1, 0.0, 0.1))
    assert BASKET.contains((-0.30, 0.40, 0.05)) and not BASKET.contains((-0.30, 0.20, 0.0))


def test_a_duck_that_landed_next_to_the_basket_is_picked_up_and_dropped_again():
    w, skills = receive_world()
    grip = Grip()
    landing = iter([(-0.30, 0.18, 0.0), (-0.30, 0.36, -0.01)])  # beside, then in it

    def dropped(goal: Any) -> None:
        release(w.opc, "duck")
        w.opc.set("duck", position=next(landing), area="robot")

    plans: list[float] = []

    def plan(inputs: GoalInputs) -> Any:
        plans.append(inputs.time_s)
        return lambda: ["candidate 0"]

    skills = dataclasses.replace(
        skills, drop=w.spec("drop", [Outcome(10, effect=dropped)] * 2), target=BASKET,
        grip=grip, plan=plan,
        grasp=w.spec("grasp", [Outcome(5, effect=lambda g: holds(w.opc, "icub", "duck"))],
                     goal=lambda inputs: inputs.candidate))
    result = w.runtime.run(receive_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success", result.message
    said = _said(result)
    assert said[-2:] == ["The DUCK did not land in the basket.", "I put the DUCK in the basket."]
    assert w.skills["drop"].starts == 2 and w.skills["grasp"].starts == 1 and len(plans) == 1


def test_a_drop_without_a_way_to_pick_it_up_again_fails_with_where_it_is():
    w, skills = receive_world()

    def dropped(goal: Any) -> None:
        release(w.opc, "duck")
        w.opc.set("duck", position=(-0.30, 0.18, 0.0), area="robot")

    skills = dataclasses.replace(skills, drop=w.spec("drop", [Outcome(10, effect=dropped)]),
                                 target=BASKET)
    result = w.runtime.run(receive_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "failure"
    assert "outside the basket" in result.message
    assert "I put the DUCK in the basket." not in _said(result)


class Gaze:
    def __init__(self) -> None:
        self.points: list[tuple[float, ...]] = []

    def set_gaze(self, p_root: Any) -> None:
        self.points.append(tuple(p_root))


def test_after_a_loss_the_robot_waits_looks_and_wants_a_fresh_sighting():
    gaze = Gaze()
    m = manual(speech=ScriptedSpeech([]), gaze=gaze)
    set_task(object="octopus")
    m.opc.add(Object(name="octopus", position=(-0.46, 0.05, 0.11),      # stale: at the palm
                     properties={"visibility": "out_of_view"}), source="test")
    loss = ObjectLoss()
    node = setup_all(AfterLoss(loss, settle_s=0.5, look_at=(-0.33, 0.10, -0.10), find_s=2.0), m)
    assert tick(node) == "SUCCESS" and gaze.points == []                # nothing lost
    loss.record(0.0, "the right hand feels nothing")
    out = []
    for k in range(12):
        m.clock.t = 0.1 * k
        if k == 9:
            m.opc.set("octopus", position=(-0.40, 0.02, -0.06), visibility="seen")
        out.append(tick(node))
    assert out[:9] == ["RUNNING"] * 9 and out[9] == "SUCCESS"
    assert gaze.points == [(-0.33, 0.10, -0.10)] and not loss.pending
    # seen where it landed (a placement check saw it): the gaze goes there instead
    loss.record(1.0, "outside the basket", (-0.30, 0.18, 0.0))
    m.clock.t = 1.6
    assert tick(node) == "SUCCESS" and gaze.points[-1] == (-0.30, 0.18, 0.0)


def test_an_object_that_fell_at_the_release_is_fetched_and_given_again():
    """The partner's hand near the object read as a grip: the robot let go, the object
    fell on the table; seen lying there, it is a loss: picked up and given again."""
    w, skills, grip = _give_with_drops(0)
    drops = iter([True, False])

    def released(goal: Any) -> None:
        release(w.opc, "octopus")
        if next(drops):                        # fell: seen on the table, nobody holds it
            w.opc.set("octopus", position=ON_TABLE, area="robot")
        else:
            holds(w.opc, "partner", "octopus")

    def offered(goal: Any) -> None:
        w.at(w.backend.time + 0.3, lambda: holds(w.opc, "partner", "octopus"))

    skills = dataclasses.replace(
        skills, release=w.spec("release", [Outcome(2, effect=released)] * 2),
        offer=w.spec("offer", [Outcome(5, effect=offered)] * 2),
        grasp=w.spec("grasp", [Outcome(5, effect=lambda g: holds(w.opc, "icub", "octopus"))] * 2,
                     goal=lambda inputs: inputs.candidate))
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success", result.message
    assert "Oops, the OCTOPUS fell." in _said(result)
    assert w.skills["release"].starts == 2 and w.skills["grasp"].starts == 2
    assert len(w.plans) == 2


def test_a_grip_lost_to_the_partners_hand_is_a_handover_not_a_drop():
    """The partner pulls the octopus out before the OPC says they hold it: the grip test
    says TAKEN, the release finds the hand empty, and the give succeeds."""
    w, skills = give_world(partner_takes_after_s=None)
    state = {"taken": False}

    def check(inputs: GoalInputs) -> str | None:
        return TAKEN if state["taken"] else None

    def offered(goal: Any) -> None:
        w.at(w.backend.time + 0.4, lambda: state.update(taken=True))
        # seen in the partner's hand a moment later (after the robot's hand felt it go)
        w.at(w.backend.time + 0.65, lambda: holds(w.opc, "partner", "octopus"))

    skills = dataclasses.replace(
        skills, grip=check, offer=w.spec("offer", [Outcome(5, effect=offered)]),
        release=w.spec("release", [Outcome(2, FailureReason.NOT_HELD)]))
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success", result.message
    assert result.outcomes(*GIVE_SUBTASKS)["Give"] == "SUCCESS"
    assert "I dropped the OCTOPUS." not in _said(result)
    assert w.skills["release"].starts == 1 and w.skills["grasp"].starts == 1
    assert _holding(w.opc) is None
