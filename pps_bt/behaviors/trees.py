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
    (all four) with a grip test given (``GiveSkills.grip``), the grip is re-checked while
             the robot holds the object; a lost grip: "I dropped the OCTOPUS.", and the
             task runs again from Detect once the object came to rest, if it lies in
             reach ("The OCTOPUS fell out of my reach." otherwise)

Human → robot (§4.3.1, "put the DUCK in the basket"), sub-tasks
*Recognise, Localise, Receive, Drop*::

    Recognise  the object in the partner's hand (asking again to be shown it),
               "I don't have the DUCK. You have the DUCK. Please give it to me!"
    Localise   wait (and say so) for the holding hand in reach, look at the object
    Receive    with the holding hand contactable: take it (the robot then notes in the
               OPC that it holds it); retried when the partner withdraws
    Drop       drop it in the basket; with a target region (``ReceiveSkills.target``)
               the verdict is where perception sees it ("The DUCK did not land in the
               basket.": picked up again where it lies and dropped again, with
               ``ReceiveSkills.plan`` and ``grasp``); "I put the DUCK in the basket."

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
from pps_bt.behaviors.grip import (
    AfterLoss,
    GripCheck,
    GripGuard,
    InReachAfterLoss,
    NotLost,
    ObjectLoss,
    TakenFromHand,
)
from pps_bt.behaviors.idioms import (
    FailWith,
    RetryWithLimit,
    WaitUntil,
    ask_again,
    guarded_by_stop,
)
from pps_bt.behaviors.jobs import RunJob, SceneUnchanged
from pps_bt.behaviors.partner_wait import WaitForPartner
from pps_bt.behaviors.placement import HandedOver, PlacedIn, Region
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
        partner_timeout_s: how long to wait for the partner's hand in reach [s] (a
            partner who walks off comes back in 10-13 s: 1.5 s to stand and 2.5 s of
            walking, a moment there, 3 s back, 1.5 s to sit, then the hand raised).
        take_timeout_s: how long the offered object waits for the partner to hold it [s]
            (the thesis' handover lasts at least 15 s).
        hand_attempts: handover tries (give or take) in all.
        fetch_attempts: tries in all to get the object where it goes when it left the
            hand on the way (dropped in transport or during the offer, landed outside
            the basket): each further try re-detects, re-plans and re-grasps it.
        settle_s: how long a dropped object is left to come to rest before it is looked
            for again [s].
        search_gaze: (3,) where to look for a dropped object, root frame [m] (the
            robot's table), or None.
        placed_watch_s: how long perception is watched for where a placed object went [s].
        reach_areas: the OPC areas a dropped object may lie in to be picked up again.
        give_hand: the partner's hand to give to; None: the one nearest the object.
        reach: where the robot can meet a partner's hand.
    """

    find_timeout_s: float = 2.0
    ask_attempts: int = 3
    plan_latency_s: float = 0.5
    plan_attempts: int = 2
    grasp_attempts: int = 3
    scene_tolerance_m: float = 0.05
    partner_timeout_s: float = 20.0
    take_timeout_s: float = 15.0
    hand_attempts: int = 2
    fetch_attempts: int = 3
    settle_s: float = 1.0
    search_gaze: tuple[float, float, float] | None = None
    placed_watch_s: float = 2.0
    reach_areas: tuple[str, ...] = ("robot", "shared")
    give_hand: str | None = None
    reach: Reach = field(default_factory=Reach)

    def __post_init__(self) -> None:
        for name in ("ask_attempts", "plan_attempts", "grasp_attempts", "hand_attempts",
                     "fetch_attempts"):
            if getattr(self, name) < 1:
                raise BehaviorConfigError(f"{name} = {getattr(self, name)} must be >= 1")
        for name in ("find_timeout_s", "partner_timeout_s", "take_timeout_s",
                     "placed_watch_s"):
            if not getattr(self, name) > 0:
                raise BehaviorConfigError(f"{name} = {getattr(self, name)} must be > 0 [s]")
        if not self.settle_s >= 0:
            raise BehaviorConfigError(f"settle_s = {self.settle_s} must be >= 0 [s]")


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
        grip: the grip test while the robot holds the object
            (:data:`~pps_bt.behaviors.grip.GripCheck`); with it the release is checked
            too (:class:`~pps_bt.behaviors.placement.HandedOver`: the object seen fallen
            is a loss). None: no grip guard (a drop is then only noticed by the skills,
            and not recovered from).
    """

    plan: Callable[[GoalInputs], Callable[[], Sequence[Any]]]
    grasp: SkillSpec
    offer: SkillSpec
    release: SkillSpec
    put_back: SkillSpec
    grip: GripCheck | None = None


@dataclass(frozen=True)
class ReceiveSkills:
    """The skills of the human → robot tree.

    Attributes:
        take: reach the object in the partner's hand and close the hand on it.
        drop: bring it over the basket and release it.
        target: where the dropped object must end, judged by perception
            (:class:`~pps_bt.behaviors.placement.PlacedIn`); None: the drop skill's
            success is the verdict.
        grip: the grip test (see :class:`GiveSkills`): a drop skill failing with an empty
            hand is then a loss, recovered from when ``plan`` and ``grasp`` are given.
        plan, grasp: how to pick the object up again from where it fell or landed (as
            in :class:`GiveSkills`); None: no second try.
    """

    take: SkillSpec
    drop: SkillSpec
    target: Region | None = None
    grip: GripCheck | None = None
    plan: Callable[[GoalInputs], Callable[[], Sequence[Any]]] | None = None
    grasp: SkillSpec | None = None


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


def _plan_and_grasp(plan_job: Callable[[GoalInputs], Callable[[], Sequence[Any]]],
                    grasp_spec: SkillSpec, config: HandoverConfig) -> list[Behaviour]:
    candidates = Candidates()

    def keep(value: Any) -> str | None:
        candidates.set(list(value))
        return None if len(candidates) else "the planner found no grasp candidate"

    plan = RunJob("Plan", plan_job, config.plan_latency_s, keep)
    grasp = RetryWithLimit(SkillBehaviour("Grasp candidate", grasp_spec, candidates),
                           config.grasp_attempts, on_retry=candidates.advance, name="Grasp")
    attempt = Sequence_("Plan and grasp", memory=True, children=[
        plan, SceneUnchanged(grasp, config.scene_tolerance_m, ignore="{object}")])
    return [RetryWithLimit(attempt, config.plan_attempts, name="Re-plan"), NoteHolding()]


def give_tree(skills: GiveSkills, config: HandoverConfig | None = None,
              stoppable: bool = True) -> Behaviour:
    """The robot → human handover tree (see the module docstring).

    With ``skills.grip`` the robot re-checks its grip while it holds the object (waiting
    for the partner, offering, waiting for the partner to take it): on a lost grip it
    says "I dropped the OCTOPUS.", and the whole task (Detect, Plan, Grasp, Give) runs
    again, ``config.fetch_attempts`` times in all, once the object came to rest and if
    it lies in reach.

    Args:
        skills: the skills to run.
        config: timings and retries (defaults: :class:`HandoverConfig`).
        stoppable: wrap the task in the "stop" guard.
    """
    cfg = config or HandoverConfig()
    loss = ObjectLoss()

    def guard(child: Behaviour) -> Behaviour:
        return child if skills.grip is None else GripGuard(child, skills.grip, loss)

    detect = Sequence_("Detect", memory=True, children=[
        ask_again(WaitUntil(ObjectPresent(), cfg.find_timeout_s, name="Find object"),
                  "I cannot see the {OBJECT}. Where is it?", cfg.ask_attempts,
                  name="Find or ask"),
        InReachAfterLoss(loss, cfg.reach_areas),
        _look("{object}"),
        Say("I have the {OBJECT} on my table. I will give it to you.")])
    offer_skill = SkillBehaviour("Offer", skills.offer)
    offer = PPSContext(Sequence_("Offer and release", memory=True, children=[
        guard(Sequence_("Offer and wait", memory=True, children=[
            offer_skill,
            WaitUntil(PartnerHolding(), cfg.take_timeout_s, name="Until partner holds")])),
        Selector("Let go", memory=True, children=[
            SkillBehaviour("Release", skills.release),
            TakenFromHand(loss)]),   # pulled out of the hand: it found the hand empty
        NoteHolding(holding=False),
        *([] if skills.grip is None else [HandedOver(loss, cfg.placed_watch_s)])]),
        hand=cfg.give_hand, obj="{object}")
    handover = Sequence_("Hand over", memory=True, children=[
        guard(WaitForPartner(cfg.partner_timeout_s,
                             say="I am waiting for you. Please hold out your hand.",
                             hand=cfg.give_hand, reach=cfg.reach)),
        _look(None),
        offer])
    put_back = Sequence_("Put back", memory=True, children=[
        NotLost(loss),
        Say("You did not take the {OBJECT}. I will put it back."),
        SkillBehaviour("Put back skill", skills.put_back),
        NoteHolding(holding=False),
        FailWith("the partner did not take the object", name="Not handed over")])
    give = Selector("Give", memory=True, children=[
        RetryWithLimit(handover, cfg.hand_attempts, on_retry=loss.no_retry,
                       say=_retry_line(offer_skill), name="Offer again"),
        put_back])
    attempt = Sequence_("Fetch and give", memory=True, children=[
        AfterLoss(loss, cfg.settle_s, cfg.search_gaze, cfg.find_timeout_s), detect,
        *_plan_and_grasp(skills.plan, skills.grasp, cfg), give])
    task = RetryWithLimit(attempt, cfg.fetch_attempts, on_retry=loss.retry, name="Give task")
    return guarded_by_stop(task, "Give (stoppable)") if stoppable else task


def receive_tree(skills: ReceiveSkills, config: HandoverConfig | None = None,
                 stoppable: bool = True) -> Behaviour:
    """The human → robot handover tree (see the module docstring).

    With ``skills.target`` the drop's verdict is perception's
    (:class:`~pps_bt.behaviors.placement.PlacedIn`); with ``skills.plan`` and
    ``skills.grasp`` an object that landed outside the target, or left the hand on the
    way, is looked for, picked up again and dropped again (``config.fetch_attempts``
    drops in all) when it lies in reach.

    Args:
        skills: the skills to run.
        config: timings and retries (defaults: :class:`HandoverConfig`).
        stoppable: wrap the task in the "stop" guard.
    """
    cfg = config or HandoverConfig()
    loss = ObjectLoss()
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
    where = skills.target.name if skills.target is not None else "basket"
    drop_skill: Behaviour = SkillBehaviour(f"Drop in {where}", skills.drop)
    if skills.grip is not None:  # checked when the skill fails: it opens the hand itself
        drop_skill = GripGuard(drop_skill, skills.grip, loss, while_running=False)
    put: list[Behaviour] = [drop_skill, NoteHolding(holding=False)]
    if skills.target is not None:
        put.append(PlacedIn(skills.target, loss, cfg.placed_watch_s))
    attempts = 1
    fetch: list[Behaviour] = []
    if skills.plan is not None and skills.grasp is not None:
        attempts = cfg.fetch_attempts
        fetch = [Selector("Held or pick up", memory=True, children=[
            NotLost(loss, name="Still holding it?"),
            Sequence_("Pick up again", memory=True, children=[
                AfterLoss(loss, cfg.settle_s, cfg.search_gaze, cfg.find_timeout_s),
                WaitUntil(ObjectPresent(), cfg.find_timeout_s, name="Find it"),
                InReachAfterLoss(loss, cfg.reach_areas), _look("{object}"),
                *_plan_and_grasp(skills.plan, skills.grasp, cfg)])])]
    deliver = Sequence_(f"Into the {where}", memory=True, children=[*fetch, *put])
    drop = Sequence_("Drop", memory=True, children=[
        RetryWithLimit(deliver, attempts, on_retry=loss.retry, name="Drop again"),
        Say(f"I put the {{OBJECT}} in the {where}.")])
    task = Sequence_("Receive task", memory=True,
                     children=[recognise, localise, receive, drop])
    return guarded_by_stop(task, "Receive (stoppable)") if stoppable else task
