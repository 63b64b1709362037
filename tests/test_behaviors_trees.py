"""The two handover trees of §4.3 end to end, with scripted skills and a scripted world:
the happy paths, a failed grasp retried with the next candidate, re-planning, the partner
who withdraws or never takes the object, the object not found, stop mid-task."""

from __future__ import annotations

import pytest
from behaviors_cases import (
    AWAY,
    IN_REACH,
    FailureReason,
    Outcome,
    give_world,
    holds,
    move_hand,
    receive_world,
)

from pps_bt.behaviors import (
    GIVE_SUBTASKS,
    RECEIVE_SUBTASKS,
    HandoverConfig,
    give_tree,
    receive_tree,
)
from pps_bt.behaviors.testing import Line, ScriptedSpeech
from pps_bt.knowledge import Agent, Object
from pps_bt.skills.skill import SkillStatus

FAST = HandoverConfig(find_timeout_s=1.0, take_timeout_s=1.0, partner_timeout_s=2.0)


def _said(result):
    return [text for _, who, text in result.transcript if who == "robot"]


def _contactable(opc):
    agent = opc.get("partner")
    assert isinstance(agent, Agent)
    return agent.properties.get("contactable")


def test_give_happy_path_releases_only_once_the_partner_holds_it():
    w, skills = give_world()
    taken = []
    w.runtime.add_reactive(lambda obs: taken.append(obs.time) if any(
        r.subject == "partner" for r in w.opc.relations()) else None, name="watch")
    result = w.runtime.run(give_tree(skills), time_limit_s=30.0)
    assert result.outcome == "success"
    assert result.outcomes(*GIVE_SUBTASKS) == dict.fromkeys(GIVE_SUBTASKS, "SUCCESS")
    assert _said(result) == ["I have the OCTOPUS on my table. I will give it to you."]
    release_start = w.skills["release"].step_times[0]
    assert taken and release_start >= taken[0]
    assert w.skills["grasp"].goals == ["candidate 0"] and len(w.plans) == 1
    assert _contactable(w.opc) is None                               # context restored


def test_a_failed_grasp_is_retried_with_the_next_candidate():
    w, skills = give_world(grasp=[Outcome(3, FailureReason.MISSED),
                                  Outcome(3, effect=lambda g: holds(w.opc, "icub", "octopus"))])
    result = w.runtime.run(give_tree(skills), time_limit_s=30.0)
    assert result.outcome == "success"
    assert w.skills["grasp"].goals == ["candidate 0", "candidate 1"] and len(w.plans) == 1


def test_every_candidate_failing_re_plans():
    w, skills = give_world(n_candidates=2, grasp=[
        Outcome(3, FailureReason.NO_GRASP), Outcome(3, FailureReason.MISSED), Outcome(3)])
    result = w.runtime.run(give_tree(skills), time_limit_s=30.0)
    assert result.outcome == "success"
    assert w.skills["grasp"].goals == ["candidate 0", "candidate 1", "candidate 0"]
    assert len(w.plans) == 2


def test_the_scene_changing_under_the_grasp_re_plans():
    w, skills = give_world(grasp=[Outcome(40), Outcome(3)])
    w.opc.add(Object(name="box", position=(-0.25, -0.05, 0.03)), source="perception.objects")
    w.at(1.0, lambda: w.opc.set("box", position=(-0.25, -0.20, 0.03)))   # pushed 15 cm
    result = w.runtime.run(give_tree(skills), time_limit_s=30.0)
    assert result.outcome == "success"
    assert w.skills["grasp"].cancels == 1 and len(w.plans) == 2
    assert any("scene changed (box)" in e.message for e in result.trace)


def test_the_partner_never_takes_it_so_it_is_put_back():
    w, skills = give_world(partner_takes_after_s=None)
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "failure"
    assert result.outcomes(*GIVE_SUBTASKS)["Give"] == "FAILURE"
    assert "You did not take the OCTOPUS. I will put it back." in _said(result)
    assert "Let me try again." in _said(result)
    assert w.skills["offer"].starts == 2 and w.skills["put_back"].starts == 1
    assert w.skills["release"].starts == 0                           # never released in the air
    assert _contactable(w.opc) is None


def test_the_partner_withdrawing_makes_the_robot_wait_and_say_so():
    w, skills = give_world(offer=[Outcome(5, FailureReason.PARTNER_AWAY), Outcome(
        5, effect=lambda g: w.at(w.backend.time + 0.5, lambda: holds(w.opc, "partner",
                                                                     "octopus")))])
    # the offer starts at 0.6 s and fails at 0.7 s: the partner's hand is gone until 2 s
    w.at(0.68, lambda: move_hand(w.opc, "right_hand", AWAY))
    w.at(2.0, lambda: move_hand(w.opc, "right_hand", IN_REACH))
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success", result.message
    said = _said(result)
    assert said[1:] == ["Let me try again.", "I am waiting for you. Please hold out your hand."]
    assert w.skills["offer"].starts == 2
    assert w.skills["offer"].step_times[5] >= 2.0                    # offered again once back


def test_the_partner_interfering_is_told_and_the_offer_retried():
    w, skills = give_world(offer=[Outcome(5, FailureReason.STALLED), Outcome(
        5, effect=lambda g: holds(w.opc, "partner", "octopus"))])
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success"
    assert _said(result)[1] == "You are in my way. I will wait until you move your hand."
    assert w.skills["offer"].starts == 2


