"""OPC conditions, Say/Listen/stop guard, LookAt, WaitForPartner and the PPS context
switch, tick by tick against a scripted OPC."""

from __future__ import annotations

import py_trees
import pytest
from behaviors_cases import AWAY, IN_REACH, add_partner, holds, manual, move_hand, tick

from pps_bt.behaviors import (
    BehaviorConfigError,
    Listen,
    LookAt,
    NoteHolding,
    ObjectHeldBy,
    ObjectInArea,
    ObjectPresent,
    PartnerHandInReach,
    PartnerHolding,
    PartnerPresent,
    PPSContext,
    Say,
    StopOnRequest,
    WaitForPartner,
    fill,
    held_objects,
    holding_hand,
    set_task,
)
from pps_bt.behaviors.testing import Line, ScriptedBackend, ScriptedSpeech
from pps_bt.knowledge import Agent, Object
from pps_bt.pps.opc_stimuli import stimuli_from_opc

Status = py_trees.common.Status


def setup_one(node, m):
    node.setup(context=m.context)
    return node


def _setup(*nodes, m):
    for node in nodes:
        node.setup(context=m.context)
    return nodes


def test_object_present_where_and_who_holds_it():
    m = manual()
    set_task(object="duck")
    present, area, robot_holds, partner_holds = _setup(
        ObjectPresent(), ObjectInArea(area="human"), ObjectHeldBy(), PartnerHolding(), m=m)
    assert tick(present) == "FAILURE" and "no duck" in present.feedback_message
    assert tick(partner_holds) == "FAILURE"
    m.opc.add(Object(name="obj_3", label="duck", position=(-0.4, 0.1, 0.1), area="human"))
    add_partner(m.opc)
    assert tick(present) == "SUCCESS"                 # found by its label
    assert tick(area) == "SUCCESS"
    m.opc.set("obj_3", area="robot")
    assert tick(area) == "FAILURE" and "robot" in area.feedback_message
    assert tick(partner_holds) == "FAILURE"
    holds(m.opc, "partner", "obj_3")
    assert tick(partner_holds) == "SUCCESS" and tick(robot_holds) == "FAILURE"
    holds(m.opc, "icub", "obj_3")
    assert tick(partner_holds) == "FAILURE" and tick(robot_holds) == "SUCCESS"
    m.opc.set("obj_3", present=False)
    assert tick(present) == "FAILURE"


def test_note_holding_is_what_object_held_by_reads_for_the_robot():
    m = manual()
    set_task(object="duck")
    m.opc.add(Object(name="duck", position=(-0.3, 0.0, 0.1)))
    note, drop, robot_holds = (setup_one(n, m) for n in (
        NoteHolding(), NoteHolding(holding=False), ObjectHeldBy()))
    assert tick(robot_holds) == "FAILURE"
    assert tick(note) == "SUCCESS" and m.opc.get("icub").properties["holding"] == "duck"
    assert tick(robot_holds) == "SUCCESS" and held_objects(m.opc) == {"duck"}
    assert tick(drop) == "SUCCESS" and tick(robot_holds) == "FAILURE"
    m.opc.delete("icub")
    assert tick(note) == "FAILURE" and "icub" in note.feedback_message


def test_the_holding_hand_is_the_holder_perception_wrote():
    m = manual()
    add_partner(m.opc, right=IN_REACH, left=(-0.36, 0.12, 0.16))
    m.opc.add(Object(name="duck", position=IN_REACH, properties={"holder": "partner/left_hand"}))
    assert holding_hand(m.opc, "partner", "duck") == "left_hand"
    m.opc.set("duck", holder=None)
    assert holding_hand(m.opc, "partner", "duck") == "right_hand"   # the nearest


