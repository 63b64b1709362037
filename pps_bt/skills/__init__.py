"""Skills: multi-period actions over the reactive controller, the planner and the hands.

Reach, grasp, release, place, give, receive and look-at are plain objects with
``start(goal)``, ``step(obs) -> SkillStatus`` and ``cancel()`` and a typed
:class:`SkillResult` (DESIGN.md §5). They run without a tree; :mod:`pps_bt.behaviors`
wraps them. A library: it imports no simulator, no experiments and no plotting.
"""

from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    Skill,
    SkillError,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)

__all__ = [
    "FailureReason",
    "Observation",
    "Skill",
    "SkillError",
    "SkillGoalError",
    "SkillResult",
    "SkillStatus",
]