def test_an_object_not_found_is_asked_for_again():
    w, skills = give_world(octopus=False)
    w.at(2.5, lambda: w.opc.add(Object(name="octopus", position=(-0.3, -0.2, 0.02)),
                                source="perception.objects"))
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "success"
    assert _said(result)[:3] == ["I cannot see the OCTOPUS. Where is it?"] * 2 + [
        "I have the OCTOPUS on my table. I will give it to you."]


def test_an_object_never_found_fails_detect_after_asking():
    w, skills = give_world(octopus=False)
    result = w.runtime.run(give_tree(skills, FAST), time_limit_s=60.0)
    assert result.outcome == "failure"
    assert result.outcomes(*GIVE_SUBTASKS) == {
        "Detect": "FAILURE", "Plan": "not run", "Grasp": "not run", "Give": "not run"}
    assert _said(result) == ["I cannot see the OCTOPUS. Where is it?"] * 3
    assert w.skills["grasp"].starts == 0


def test_stop_mid_give_cancels_and_restores_the_pps_context():
    speech = ScriptedSpeech([Line("stop, iCub!", 1.55)])
    w, skills = give_world(offer=[Outcome(100)], speech=speech)
    seen = []
    w.runtime.add_reactive(lambda obs: seen.append(_contactable(w.opc)), name="pps")
    result = w.runtime.run(give_tree(skills), time_limit_s=30.0)
    assert result.outcome == "stopped"
    assert w.skills["offer"].status is SkillStatus.CANCELLED
    assert ("right_hand",) in seen and _contactable(w.opc) is None
    assert max(w.skills["offer"].step_times) < 1.6 and w.backend.refs_log[-1][0] == 1.6


def test_receive_happy_path_with_the_holding_hand_contactable():
    w, skills = receive_world()
    during = []
    w.runtime.add_reactive(lambda obs: during.append(_contactable(w.opc)) if
                           w.skills["take"].status is SkillStatus.RUNNING else None, name="pps")
    result = w.runtime.run(receive_tree(skills), time_limit_s=30.0)
    assert result.outcome == "success"
    assert result.outcomes(*RECEIVE_SUBTASKS) == dict.fromkeys(RECEIVE_SUBTASKS, "SUCCESS")
    assert _said(result) == ["I don't have the DUCK. You have the DUCK. Please give it to me!",
                             "I put the DUCK in the basket."]
    assert during and all(c == ("right_hand",) for c in during)
    assert w.skills["take"].goals == [(-0.36, 0.11, 0.17)]
    assert _contactable(w.opc) is None
    assert w.backend.gaze_log[-1][1] == (-0.36, 0.11, 0.17)          # looked at the duck


def test_receive_asks_to_be_shown_the_object():
    w, skills = receive_world(partner_shows_at_s=1.5)
    result = w.runtime.run(receive_tree(skills, FAST), time_limit_s=30.0)
    assert result.outcome == "success"
    assert _said(result)[0] == "I cannot see the DUCK. Please show it to me."


def test_receive_retries_when_the_partner_pulls_back():
    w, skills = receive_world(take=[Outcome(5, FailureReason.PARTNER_AWAY), Outcome(
        5, effect=lambda g: holds(w.opc, "icub", "duck"))])
    result = w.runtime.run(receive_tree(skills, FAST), time_limit_s=30.0)
    assert result.outcome == "success"
    assert "Let me try again." in _said(result) and w.skills["take"].starts == 2


def test_receive_closing_on_nothing_twice_fails_receive_and_drops_nothing():
    w, skills = receive_world(take=[Outcome(5, FailureReason.MISSED)])
    result = w.runtime.run(receive_tree(skills, FAST), time_limit_s=30.0)
    assert result.outcome == "failure"
    assert result.outcomes(*RECEIVE_SUBTASKS)["Receive"] == "FAILURE"
    assert w.skills["take"].starts == 2 and w.skills["drop"].starts == 0
    assert "holding" not in w.opc.get("icub").properties


def test_the_robot_notes_what_it_holds_and_lets_go_of():
    w, skills = give_world()
    notes = []
    w.runtime.add_reactive(lambda obs: notes.append(
        w.opc.get("icub").properties.get("holding")), name="notes")
    assert w.runtime.run(give_tree(skills), time_limit_s=30.0).outcome == "success"
    assert "octopus" in notes and "holding" not in w.opc.get("icub").properties
    w, skills = receive_world()
    assert w.runtime.run(receive_tree(skills), time_limit_s=30.0).outcome == "success"
    assert "holding" not in w.opc.get("icub").properties


@pytest.mark.parametrize("stop_at", [0.15, 0.33])
def test_stop_mid_receive(stop_at):
    speech = ScriptedSpeech([Line("STOP", stop_at)])
    w, skills = receive_world(take=[Outcome(50)], speech=speech)
    result = w.runtime.run(receive_tree(skills), time_limit_s=30.0)
    assert result.outcome == "stopped"
    assert w.skills["take"].status is SkillStatus.CANCELLED
    assert w.skills["drop"].starts == 0 and _contactable(w.opc) is None