def test_partner_present_and_hand_in_reach():
    m = manual()
    set_task(object="duck")
    present, either, holding = _setup(
        PartnerPresent(), PartnerHandInReach(), PartnerHandInReach(obj="{object}"), m=m)
    assert tick(present) == "FAILURE" and tick(either) == "FAILURE"
    add_partner(m.opc, right=AWAY, left=AWAY)
    assert tick(present) == "SUCCESS" and tick(either) == "FAILURE"
    move_hand(m.opc, "left_hand", IN_REACH)
    assert tick(either) == "SUCCESS" and "left_hand" in either.feedback_message
    m.opc.add(Object(name="duck", position=AWAY))     # held in the right hand, far away
    assert tick(holding) == "FAILURE"
    move_hand(m.opc, "right_hand", IN_REACH)
    m.opc.set("duck", position=IN_REACH)
    assert tick(holding) == "SUCCESS"


def test_say_fills_the_template_and_speaks_on_the_channel():
    speech = ScriptedSpeech()
    m = manual(speech=speech)
    set_task(object="duck")
    (say,) = _setup(Say("I don't have the {OBJECT}."), m=m)
    m.clock.t = 1.5
    assert tick(say) == "SUCCESS"
    assert speech.said == [(1.5, "I don't have the DUCK.")]
    assert m.context.transcript == [(1.5, "robot", "I don't have the DUCK.")]
    with pytest.raises(BehaviorConfigError, match="colour"):
        fill("the {colour} one")


def test_listen_waits_for_an_accepted_line_or_times_out():
    speech = ScriptedSpeech([Line("hello", 0.05), Line("yes please", 0.3)])
    m = manual(speech=speech)
    listen, late = _setup(Listen(lambda t: "yes" in t, timeout_s=1.0),
                          Listen(lambda t: "no" in t, timeout_s=0.5), m=m)
    assert tick(listen) == "RUNNING" and tick(late) == "RUNNING"
    statuses, lines = [], []
    for _ in range(6):
        m.clock.t = round(m.clock.t + 0.1, 9)
        m.context.listen()
        statuses.append((tick(listen), tick(late)))
        lines.append(listen.line)
    assert statuses[1] == ("RUNNING", "RUNNING")
    assert statuses[2] == ("SUCCESS", "RUNNING")       # "yes please" at 0.3 s
    assert lines[2] == "yes please"
    assert statuses[3][0] == "RUNNING"                 # restarted: only newer lines count
    assert statuses[4][1] == "FAILURE"                 # 0.5 s and nothing heard


def test_the_stop_guard_fails_and_asks_to_stop():
    speech = ScriptedSpeech([Line("iCub, STOP!", 0.2)])
    m = manual(speech=speech)
    asked = []
    m.context.request_stop = asked.append
    (guard,) = _setup(StopOnRequest(), m=m)
    assert tick(guard) == "SUCCESS"
    m.clock.t = 0.2
    m.context.listen()
    assert tick(guard) == "FAILURE"
    assert asked and "STOP" in asked[0] and m.context.stop_requested is not None
    m.clock.t = 0.3
    assert tick(guard) == "FAILURE"                    # stays failed
    assert len(asked) == 1


def test_look_at_an_object_or_the_partner():
    backend = ScriptedBackend()
    m = manual(gaze=backend)
    set_task(object="duck")
    at_duck, at_partner, at_hand = _setup(
        LookAt(), LookAt(None), LookAt(None, part="holding"), m=m)
    assert tick(at_duck) == "FAILURE" and backend.gaze_log == []
    m.opc.add(Object(name="duck", position=(-0.3, 0.2, 0.1)))
    assert tick(at_duck) == "SUCCESS"
    add_partner(m.opc, right=(-0.4, 0.2, 0.1))
    assert tick(at_partner) == "SUCCESS" and tick(at_hand) == "SUCCESS"
    assert [p for _, p in backend.gaze_log] == [(-0.3, 0.2, 0.1), (-1.0, 0.0, 0.5),
                                               (-0.4, 0.2, 0.1)]


