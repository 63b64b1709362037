"""The independent check: the arm's capsules along the followed trajectory, not the plan."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import (
    Box,
    CartesianTrajectory,
    MultiPointConfig,
    MultiPointPlanner,
    Scene,
    seed_ompl,
    tabletop_scene,
    trajectory_from_plan,
)
from pps_bt.planning.arm_model import arm_model, goal_postures
from pps_bt.planning.trajectory_check import check_trajectory


@pytest.fixture(scope="module")
def arm():
    return arm_model("right", True)


def _goal_far() -> Box:
    return Box(centre_m=(-0.3, 0.3, 0.5), size_m=(0.1, 0.1, 0.1), name="goal")


def test_a_joint_plan_whose_forearm_crosses_a_box_fails(arm):
    q_a = arm.home()
    q_b = q_a.copy()
    q_b[5] += 0.8  # shoulder yaw swings the forearm sideways
    traj = CartesianTrajectory(
        times_s=np.array([0.0, 1.0]),
        via_points_m={"hand": np.stack([arm.control_points(q)["hand"] for q in (q_a, q_b)])},
        joints_rad=np.stack([q_a, q_b]),
        arm=arm,
    )
    free = Scene(obstacles=(), goal=_goal_far())
    ok = check_trajectory(traj, free)
    assert ok.clear and not ok.penetrates and ok.samples >= 160
    # a 2 cm cube on the forearm halfway through the swing, clear of both end postures
    mid = arm.points(0.5 * (q_a + q_b))
    c = 0.5 * (mid[1] + mid[2])
    box = Box(centre_m=c, size_m=(0.02, 0.02, 0.02), name="post")
    scene = Scene(obstacles=(box,), goal=_goal_far())
    for q in (q_a, q_b):
        assert arm.capsules_clear(q, scene.aabbs(0.01))
    bad = check_trajectory(traj, scene, radius_m=0.01)
    assert not bad.clear and bad.penetrates
    assert bad.first_hit.startswith("forearm / post")


def test_a_cartesian_plan_is_followed_by_ik_and_its_errors_reported(arm):
    q0 = arm.home()
    p0 = arm.control_points(q0)
    hand = np.stack([p0["hand"], p0["hand"] + [0.0, 0.0, -0.05]])
    elbow = np.stack([p0["elbow"], p0["elbow"]])
    traj = CartesianTrajectory(times_s=np.array([0.0, 1.0]),
                               via_points_m={"hand": hand, "elbow": elbow})
    c = check_trajectory(traj, Scene(obstacles=(), goal=_goal_far()), q0)
    assert c.clear and c.max_hand_error_m < 0.005
    assert c.samples == 11


def test_a_points_plan_the_arm_cannot_follow_fails_and_the_real_arm_plan_passes(arm):
    seed_ompl(0)
    points = MultiPointPlanner(config=MultiPointConfig(real_arm=False), seed=0)
    # scenes where the arm following the thesis' plan of points touched a box in 3 of 3 runs
    for seed in (26, 13, 8, 3):
        scene = tabletop_scene(seed)
        cartesian = points.plan(scene)
        assert cartesian.success
        check = check_trajectory(trajectory_from_plan(cartesian), scene, arm.home())
        if not check.clear:
            break
    else:
        pytest.fail("every plan of points passed the check this time")
    assert check.first_hit  # names the link and the box
    real = MultiPointPlanner(seed=0).plan(scene)  # the default: held to the real arm
    assert real.success, real.message
    assert check_trajectory(trajectory_from_plan(real), scene).clear


def test_goal_postures_are_clear_and_put_the_hand_on_the_goal(arm):
    scene = tabletop_scene(8)
    found = goal_postures(arm, scene, tries=20, max_postures=2)
    assert found
    for q in found:
        assert np.linalg.norm(arm.control_points(q)["hand"] - scene.goal.centre_m) < 0.005
        assert arm.capsules_clear(q, scene.aabbs(0.035))
