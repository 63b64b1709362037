"""The place skill on the simulated iCub: pick the box, put it on another table spot."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.experiments.prop_cloud import prop_cloud
from pps_bt.sim import World, WorldConfig
from pps_bt.sim.arena import TABLE_TOP_Z
from pps_bt.skills import FailureReason, Observation, SkillStatus
from pps_bt.skills.arm import ArmConfig, ReactiveArm
from pps_bt.skills.grasp import GraspGoal, GraspSkill
from pps_bt.skills.place import PlaceGoal, PlaceSkill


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


def _drive(world, arms, skill, max_s=40.0):
    t_end = world.time + max_s
    while world.time < t_end:
        for arm in arms.values():
            arm.step()
        status = skill.step(Observation.from_backend(world))
        world.step()
        if status.done:
            return status
    raise AssertionError(f"{skill.name} still {skill.status} ({skill.phase}) after {max_s} s")


def _grasp_box(world, arms, locate=None):
    """Grasp the box from a cloud of it: (its pose before, the skill, the outcome)."""
    T = world.prop_pose("box")
    P, _ = prop_cloud("box", np.random.default_rng(0), 400)
    grasp = GraspSkill(arms, locate=locate)
    grasp.start(GraspGoal("box", P @ T[:3, :3].T + T[:3, 3], table_z_m=TABLE_TOP_Z))
    assert _drive(world, arms, grasp) is SkillStatus.SUCCEEDED, grasp.result.message
    return T, grasp, grasp.result.value


def test_pick_and_place_puts_the_box_on_the_spot_and_lets_go(world, arms):
    # the object's pose in the hand is taken 3 cm too low (a fit off, the grip slid): the
    # hand lowers until the box touches down, it does not let go in the air
    T, grasp, held = _grasp_box(world, arms)
    spot = T[:3, 3] + (0.0, 0.08, 0.004)  # 8 cm to the robot's right on Table 2
    place = PlaceSkill(arms)
    T_hand_object = np.array(held.T_hand_object)
    T_hand_object[:3, 3] += world.hand_pose(held.side)[:3, :3].T @ (0.0, 0.0, -0.03)
    place.start(PlaceGoal(held.side, spot, T_hand_object, "box", closure=held.closure))
    assert _drive(world, arms, place) is SkillStatus.SUCCEEDED, place.result.message
    for _ in range(25):  # half a second later: the box rests where it was put
        for arm in arms.values():
            arm.step()
        world.step()
    p = world.prop_pose("box")[:3, 3]
    assert np.linalg.norm(p[:2] - spot[:2]) < 0.04
    assert abs(p[2] - T[2, 3]) < 0.01  # on the table, upright as before
    assert np.linalg.norm(world.prop_velocity("box")[:3]) < 0.01
    assert np.linalg.norm(p - world.hand_pose(held.side)[:3, 3]) > 0.08


def test_place_with_an_empty_hand_fails_not_held(world, arms):
    place = PlaceSkill(arms)
    place.start(PlaceGoal("right", (-0.35, 0.1, -0.06)))
    assert _drive(world, arms, place, max_s=1.0) is SkillStatus.FAILED
    assert place.result.reason is FailureReason.NOT_HELD


def test_the_held_box_is_seen_in_the_hand_and_put_on_the_spot_from_where_it_is(world, arms):
    # the eyes (here: the box's true surface at its pose now) locate the box in the hand
    # after the lift; the place is then given a pose in the hand 3 cm off sideways and
    # corrects it from what it sees over the spot, then checks the box stayed there
    from pps_bt.experiments.grasp_trial import true_locate

    locate = true_locate(world, "box", np.random.default_rng(1))
    T, grasp, held = _grasp_box(world, arms, locate)
    assert grasp.grip_ok(Observation.from_backend(world))  # what a tree polls on the way
    assert held.in_hand_source == "seen" and "seen in the hand" in grasp.result.message
    T_true = np.linalg.inv(world.hand_pose(held.side)) @ world.prop_pose("box")
    assert np.linalg.norm(held.T_hand_object[:3, 3] - T_true[:3, 3]) < 0.01
    T_wrong = np.array(held.T_hand_object)
    R_hand = world.hand_pose(held.side)[:3, :3]
    T_wrong[:3, 3] += R_hand.T @ (0.0, 0.03, 0.0)  # 3 cm to the robot's right, root frame
    spot = T[:3, 3] + (0.0, 0.08, 0.004)
    place = PlaceSkill(arms, locate=locate)
    place.start(PlaceGoal(held.side, spot, T_wrong, "box", closure=held.closure,
                          model=held.superquadric))
    assert _drive(world, arms, place) is SkillStatus.SUCCEEDED, place.result.message
    out = place.result.value
    assert out.correction_m == pytest.approx(0.03, abs=0.012)
    assert np.isfinite(out.perceived_error_m) and out.perceived_error_m < 0.03
    p = world.prop_pose("box")[:3, 3]
    assert np.linalg.norm(p[:2] - spot[:2]) < 0.03
    assert np.linalg.norm(p - world.hand_pose(held.side)[:3, 3]) > 0.08
    assert not grasp.grip_ok(Observation.from_backend(world))  # the hand let go


def test_a_place_whose_object_is_not_seen_after_the_release_is_not_stable(world, arms):
    # the eyes see the box in the hand but nothing at the place after the release (the
    # box fell elsewhere): NOT_STABLE, not a success judged from an empty hand alone
    from pps_bt.experiments.grasp_trial import true_locate

    seen = true_locate(world, "box", np.random.default_rng(1))
    T, grasp, held = _grasp_box(world, arms)
    place = PlaceSkill(arms, locate=lambda name, guess: seen(name, guess)
                       if place.phase == "look" else None)
    place.start(PlaceGoal(held.side, T[:3, 3] + (0.0, 0.08, 0.004), held.T_hand_object,
                          "box", closure=held.closure, model=held.superquadric))
    assert _drive(world, arms, place) is SkillStatus.FAILED
    assert place.result.reason is FailureReason.NOT_STABLE
    assert "not seen" in place.result.message
