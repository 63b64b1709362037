"""The real arm under the planner: kinematics, IK, capsule checks and REALISE."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import (
    MultiPointPlanner,
    control_points,
    tabletop_scene,
    trajectory_from_plan,
)
from pps_bt.planning.arm_model import arm_model, capsules_hit
from pps_bt.planning.trajectory_check import check_trajectory


@pytest.fixture(scope="module")
def arm():
    return arm_model("right", True)


def test_reduced_kinematics_match_control_points(arm):
    cp = control_points("right", True)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(arm.lower, arm.upper)
        a, b = arm.control_points(q), cp.positions(q)
        for k in ("hand", "mp", "elbow", "wrist", "shoulder"):
            assert np.allclose(a[k], b[k], atol=1e-9), k


def test_ik_reaches_fk_targets_within_limits(arm):
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(30):
        q_true = rng.uniform(arm.lower, arm.upper)
        p = arm.control_points(q_true)
        sol = arm.solve(p["hand"], arm.home(), p["elbow"])
        assert np.all(sol.q >= arm.lower - 1e-12) and np.all(sol.q <= arm.upper + 1e-12)
        errors.append(sol.hand_error_m)
    assert np.median(errors) < 1e-3
    assert np.mean(np.array(errors) < 0.01) >= 0.8


def test_capsule_check_catches_a_crafted_colliding_motion(arm):
    q_a = arm.home()
    p = arm.points(q_a)
    # a thin post across the middle of the upper arm, clear of every other link
    mid = 0.5 * (p[0] + p[1])
    post = (mid[0] - 0.005, mid[1] - 0.005, mid[2] - 0.005,
            mid[0] + 0.005, mid[1] + 0.005, mid[2] + 0.005)
    assert not arm.capsules_clear(q_a, [post])
    far = (1.0, 1.0, 1.0, 1.1, 1.1, 1.1)
    assert arm.capsules_clear(q_a, [far])
    # a motion whose ends are clear but whose middle sweeps the forearm through a box
    q_b = q_a.copy()
    q_b[5] += 0.8  # shoulder yaw swings the forearm sideways
    ends = arm.dense_points(np.stack([q_a, q_b]))
    sweep_mid = ends[len(ends) // 2]
    c = 0.5 * (sweep_mid[1] + sweep_mid[2])
    box = (c[0] - 0.01, c[1] - 0.01, c[2] - 0.01, c[0] + 0.01, c[1] + 0.01, c[2] + 0.01)
    assert arm.capsules_clear(q_a, [box]) and arm.capsules_clear(q_b, [box])
    assert not arm.motion_clear(q_a, q_b, [box])
    # the vectorised test agrees with the per-posture one
    rng = np.random.default_rng(2)
    boxes = tabletop_scene(0).aabbs(0.03)
    pts = np.array([arm.points(rng.uniform(arm.lower, arm.upper)) for _ in range(200)])
    hit = capsules_hit(pts, np.array(boxes))
    assert np.array_equal(hit, [not arm.capsules_clear_points(x, boxes) for x in pts])


def _dense_clear(arm, plan, scene, radius):
    """Independent check: the joint path's capsules (full-model FK) against the raw boxes."""
    cp = control_points("right", True)
    boxes = np.array(scene.aabbs(radius))
    for a, b in zip(plan.q_rad[:-1], plan.q_rad[1:], strict=True):
        n = max(2, int(np.max(np.abs(b - a)) / 0.005))
        pts = []
        for s in np.linspace(0.0, 1.0, n + 1):
            p = cp.positions(a + s * (b - a))
            pts.append([p["shoulder"], p["elbow"], p["wrist"], p["hand"]])
        if capsules_hit(np.array(pts), boxes).any():
            return False
    return True


@pytest.mark.parametrize("seed", [4, 5, 21])
def test_real_arm_plans_keep_every_link_clear_and_time_in_joint_space(arm, seed):
    # 4 and 5 take the shortcut (joint line to a goal posture), 21 the Cartesian search
    planner = MultiPointPlanner(seed=0)
    scene = tabletop_scene(seed)
    plan = planner.plan(scene)
    assert plan.success, plan.message
    assert plan.q_rad.shape == (len(plan.hand_m), 10)
    assert (plan.modular_calls > 0) == (seed == 21)
    # the forearm is rigid: every via point is a posture of the arm
    for q, h, e in zip(plan.q_rad, plan.hand_m, plan.elbow_m, strict=True):
        p = arm.control_points(q)
        assert np.allclose(p["hand"], h) and np.allclose(p["elbow"], e)
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
    assert np.linalg.norm(plan.hand_m[-1] - scene.goal.centre_m) < planner.config.ik_tolerance_m
    assert _dense_clear(arm, plan, scene, 0.03)
    assert check_trajectory(trajectory_from_plan(plan), scene).clear
    traj = trajectory_from_plan(plan)
    mid = 0.5 * (traj.start_s + traj.end_s)
    q = traj.sample_joints(mid)
    assert q is not None
    assert np.allclose(traj.sample(mid)["elbow"], arm.control_points(q)["elbow"])


def test_ik_pulls_the_joints_towards_a_reference_posture_in_the_null_space(arm):
    rng = np.random.default_rng(3)
    q_goal = arm.clip(arm.home() + rng.normal(0.0, 0.3, arm.dof))
    target = arm.points(q_goal)[3]
    q_ref = arm.clip(q_goal + rng.normal(0.0, 0.2, arm.dof))
    free = arm.solve(target, arm.home())
    pulled = arm.solve(target, arm.home(), q_ref=q_ref)
    for sol in (free, pulled):
        assert sol.hand_error_m < 1e-3
        assert np.all(sol.q >= arm.lower) and np.all(sol.q <= arm.upper)
    assert np.linalg.norm(pulled.q - q_ref) < np.linalg.norm(free.q - q_ref)


def test_hand_jacobian_matches_finite_differences(arm):
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.lower, arm.upper)
    _, J = arm._hand_jacobian(q)
    eps = 1e-6
    fd = np.stack([(arm.points(q + eps * e)[3] - arm.points(q - eps * e)[3]) / (2 * eps)
                   for e in np.eye(arm.dof)], axis=1)
    assert np.allclose(J, fd, atol=1e-6)


def test_postures_at_a_goal_are_distinct_clear_and_reach_it(arm):
    scene = tabletop_scene(8)
    boxes = scene.aabbs(0.035)
    found, runs = arm.postures_at(scene.goal.centre_m, boxes, max_postures=3,
                                  q_near=arm.home())
    assert len(found) == 3 and runs >= 3
    for q in found:
        assert np.linalg.norm(arm.points(q)[3] - scene.goal.centre_m) < 0.005
        assert arm.capsules_clear(q, boxes)
    assert min(np.max(np.abs(a - b)) for i, a in enumerate(found) for b in found[i + 1:]) >= 0.1
    change = [np.max(np.abs(q - arm.home())) for q in found]
    assert change == sorted(change)
