"""behaviors: py_trees behaviours over skills, perception and the OPC, the handover trees
of thesis §4.3, and the runtime that runs them in simulated time (DESIGN.md §5).

The pieces, each usable on its own:

* :class:`Runtime` — one multi-rate loop over a :class:`~pps_bt.robot.RobotBackend`:
  control every period (reactive callbacks, skills), perception at its rates, the tree at
  10 Hz, long jobs in a :class:`Worker` visible at a declared sim time, ``stop()``;
* behaviours — :class:`SkillBehaviour` (any :class:`~pps_bt.skills.skill.Skill`), OPC
  conditions, :class:`Say`/:class:`Listen`/:class:`StopOnRequest`, :class:`LookAt`,
  :class:`WaitForPartner`, :class:`PPSContext` (Eq. 4.2), :class:`RunJob`;
* losing the object — :class:`GripGuard` (the grip re-checked while holding),
  :class:`ObjectLoss`, :class:`AfterLoss`, :class:`InReachAfterLoss`, and
  :class:`PlacedIn` (a placement judged by perception, in a :class:`Region`);
* idioms — :class:`RetryWithLimit`, :class:`SimTimeout`, :func:`wait_until`,
  :func:`say_and_fail`, :func:`ask_again`, :func:`guarded_by_stop`;
* trees — :func:`give_tree` (Detect, Plan, Grasp, Give) and :func:`receive_tree`
  (Recognise, Localise, Receive, Drop);
* rendering — :func:`ascii_tree`, :func:`svg_tree`;
* :mod:`pps_bt.behaviors.testing` — scripted skills, backend and speech for tests.

See ``docs/behaviors.md``.
"""

from pps_bt.behaviors.base import ContextBehaviour, ContextDecorator
from pps_bt.behaviors.conditions import (
    HANDS,
    HOLDING,
    NoteHolding,
    ObjectHeldBy,
    ObjectInArea,
    ObjectPresent,
    PartnerHandInReach,
    PartnerHolding,
    PartnerPresent,
    Reach,
    find_object,
    hand_in_reach,
    held_objects,
    holding_hand,
)
from pps_bt.behaviors.context import (
    Candidates,
    GoalInputs,
    Heard,
    SkillSet,
    SpeechChannel,
    TaskContext,
    Utterance,
)
from pps_bt.behaviors.errors import BehaviorConfigError, BehaviorError, GoalUnavailable, JobError
from pps_bt.behaviors.gaze import LookAt
from pps_bt.behaviors.grip import (
    TAKEN,
    AfterLoss,
    GripCheck,
    GripGuard,
    InReachAfterLoss,
    NotLost,
    ObjectLoss,
    TakenFromHand,
    forget_holding,
)
from pps_bt.behaviors.idioms import (
    FailWith,
    RetryWithLimit,
    SimTimeout,
    WaitUntil,
    ask_again,
    guarded_by_stop,
    say_and_fail,
    wait_until,
)
from pps_bt.behaviors.jobs import RunJob, SceneUnchanged
from pps_bt.behaviors.params import TASK_NAMESPACE, clear_task, fill, set_task, task_params
from pps_bt.behaviors.partner_wait import WaitForPartner
from pps_bt.behaviors.placement import HandedOver, PlacedIn, Region
from pps_bt.behaviors.pps_context import PPSContext
from pps_bt.behaviors.render import STATUS_COLOURS, ascii_tree, svg_tree, write_svg
from pps_bt.behaviors.runtime import ReactiveArmLike, RunResult, Runtime, TickStats, TraceEntry
from pps_bt.behaviors.skill_behaviour import SkillBehaviour, SkillSpec
from pps_bt.behaviors.speech import Listen, Say, StopOnRequest, is_stop
from pps_bt.behaviors.trees import (
    GIVE_SUBTASKS,
    RECEIVE_SUBTASKS,
    GiveSkills,
    HandoverConfig,
    ReceiveSkills,
    give_tree,
    receive_tree,
)
from pps_bt.skills.worker import Job, JobStatus, Worker

__all__ = [
    "GIVE_SUBTASKS", "HANDS", "HOLDING", "RECEIVE_SUBTASKS", "STATUS_COLOURS", "TASK_NAMESPACE",
    "AfterLoss", "GripCheck", "GripGuard", "HandedOver", "InReachAfterLoss", "NotLost",
    "ObjectLoss", "PlacedIn", "Region", "TAKEN", "TakenFromHand", "forget_holding",
    "BehaviorConfigError", "BehaviorError", "Candidates", "ContextBehaviour", "ContextDecorator",
    "FailWith", "GiveSkills", "GoalInputs", "GoalUnavailable", "HandoverConfig", "Heard", "Job",
    "JobError", "JobStatus", "Listen", "LookAt", "NoteHolding", "ObjectHeldBy", "ObjectInArea",
    "ObjectPresent", "PPSContext", "PartnerHandInReach", "PartnerHolding", "PartnerPresent",
    "Reach", "ReactiveArmLike", "ReceiveSkills", "RetryWithLimit", "RunJob", "RunResult",
    "Runtime", "Say", "SceneUnchanged", "SimTimeout", "SkillBehaviour", "SkillSet", "SkillSpec",
    "SpeechChannel", "StopOnRequest", "TaskContext", "TickStats", "TraceEntry", "Utterance",
    "WaitForPartner", "WaitUntil", "Worker", "ascii_tree", "ask_again", "clear_task", "fill",
    "find_object", "give_tree", "guarded_by_stop", "hand_in_reach", "held_objects",
    "holding_hand", "is_stop", "receive_tree", "say_and_fail", "set_task", "svg_tree",
    "task_params", "wait_until", "write_svg",
]