def test_wait_for_partner_says_so_once_and_times_out():
    speech = ScriptedSpeech()
    m = manual(speech=speech)
    (wait,) = _setup(WaitForPartner(timeout_s=1.0, say="Please come closer."), m=m)
    add_partner(m.opc, right=AWAY, left=AWAY)
    assert tick(wait) == "RUNNING"
    m.clock.t = 0.5
    assert tick(wait) == "RUNNING"
    assert [t for _, t in speech.said] == ["Please come closer."]
    m.clock.t = 1.0
    assert tick(wait) == "FAILURE" and "1 s" in wait.feedback_message
    assert tick(wait) == "RUNNING"                     # a fresh start waits again
    move_hand(m.opc, "right_hand", IN_REACH)
    m.clock.t = 1.1
    assert tick(wait) == "SUCCESS"
    assert len(speech.said) == 2


def _partner_stimuli(m):
    return {s.name: s for s in stimuli_from_opc(m.opc)}


def test_pps_context_makes_the_working_hand_contactable_and_restores_it():
    m = manual()
    set_task(object="duck")
    add_partner(m.opc, right=IN_REACH)
    m.opc.add(Object(name="duck", position=IN_REACH, valence=0.3))
    child = py_trees.behaviours.StatusQueue(
        "take", queue=[Status.RUNNING, Status.RUNNING, Status.SUCCESS], eventually=None)
    (ctx,) = _setup(PPSContext(child, obj="{object}"), m=m)
    before = _partner_stimuli(m)
    assert not before["partner/right_hand"].contactable
    assert tick(ctx) == "RUNNING" and ctx.active_hand == "right_hand"
    during = _partner_stimuli(m)
    assert during["partner/right_hand"].contactable and during["partner/right_hand"].valence == -1
    assert not during["partner/left_hand"].contactable and during["partner/left_hand"].valence == 0
    assert not during["partner/head"].contactable
    assert during["duck"].contactable and during["duck"].valence == -1
    # perception rewrites the partner each frame: the next tick re-asserts the context
    m.opc.set("partner", valence=0.0)
    assert tick(ctx) == "RUNNING"
    assert _partner_stimuli(m)["partner/right_hand"].valence == -1
    assert tick(ctx) == "SUCCESS"
    after = _partner_stimuli(m)
    assert not after["partner/right_hand"].contactable and after["partner/right_hand"].valence == 0
    assert not after["duck"].contactable and after["duck"].valence == pytest.approx(0.3)
    agent = m.opc.get("partner")
    assert isinstance(agent, Agent) and "contactable" not in agent.properties


def test_pps_context_restores_on_preemption_and_refuses_a_positive_valence():
    m = manual()
    add_partner(m.opc)
    child = py_trees.behaviours.Running("give")
    (ctx,) = _setup(PPSContext(child, hand="left_hand", obj=None), m=m)
    tick(ctx)
    assert _partner_stimuli(m)["partner/left_hand"].contactable
    ctx.stop(Status.INVALID)
    assert not _partner_stimuli(m)["partner/left_hand"].contactable
    assert child.status is Status.INVALID
    with pytest.raises(BehaviorConfigError, match="hand_valence"):
        PPSContext(child, hand_valence=0.5)


def test_pps_context_restores_a_partner_who_shows_up_only_later():
    m = manual()
    set_task(object="duck")
    child = py_trees.behaviours.Running("take")
    (ctx,) = _setup(PPSContext(child, obj="{object}"), m=m)
    assert tick(ctx) == "RUNNING" and ctx.active_hand is None       # nobody there yet
    add_partner(m.opc, right=IN_REACH)
    m.opc.add(Object(name="duck", position=IN_REACH))
    assert tick(ctx) == "RUNNING" and ctx.active_hand == "right_hand"
    assert _partner_stimuli(m)["partner/right_hand"].contactable
    m.opc.set("partner", valence={"head": 0.5, "right_hand": 0.2, "left_hand": 0.0})
    tick(ctx)
    assert _partner_stimuli(m)["partner/head"].valence == 0.5       # the others keep theirs
    ctx.stop(Status.INVALID)
    after = _partner_stimuli(m)
    assert not after["partner/right_hand"].contactable and not after["duck"].contactable
