"""Skills: multi-period actions over the reactive controller, the planner and the hands.

Reach, grasp, release, place, give, receive and look-at are plain objects with
``start(goal)``, ``step(obs) -> SkillStatus`` and ``cancel()`` and a typed
:class:`SkillResult` (DESIGN.md §5). They run without a tree; :mod:`pps_bt.behaviors`
wraps them. A library: it imports no simulator, no experiments and no plotting.
"""

from pps_bt.skills.arm import ArmConfig, ArmState, ReactiveArm, StimulusSource
from pps_bt.skills.cartesian_line import CartesianLine
from pps_bt.skills.give import (
    OfferConfig,
    OfferGoal,
    OfferOutcome,
    OfferSkill,
    ReleaseConfig,
    ReleaseGoal,
    ReleaseOutcome,
    ReleaseSkill,
)
from pps_bt.skills.grasp import GraspConfig, GraspGoal, GraspOutcome, GraspSkill, check_cloud
from pps_bt.skills.hand_sense import HandFeel, HandSense
from pps_bt.skills.handover import HandoverRegion
from pps_bt.skills.place import PlaceConfig, PlaceGoal, PlaceOutcome, PlaceSkill
from pps_bt.skills.pose_ik import IKResult, PoseIK
from pps_bt.skills.reach import ReachConfig, ReachGoal, ReachOutcome, ReachSkill, arms_by_side
from pps_bt.skills.receive import TakeConfig, TakeGoal, TakeOutcome, TakeSkill
from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    Skill,
    SkillBase,
    SkillError,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)

__all__ = [
    "ArmConfig",
    "ArmState",
    "CartesianLine",
    "GraspConfig",
    "GraspGoal",
    "GraspOutcome",
    "GraspSkill",
    "HandFeel",
    "HandSense",
    "HandoverRegion",
    "IKResult",
    "OfferConfig",
    "OfferGoal",
    "OfferOutcome",
    "OfferSkill",
    "PlaceConfig",
    "PlaceGoal",
    "PlaceOutcome",
    "PlaceSkill",
    "PoseIK",
    "ReachConfig",
    "ReachGoal",
    "ReachOutcome",
    "ReachSkill",
    "ReactiveArm",
    "ReleaseConfig",
    "ReleaseGoal",
    "ReleaseOutcome",
    "ReleaseSkill",
    "StimulusSource",
    "TakeConfig",
    "TakeGoal",
    "TakeOutcome",
    "TakeSkill",
    "arms_by_side",
    "check_cloud",
    "FailureReason",
    "Observation",
    "Skill",
    "SkillBase",
    "SkillError",
    "SkillGoalError",
    "SkillResult",
    "SkillStatus",
]
