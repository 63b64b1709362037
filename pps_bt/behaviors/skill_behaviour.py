"""A py_trees behaviour around any :class:`~pps_bt.skills.skill.Skill`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pps_bt.behaviors.base import ContextBehaviour, Status
from pps_bt.behaviors.context import Candidates, GoalInputs, TaskContext
from pps_bt.behaviors.errors import GoalUnavailable
from pps_bt.behaviors.params import task_params
from pps_bt.skills.skill import FailureReason, Skill, SkillResult, SkillStatus

__all__ = ["SkillBehaviour", "SkillSpec"]


@dataclass(frozen=True)
class SkillSpec:
    """How a tree gets one of its skills.

    Attributes:
        make: builds the skill once, in ``setup``, from the task context (a real skill
            takes the backend and the reactive arm it closed over; a test returns a
            scripted one).
        goal: builds the skill's goal when the behaviour starts, from the OPC and the task
            parameters (:class:`GoalInputs`); raises :class:`GoalUnavailable` when no goal
            can be formed now.
    """

    make: Callable[[TaskContext], Skill[Any]]
    goal: Callable[[GoalInputs], Any]


class SkillBehaviour(ContextBehaviour):
    """Runs a skill: started on ``initialise``, stepped by the runtime every control period.

    * ``initialise``: builds the goal, ``skill.start(goal)``, activates the skill in the
      context's :class:`~pps_bt.behaviors.context.SkillSet`;
    * ``update``: RUNNING while the skill runs; SUCCESS when it SUCCEEDED; FAILURE when it
      FAILED (``feedback_message`` = ``"<skill>: <reason> - <message>"``, the reason kept
      in :attr:`reason` for recovery branches), was CANCELLED, or no goal could be formed;
    * ``terminate(INVALID)`` (preempted by a higher branch, a stop): ``skill.cancel()``.

    Args:
        name: the node's name.
        spec: the skill and its goal builder.
        candidates: alternatives whose current one the goal builder sees as
            ``inputs.candidate`` (grasp poses), or None.
    """

    def __init__(self, name: str, spec: SkillSpec, candidates: Candidates | None = None) -> None:
        super().__init__(name)
        self.spec = spec
        self.candidates = candidates
        self.skill: Skill[Any] | None = None
        self.reason: FailureReason | None = None
        self.result: SkillResult[Any] | None = None
        self._no_goal: str | None = None

    def setup(self, **kwargs: Any) -> None:
        """Connect to the context and build the skill (once)."""
        super().setup(**kwargs)
        if self.skill is None:
            self.skill = self.spec.make(self.context)

    def _skill(self) -> Skill[Any]:
        if self.skill is None:
            self.context  # noqa: B018 - raises the "setup first" error
            self.skill = self.spec.make(self.context)
        return self.skill

    def initialise(self) -> None:
        """Build the goal and start the skill."""
        skill = self._skill()
        self.reason, self.result, self._no_goal = None, None, None
        context = self.context
        candidate = self.candidates.current if self.candidates is not None else None
        try:
            goal = self.spec.goal(GoalInputs(context, task_params(), context.now, candidate))
        except GoalUnavailable as error:
            self._no_goal = str(error)
            return
        skill.start(goal)
        context.skills.activate(skill)

    def update(self) -> Status:
        """The skill's status as a tree status (never blocks)."""
        if self._no_goal is not None:
            self.feedback_message = f"no goal: {self._no_goal}"
            return Status.FAILURE
        skill = self._skill()
        status = skill.status
        if status in (SkillStatus.RUNNING, SkillStatus.IDLE):
            self.feedback_message = f"{skill.name} running"
            return Status.RUNNING
        self.result = skill.result
        message = self.result.message if self.result is not None else ""
        if status is SkillStatus.SUCCEEDED:
            self.feedback_message = f"{skill.name} succeeded" + (f": {message}" if message else "")
            return Status.SUCCESS
        if status is SkillStatus.FAILED:
            self.reason = self.result.reason if self.result is not None else None
            why = self.reason.value if self.reason is not None else "failed"
            self.feedback_message = f"{skill.name}: {why}" + (f" - {message}" if message else "")
            return Status.FAILURE
        self.feedback_message = f"{skill.name} cancelled"
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        """Cancel the skill when preempted (``new_status`` INVALID)."""
        skill = self.skill
        if skill is None or self._context is None:
            return
        if new_status is Status.INVALID and skill.status is SkillStatus.RUNNING:
            skill.cancel()
        if new_status is Status.INVALID or skill.status.done:
            self._context.skills.deactivate(skill)
