"""SkillBehaviour tick by tick against scripted skills."""

from __future__ import annotations

import py_trees
import pytest
from behaviors_cases import FailureReason, Outcome, ScriptedSkill, manual, tick

from pps_bt.behaviors import (
    BehaviorConfigError,
    Candidates,
    GoalUnavailable,
    SkillBehaviour,
    SkillSpec,
    set_task,
)
from pps_bt.skills.skill import SkillStatus


def _behaviour(outcomes, goal=None, candidates=None):
    skill = ScriptedSkill("reach", outcomes)
    spec = SkillSpec(make=lambda ctx: skill, goal=goal or (lambda inputs: inputs.params["object"]))
    return skill, SkillBehaviour("Reach", spec, candidates)


def test_running_while_the_skill_runs_then_success():
    m = manual()
    set_task(object="duck")
    skill, b = _behaviour([Outcome(3)])
    b.setup(context=m.context)
    assert tick(b) == "RUNNING"                      # started, not yet stepped
    assert skill.goals == ["duck"] and m.context.skills.active == (skill,)
    for _ in range(2):
        m.period()
        assert tick(b) == "RUNNING"
    m.period()
    assert skill.status is SkillStatus.SUCCEEDED
    assert tick(b) == "SUCCESS"
    assert "succeeded" in b.feedback_message
    assert m.context.skills.active == ()              # dropped once done
    assert skill.steps == 3


def test_failure_keeps_the_reason_for_recovery_branches():
    m = manual()
    set_task(object="duck")
    skill, b = _behaviour([Outcome(2, FailureReason.MISSED)])
    b.setup(context=m.context)
    assert tick(b) == "RUNNING"
    m.period()
    assert tick(b) == "RUNNING"
    m.period()
    assert tick(b) == "FAILURE"
    assert b.reason is FailureReason.MISSED
    assert "missed" in b.feedback_message
    assert b.result is not None and b.result.reason is FailureReason.MISSED


def test_preemption_cancels_the_skill():
    m = manual()
    set_task(object="duck")
    skill, b = _behaviour([Outcome(50)])
    b.setup(context=m.context)
    tick(b)
    m.period()
    b.stop(py_trees.common.Status.INVALID)
    assert skill.status is SkillStatus.CANCELLED and skill.cancels == 1
    assert m.context.skills.active == ()


def test_a_goal_that_cannot_be_formed_fails_without_starting():
    m = manual()

    def goal(inputs):
        raise GoalUnavailable("no duck in the OPC")

    skill, b = _behaviour([Outcome(1)], goal=goal)
    b.setup(context=m.context)
    assert tick(b) == "FAILURE"
    assert skill.starts == 0 and "no duck" in b.feedback_message


def test_the_goal_sees_the_current_candidate():
    m = manual()
    candidates = Candidates()
    candidates.set(["top", "side"])
    skill, b = _behaviour([Outcome(1, FailureReason.MISSED), Outcome(1)],
                          goal=lambda inputs: inputs.candidate, candidates=candidates)
    b.setup(context=m.context)
    tick(b)
    m.period()
    assert tick(b) == "FAILURE"
    assert candidates.advance()
    assert tick(b) == "RUNNING"
    m.period()
    assert tick(b) == "SUCCESS"
    assert skill.goals == ["top", "side"]
    assert not candidates.advance() and candidates.current is None


def test_ticking_without_setup_is_a_configuration_error():
    _, b = _behaviour([Outcome(1)])
    with pytest.raises(BehaviorConfigError, match="setup"):
        b.tick_once()
    with pytest.raises(BehaviorConfigError, match="TaskContext"):
        b.setup(context="not a context")
