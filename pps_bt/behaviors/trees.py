"""The two handover trees of thesis §4.3, as typed factory functions.

Both are built from skills given as :class:`~pps_bt.behaviors.SkillSpec`\\ s, so the same
tree runs the real skills (reach, grasp, place over the reactive arm) and, in tests,
scripted ones. Task parameters come from the blackboard (``set_task(object="duck")``);
the world from the OPC.

Robot → human (§4.3.2, "give me the OCTOPUS"), sub-tasks *Detect, Plan, Grasp, Give*::

    Detect   find the object in the OPC (asking again when it is not found), look at it,
             "I have the OCTOPUS on my table. I will give it to you."
    Plan     grasp candidates in the worker (a declared sim-time latency)
    Grasp    the current candidate; a failure retries with the next one; the scene
             changing under the grasp re-plans (Plan again); the robot notes it holds it
    Give     wait (and say so) for a partner hand in reach; with that hand contactable
             (Eq. 4.2): offer, wait until the partner really holds the object, release;
             retried when the partner withdraws ("I am waiting for you") or interferes
             (the offer stalled: "You are in my way. I will wait until you move your
             hand."); never taken: "You did not take the OCTOPUS. I will put it back."
             and put it back

Human → robot (§4.3.1, "put the DUCK in the basket"), sub-tasks
*Recognise, Localise, Receive, Drop*::

    Recognise  the object in the partner's hand (asking again to be shown it),
               "I don't have the DUCK. You have the DUCK. Please give it to me!"
    Localise   wait (and say so) for the holding hand in reach, look at the object
    Receive    with the holding hand contactable: take it (the robot then notes in the
               OPC that it holds it); retried when the partner withdraws
    Drop       drop it in the basket, "I put the DUCK in the basket."

Both are wrapped in the stop guard (:func:`~pps_bt.behaviors.idioms.guarded_by_stop`):
"stop" preempts the task, every skill is cancelled and the arm held.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import py_trees

from pps_bt.behaviors.conditions import NoteHolding, ObjectPresent, PartnerHolding, Reach
from pps_bt.behaviors.context import Candidates, GoalInputs
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.behaviors.gaze import LookAt
from pps_bt.behaviors.idioms import FailWith, RetryWithLimit, WaitUntil, ask_again, guarded_by_stop
from pps_bt.behaviors.jobs import RunJob, SceneUnchanged
from pps_bt.behaviors.partner_wait import WaitForPartner
from pps_bt.behaviors.pps_context import PPSContext
from pps_bt.behaviors.skill_behaviour import SkillBehaviour, SkillSpec
from pps_bt.behaviors.speech import Say
from pps_bt.skills.skill import FailureReason

__all__ = [
    "AGAIN",
    "GIVE_SUBTASKS",
    "IN_THE_WAY",
    "GiveSkills",
    "HandoverConfig",
    "RECEIVE_SUBTASKS",
    "ReceiveSkills",
    "give_tree",
    "receive_tree",
]

Behaviour = py_trees.behaviour.Behaviour
Sequence_ = py_trees.composites.Sequence
Selector = py_trees.composites.Selector

GIVE_SUBTASKS: tuple[str, ...] = ("Detect", "Plan", "Grasp", "Give")
"""Node names of the robot → human sub-tasks (Table 4.2)."""
RECEIVE_SUBTASKS: tuple[str, ...] = ("Recognise", "Localise", "Receive", "Drop")
"""Node names of the human → robot sub-tasks (Table 4.1)."""


@dataclass(frozen=True)
class HandoverConfig:
    """Timing and retry settings of the handover trees (times in simulated seconds).

    Attributes:
        find_timeout_s: how long to look for the object before asking again [s].
        ask_attempts: tries to find the object (asking between them).
        plan_latency_s: declared duration of the planning job [s] (§5.3: 0.1–1 s).
        plan_attempts: plans in all (re-plans when the scene changes or every candidate
            failed).
        grasp_attempts: grasp candidates tried per plan.
        scene_tolerance_m: how far an object may move before the plan is stale [m].
        partner_timeout_s: how long to wait for the partner's hand in reach [s].
        take_timeout_s: how long the offered object waits for the partner to hold it [s]
            (the thesis' handover lasts at least 15 s).
        hand_attempts: handover tries (give or take) in all.
        give_hand: the partner's hand to give to; None: the one nearest the object.
        reach: where the robot can meet a partner's hand.
    """

    find_timeout_s: float = 2.0
    ask_attempts: int = 3
    plan_latency_s: float = 0.5
    plan_attempts: int = 2
    grasp_attempts: int = 3
    scene_tolerance_m: float = 0.05
    partner_timeout_s: float = 10.0
    take_timeout_s: float = 15.0
    hand_attempts: int = 2
    give_hand: str | None = None
    reach: Reach = field(default_factory=Reach)

    def __post_init__(self) -> None:
        for name in ("ask_attempts", "plan_attempts", "grasp_attempts", "hand_attempts"):
            if getattr(self, name) < 1:
                raise BehaviorConfigError(f"{name} = {getattr(self, name)} must be >= 1")
        for name in ("find_timeout_s", "partner_timeout_s", "take_timeout_s"):
            if not getattr(self, name) > 0:
                raise BehaviorConfigError(f"{name} = {getattr(self, name)} must be > 0 [s]")


@dataclass(frozen=True)
class GiveSkills:
    """The skills of the robot → human tree.

    Attributes:
        plan: builds the planning job: from the OPC and task parameters, a function that
            returns the grasp candidates, best first (run in the worker).
        grasp: reach and grasp; its goal builder reads ``inputs.candidate``.
        offer: bring the held object to the partner's hand (the handover pose).
        release: open the hand.
        put_back: put the object back on the table.
    """

    plan: Callable[[GoalInputs], Callable[[], Sequence[Any]]]
    grasp: SkillSpec
    offer: SkillSpec
    release: SkillSpec
    put_back: SkillSpec


@dataclass(frozen=True)
class ReceiveSkills:
    """The skills of the human → robot tree.

    Attributes:
        take: reach the object in the partner's hand and close the hand on it.
        drop: bring it over the basket and release it.
    """

    take: SkillSpec
    drop: SkillSpec


IN_THE_WAY = "You are in my way. I will wait until you move your hand."
"""What the robot says before retrying a handover the partner interfered with."""
AGAIN = "Let me try again."
"""What it says before retrying a handover that failed otherwise."""


def _retry_line(skill: SkillBehaviour) -> Callable[[], str]:
    """The line before a handover retry, from why ``skill`` failed."""
    def line() -> str:
        blocked = (FailureReason.STALLED, FailureReason.COLLIDED)
        return IN_THE_WAY if skill.reason in blocked else AGAIN
    return line


def _look(target: str | None, part: str = "head") -> Behaviour:
    """Look at something if it can be seen; gaze is never what fails a task."""
    look = LookAt(target, part)
    return py_trees.decorators.FailureIsSuccess(f"{look.name} (if seen)", look)


def _plan_and_grasp(skills: GiveSkills, config: HandoverConfig) -> list[Behaviour]:
    candidates = Candidates()

    def keep(value: Any) -> str | None:
        candidates.set(list(value))
        return None if len(candidates) else "the planner found no grasp candidate"

    plan = RunJob("Plan", skills.plan, config.plan_latency_s, keep)
    grasp = RetryWithLimit(SkillBehaviour("Grasp candidate", skills.grasp, candidates),
                           config.grasp_attempts, on_retry=candidates.advance, name="Grasp")
    attempt = Sequence_("Plan and grasp", memory=True, children=[
        plan, SceneUnchanged(grasp, config.scene_tolerance_m, ignore="{object}")])
    return [RetryWithLimit(attempt, config.plan_attempts, name="Re-plan"), NoteHolding()]


def give_tree(skills: GiveSkills, config: HandoverConfig | None = None,
              stoppable: bool = True) -> Behaviour:
    """The robot → human handover tree (see the module docstring).

    Args:
        skills: the skills to run.
        config: timings and retries (defaults: :class:`HandoverConfig`).
        stoppable: wrap the task in the "stop" guard.
    """
    cfg = config or HandoverConfig()
    detect = Sequence_("Detect", memory=True, children=[
        ask_again(WaitUntil(ObjectPresent(), cfg.find_timeout_s, name="Find object"),
                  "I cannot see the {OBJECT}. Where is it?", cfg.ask_attempts,
                  name="Find or ask"),
        _look("{object}"),
        Say("I have the {OBJECT} on my table. I will give it to you.")])
    offer_skill = SkillBehaviour("Offer", skills.offer)
    offer = PPSContext(Sequence_("Offer and release", memory=True, children=[
        offer_skill,
        WaitUntil(PartnerHolding(), cfg.take_timeout_s, name="Until partner holds"),
        SkillBehaviour("Release", skills.release),
        NoteHolding(holding=False)]), hand=cfg.give_hand, obj="{object}")
    handover = Sequence_("Hand over", memory=True, children=[
        WaitForPartner(cfg.partner_timeout_s,
                       say="I am waiting for you. Please hold out your hand.",
                       hand=cfg.give_hand, reach=cfg.reach),
        _look(None),
        offer])
    put_back = Sequence_("Put back", memory=True, children=[
        Say("You did not take the {OBJECT}. I will put it back."),
        SkillBehaviour("Put back skill", skills.put_back),
        NoteHolding(holding=False),
        FailWith("the partner did not take the object", name="Not handed over")])
    give = Selector("Give", memory=True, children=[
        RetryWithLimit(handover, cfg.hand_attempts, say=_retry_line(offer_skill),
                       name="Offer again"),
        put_back])
    task = Sequence_("Give task", memory=True,
                     children=[detect, *_plan_and_grasp(skills, cfg), give])
    return guarded_by_stop(task, "Give (stoppable)") if stoppable else task


def receive_tree(skills: ReceiveSkills, config: HandoverConfig | None = None,
                 stoppable: bool = True) -> Behaviour:
    """The human → robot handover tree (see the module docstring).

    Args:
        skills: the skills to run.
        config: timings and retries (defaults: :class:`HandoverConfig`).
        stoppable: wrap the task in the "stop" guard.
    """
    cfg = config or HandoverConfig()
    recognise = Sequence_("Recognise", memory=True, children=[
        ask_again(WaitUntil(PartnerHolding(), cfg.find_timeout_s,
                            name="Find object in a hand"),
                  "I cannot see the {OBJECT}. Please show it to me.", cfg.ask_attempts,
                  name="Find or ask"),
        Say("I don't have the {OBJECT}. You have the {OBJECT}. Please give it to me!")])
    localise = Sequence_("Localise", memory=True, children=[
        WaitForPartner(cfg.partner_timeout_s, say="Please bring the {OBJECT} a little closer.",
                       obj="{object}", reach=cfg.reach),
        _look("{object}")])
    take_skill = SkillBehaviour("Take skill", skills.take)
    take = Sequence_("Take", memory=True, children=[
        WaitForPartner(cfg.partner_timeout_s, say="I am waiting for you.", obj="{object}",
                       reach=cfg.reach),
        PPSContext(take_skill, hand=None, obj="{object}"),
        NoteHolding()])
    receive = RetryWithLimit(take, cfg.hand_attempts, say=_retry_line(take_skill),
                             name="Receive")
    drop = Sequence_("Drop", memory=True, children=[
        SkillBehaviour("Drop in basket", skills.drop),
        NoteHolding(holding=False),
        Say("I put the {OBJECT} in the basket.")])
    task = Sequence_("Receive task", memory=True,
                     children=[recognise, localise, receive, drop])
    return guarded_by_stop(task, "Receive (stoppable)") if stoppable else task
