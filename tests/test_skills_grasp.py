"""The grasp skill on the simulated iCub: a prop on Table 2 picked by physics, the verdict
from the robot's own sensors checked against the simulator's ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.experiments.prop_cloud import prop_cloud
from pps_bt.sim import World, WorldConfig
from pps_bt.sim.arena import TABLE_TOP_Z
from pps_bt.skills import FailureReason, Observation, SkillGoalError, SkillStatus
from pps_bt.skills.arm import ArmConfig, ReactiveArm
from pps_bt.skills.grasp import GraspConfig, GraspGoal, GraspSkill, check_cloud


@pytest.fixture(scope="module")
def world() -> World:
    w = World(WorldConfig(seed=0, eyes=False, props=("box",)))
    yield w
    w.close()


@pytest.fixture()
def arms(world: World) -> dict[str, ReactiveArm]:
    world.reset(0)
    return {"right": ReactiveArm(world, ArmConfig(side="right")),
            "left": ReactiveArm(world, ArmConfig(side="left", with_torso=False))}


def _cloud(world: World, name: str = "box", shift=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = world.prop_pose(name)
    P, _ = prop_cloud(name, np.random.default_rng(0), 400)
    return P @ T[:3, :3].T + T[:3, 3] + np.asarray(shift)


def _drive(world, arms, skill, max_s=40.0, each=None):
    t_end = world.time + max_s
    while world.time < t_end:
        for arm in arms.values():
            arm.step()
        status = skill.step(Observation.from_backend(world))
        if each is not None:
            each()
        world.step()
        if status.done:
            return status
    raise AssertionError(f"grasp still {skill.status} ({skill.phase}) after {max_s} s")


def test_box_on_the_table_ends_held_and_moves_with_the_hand(world, arms):
    p0 = world.prop_pose("box")[:3, 3].copy()
    skill = GraspSkill(arms)
    skill.start(GraspGoal("box", _cloud(world), table_z_m=TABLE_TOP_Z))
    status = _drive(world, arms, skill)
    r = skill.result
    assert status is SkillStatus.SUCCEEDED, r.message
    assert r.value.verdict == "held" and r.value.curl < 0.93
    # ground truth: the box rose with the hand and sits in it
    p1 = world.prop_pose("box")[:3, 3]
    assert p1[2] - p0[2] > 0.08
    assert np.linalg.norm(p1 - world.hand_pose(r.value.side)[:3, 3]) < 0.07


def test_one_sided_cloud_is_completed_and_the_grip_holds_the_lift(world, arms):
    # what the left eye sees of the box: the faces towards it, not the last centimetre
    # above the table; the skill completes the hidden side and the bottom before the fit
    eye = np.array([-0.082, -0.034, 0.352])
    T = world.prop_pose("box")
    P, N = prop_cloud("box", np.random.default_rng(1), 800)
    P, N = P @ T[:3, :3].T + T[:3, 3], N @ T[:3, :3].T
    seen = P[(np.einsum("ij,ij->i", N, eye - P) > 0) & (P[:, 2] > TABLE_TOP_Z + 0.01)]
    p0 = T[:3, 3].copy()
    skill = GraspSkill(arms)
    skill.start(GraspGoal("box", seen, table_z_m=TABLE_TOP_Z, viewpoint=tuple(eye)))
    status = _drive(world, arms, skill)
    r = skill.result
    assert status is SkillStatus.SUCCEEDED, r.message
    # the fit sits on the table around the true centre, not on the seen faces
    assert np.linalg.norm(np.subtract(r.value.superquadric.center, p0)) < 0.012
    p1 = world.prop_pose("box")[:3, 3]
    assert p1[2] - p0[2] > 0.08  # ground truth: lifted with the hand
    assert np.linalg.norm(p1 - world.hand_pose(r.value.side)[:3, 3]) < 0.07


def test_box_taken_away_after_the_fit_is_missed_not_assumed(world, arms):
    skill = GraspSkill(arms, config=GraspConfig(max_attempts=1))
    skill.start(GraspGoal("box", _cloud(world), table_z_m=TABLE_TOP_Z))
    moved = []

    def take_away():
        if skill.phase == "approach" and not moved:
            world.set_prop_pose("box", (-0.6, -0.4, TABLE_TOP_Z + 0.05))
            moved.append(True)

    assert _drive(world, arms, skill, each=take_away) is SkillStatus.FAILED
    assert moved and skill.result.reason is FailureReason.MISSED
    assert skill.result.value.verdict == "missed"


def test_object_out_of_reach_fails_unreachable_without_moving(world, arms):
    p_hand = {s: world.hand_pose(s)[:3, 3].copy() for s in arms}
    skill = GraspSkill(arms)
    skill.start(GraspGoal("box", _cloud(world, shift=(-0.6, 0.0, 0.0)), table_z_m=TABLE_TOP_Z))
    assert _drive(world, arms, skill, max_s=10.0) is SkillStatus.FAILED
    assert skill.result.reason is FailureReason.UNREACHABLE, skill.result.message
    for s, p in p_hand.items():
        assert np.linalg.norm(world.hand_pose(s)[:3, 3] - p) < 0.005


@pytest.mark.parametrize("case", ["few", "nan", "two", "flat"])
def test_bad_clouds_fail_bad_input(world, arms, case):
    P = _cloud(world)
    if case == "few":
        P = P[:5]
    elif case == "nan":
        P = np.full_like(P, np.nan)
    elif case == "two":
        P = np.vstack([P, P + (0.0, 0.2, 0.0)])
    else:
        P = P.copy()
        P[:, 2] = -0.05
    if case != "flat":  # a plane passes the cloud check; the fit refuses it
        assert check_cloud(P) != ""
    skill = GraspSkill(arms)
    skill.start(GraspGoal("box", P, table_z_m=TABLE_TOP_Z))
    assert _drive(world, arms, skill, max_s=5.0) is SkillStatus.FAILED
    assert skill.result.reason is FailureReason.BAD_INPUT, skill.result.message


def test_a_goal_without_points_or_model_raises():
    with pytest.raises(SkillGoalError, match="points or a superquadric"):
        GraspGoal("box")


def test_cancel_during_the_approach_holds_the_arm(world, arms):
    skill = GraspSkill(arms)
    skill.start(GraspGoal("box", _cloud(world), table_z_m=TABLE_TOP_Z))
    t_end = world.time + 30.0
    while skill.phase != "approach" and world.time < t_end:
        for arm in arms.values():
            arm.step()
        skill.step(Observation.from_backend(world))
        world.step()
    assert skill.phase == "approach"
    side = skill.side
    p0 = world.hand_pose(side)[:3, 3].copy()
    skill.cancel()
    assert skill.status is SkillStatus.CANCELLED
    for _ in range(25):
        for arm in arms.values():
            arm.step()
        world.step()
    assert np.linalg.norm(world.hand_pose(side)[:3, 3] - p0) < 0.01
