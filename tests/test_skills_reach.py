"""The reach skill on the simulated iCub: real physics, the real controller and planner."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.knowledge import OPC, Object
from pps_bt.pps import Stimulus
from pps_bt.sim import World, WorldConfig
from pps_bt.skills import FailureReason, Observation, SkillGoalError, SkillStatus
from pps_bt.skills.arm import ArmConfig, ReactiveArm
from pps_bt.skills.reach import ReachConfig, ReachGoal, ReachSkill


@pytest.fixture(scope="module")
def world() -> World:
    w = World(WorldConfig(seed=0, eyes=False, props=()))
    yield w
    w.close()


@pytest.fixture()
def arm(world: World) -> ReactiveArm:
    world.reset(0)
    arm = ReactiveArm(world, ArmConfig(side="right"))
    for _ in range(25):  # let the servos settle under gravity after the reset
        arm.step()
        world.step()
    arm.reset()
    return arm


def _drive(world, arm, skill, max_s=15.0, each=None):
    t_end = world.time + max_s
    while world.time < t_end:
        arm.step()
        status = skill.step(Observation.from_backend(world))
        if each is not None:
            each(world)
        world.step()
        if status.done:
            return status
    raise AssertionError(f"skill still {skill.status} after {max_s} s")


def _shifted(world, dp):
    T = np.array(world.hand_pose("right"))
    T[:3, 3] += dp
    return T


def test_clear_reach_ends_within_tolerance_of_the_pose(world, arm):
    goal = ReachGoal("right", _shifted(world, (-0.05, -0.08, -0.05)))
    skill = ReachSkill(arm)
    skill.start(goal)
    assert _drive(world, arm, skill) is SkillStatus.SUCCEEDED
    T = world.link_poses()["r_hand_dh"]  # the simulator's own hand frame
    assert np.linalg.norm(T[:3, 3] - goal.T_root_hand[:3, 3]) < goal.position_tolerance_m
    assert not skill.result.value.planned and skill.result.value.motions == 1


def test_unreachable_goal_fails_without_moving_the_arm(world, arm):
    p0 = world.hand_pose("right")[:3, 3].copy()
    skill = ReachSkill(arm)
    skill.start(ReachGoal.at("right", (-1.2, 0.3, 0.0)))
    assert _drive(world, arm, skill) is SkillStatus.FAILED
    assert skill.result.reason is FailureReason.UNREACHABLE
    for _ in range(25):
        arm.step()
        world.step()
    assert np.linalg.norm(world.hand_pose("right")[:3, 3] - p0) < 0.003


def test_cancel_mid_reach_holds_within_a_period(world, arm):
    skill = ReachSkill(arm)
    skill.start(ReachGoal("right", _shifted(world, (-0.08, -0.12, -0.06))))
    for _ in range(30):  # 0.6 s into a ~1.7 s motion: the hand is moving
        arm.step()
        skill.step(Observation.from_backend(world))
        world.step()
    p0 = world.hand_pose("right")[:3, 3].copy()
    skill.cancel()
    assert skill.status is SkillStatus.CANCELLED and skill.result.status is SkillStatus.CANCELLED
    for _ in range(25):
        arm.step()
        assert skill.step(Observation.from_backend(world)) is SkillStatus.CANCELLED
        world.step()
    # the hand was moving at ~0.1 m/s; the filter lets it coast a few mm, then it holds
    assert np.linalg.norm(world.hand_pose("right")[:3, 3] - p0) < 0.02


def test_obstacle_in_the_opc_makes_a_planned_reach_around_it(world, arm):
    p_hand = world.hand_pose("right")[:3, 3]
    goal_T = _shifted(world, (0.0, -0.18, 0.0))
    centre = p_hand + (0.0, -0.09, 0.0)
    opc = OPC()
    opc.add(Object(name="box", position=tuple(centre), dimensions=(0.05, 0.05, 0.05)),
            source="perception")
    skill = ReachSkill(arm, opc=opc, config=ReachConfig(plan_latency_s=0.4))
    skill.start(ReachGoal("right", goal_T, orientation=False, time_limit_s=20.0))
    inside = []

    def check(w):
        p = w.hand_pose("right")[:3, 3]
        inside.append(bool(np.all(np.abs(p - centre) < 0.025)))

    assert _drive(world, arm, skill, max_s=25.0, each=check) is SkillStatus.SUCCEEDED
    out = skill.result.value
    assert out.planned and out.plans >= 1 and not any(inside)
    assert out.position_error_m < 0.01


def test_time_limit_fails_timeout(world, arm):
    skill = ReachSkill(arm)
    skill.start(ReachGoal("right", _shifted(world, (-0.05, -0.1, -0.05)), time_limit_s=0.3))
    assert _drive(world, arm, skill) is SkillStatus.FAILED
    assert skill.result.reason is FailureReason.TIMEOUT


def test_malformed_goals_raise():
    with pytest.raises(SkillGoalError, match="finite"):
        ReachGoal("right", np.full((4, 4), np.nan))
    with pytest.raises(SkillGoalError, match="side"):
        ReachGoal.at("middle", (0.0, 0.0, 0.0))  # type: ignore[arg-type]


def test_an_object_appearing_on_the_way_makes_the_reach_replan_around_it(world, arm):
    p_hand = world.hand_pose("right")[:3, 3]
    goal_T = _shifted(world, (0.0, -0.18, 0.0))
    opc = OPC()
    skill = ReachSkill(arm, opc=opc, config=ReachConfig(plan_latency_s=0.4))
    skill.start(ReachGoal("right", goal_T, orientation=False, time_limit_s=20.0))
    for _ in range(10):  # the straight line has begun
        arm.step()
        skill.step(Observation.from_backend(world))
        world.step()
    centre = p_hand + (0.0, -0.12, 0.0)
    opc.add(Object(name="cup", position=tuple(centre), dimensions=(0.05, 0.05, 0.05)),
            source="perception")
    assert _drive(world, arm, skill, max_s=25.0) is SkillStatus.SUCCEEDED
    out = skill.result.value
    assert out.planned and out.motions >= 2 and out.plans >= 1


def test_the_pps_bounds_the_reach_a_head_at_the_goal_stalls_it(world):
    world.reset(0)
    stimuli: list[Stimulus] = []
    arm = ReactiveArm(world, ArmConfig(side="right"), stimuli=lambda: stimuli)
    goal_T = _shifted(world, (-0.05, -0.08, -0.05))
    head = goal_T[:3, 3]
    stimuli.append(Stimulus("partner/head", head, 0.1, 0.0, False))
    skill = ReachSkill(arm)
    skill.start(ReachGoal("right", goal_T))
    gaps = []
    assert _drive(world, arm, skill, each=lambda w: gaps.append(
        np.linalg.norm(w.hand_pose("right")[:3, 3] - head))) is SkillStatus.FAILED
    assert skill.result.reason is FailureReason.STALLED
    assert min(gaps) > 0.1  # the hand never touched the head's surface
