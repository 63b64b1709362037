"""The partner drawn per run (body proportions, seat) and the pursuing head or hand."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.sim import MotionError
from pps_bt.sim.human import HumanBody, HumanPose, solve_pose
from pps_bt.sim.motion import Pursuit
from pps_bt.sim.partner_draw import HEIGHT_RANGE_M, PartnerDraw

FLOOR = -0.732


def test_draw_is_deterministic_by_seed_and_varies_the_body():
    assert PartnerDraw.sample(7) == PartnerDraw.sample(7)
    draws = [PartnerDraw.sample(s) for s in range(30)]
    heights = [d.body.height for d in draws]
    assert min(heights) >= HEIGHT_RANGE_M[0] and max(heights) <= HEIGHT_RANGE_M[1]
    assert max(heights) - min(heights) > 0.25
    for name in ("trunk", "arms", "shoulders"):
        vals = [getattr(d.body, name) for d in draws]
        assert np.std(vals) > 0.01, name
    assert len({d.seat for d in draws}) == 30
    assert PartnerDraw.sample(3).start((-0.95, 0.0, 0.0)) != (-0.95, 0.0, 0.0)


def test_proportions_change_the_geometry_and_keep_the_standing_height():
    ref, long_trunk = HumanBody(1.75), HumanBody(1.75, trunk=1.1, arms=0.9, shoulders=1.1)
    pose = HumanPose(root=np.array([-1.0, 0.0, 0.0]))
    a, b = solve_pose(ref, pose, FLOOR), solve_pose(long_trunk, pose, FLOOR)
    assert np.isclose(a["head"][0][2], b["head"][0][2])  # standing head height: the height
    assert b["pelvis"][0][2] < a["pelvis"][0][2] - 0.05  # longer trunk: hips lower
    width = np.linalg.norm(b["shoulders"][1] - b["shoulders"][0])
    assert np.isclose(width, 1.1 * np.linalg.norm(a["shoulders"][1] - a["shoulders"][0]))
    assert np.isclose(long_trunk.arm_reach, 0.9 * ref.arm_reach)
    assert np.isclose(ref.hip_z, 0.93) and np.isclose(ref.head_height(1.0), 1.20)
    with pytest.raises(MotionError, match="trunk"):
        HumanBody(1.75, trunk=1.5)


def test_world_is_built_with_the_drawn_partner():
    from pps_bt.sim import World

    draw = PartnerDraw.sample(5)
    world = World(draw.world_config(seed=0, eyes=False, skin=False, props=()))
    try:
        assert world.human.body == draw.body
        assert np.allclose(world.human.parts()["hip_center"][0][:2],
                           np.array(draw.start((-0.95, 0.0, 0.0))[:2]))
        head = world.human.parts()["head"][0]
        goal = head + np.array([0.1, 0.0, -0.05])
        world.human.steer("head", goal)  # a steered head leans toward the point at once
        assert np.linalg.norm(world.human.parts()["head"][0] - head) > 0.05
        world.human.steer("head", None)
        assert np.allclose(world.human.parts()["head"][0], head)
        with pytest.raises(MotionError, match="steer channel"):
            world.human.steer("root", goal)
    finally:
        world.close()


def test_pursuit_follows_a_moving_point_and_stops_after_30cm():
    p = np.zeros(3)
    pursuit = Pursuit(0.2, engage_m=1.0)
    goal = np.array([1.0, 0.0, 0.0])
    path = [p]
    for k in range(200):
        goal = np.array([1.0, 0.002 * k, 0.0])  # the point retreats sideways at 0.1 m/s
        gap = float(np.linalg.norm(goal - p)) - 0.1
        p = pursuit.step(p, goal, gap, 0.02)
        path.append(p)
    assert pursuit.stopped == "travel"
    assert np.isclose(pursuit.travelled_m, 0.30)
    steps = np.diff(np.array(path), axis=0)
    moving = steps[np.linalg.norm(steps, axis=1) > 0]
    assert np.allclose(np.linalg.norm(moving[:-1], axis=1), 0.2 * 0.02)
    assert moving[0, 1] == 0.0 and moving[-1, 1] > 3e-4  # it turned to follow the point


def test_pursuit_holds_before_contact_and_resumes_when_the_point_moves_away():
    pursuit = Pursuit(0.3, stop_gap_m=0.01)
    p = np.zeros(3)
    assert np.array_equal(pursuit.step(p, np.array([0.1, 0, 0]), 0.012, 0.02), p)
    assert pursuit.held_steps == 1 and pursuit.stopped is None
    q = pursuit.step(p, np.array([0.5, 0, 0]), 0.2, 0.02)
    assert np.isclose(q[0], 0.006)


def test_a_head_pursues_on_its_lean_sphere_and_stops_at_the_lean_limit():
    pivot = np.zeros(3)
    head = np.array([0.0, 0.0, 0.7])
    pursuit = Pursuit(0.3, max_travel_m=5.0, engage_m=10.0)
    for _ in range(400):
        head = pursuit.step(head, np.array([2.0, 0.0, 0.0]), 1.0, 0.02, pivot=pivot)
    assert np.isclose(np.linalg.norm(head - pivot), 0.7)
    assert pursuit.stopped == "reach"
    assert np.degrees(np.arccos(head[2] / 0.7)) <= 60.0 + 1e-6


def test_a_partner_leans_just_enough_to_reach_a_far_hand_target():
    """A hand target beyond the upright reach tilts the trunk by the smallest angle that
    brings the shoulder within 97 % of the arm's reach; the head stays on the trunk's axis
    (a short partner offering at the robot's handover point must not bow over it)."""
    from pps_bt.sim import World
    from pps_bt.sim.human import upright_shoulder

    draw = PartnerDraw.sample(2)  # 1.57 m: the handover point is 17 cm beyond its reach
    world = World(draw.world_config(seed=0, eyes=False, skin=False, props=()))
    try:
        human, body = world.human, draw.body
        pose = human.pose_at(world.time)
        upright = human.parts()
        shoulder0 = upright_shoulder(body, pose.root, "right", FLOOR, pose.seat)
        target = np.array([-0.40, 0.12, 0.10])
        excess = np.linalg.norm(target - shoulder0) - 0.97 * body.arm_reach
        assert excess > 0.1
        human.steer("right_hand", target)
        parts = human.parts()
        assert np.linalg.norm(parts["right_hand"][0] - target) < 0.01  # reached
        shoulder = parts["right_shoulder"][0]
        assert abs(np.linalg.norm(target - shoulder) - 0.97 * body.arm_reach) < 0.005
        hip, head = parts["hip_center"][0], parts["head"][0]
        centre = parts["shoulder_center"][0]
        trunk = (centre - hip) / np.linalg.norm(centre - hip)
        lean = np.arccos(np.clip(trunk[2], -1, 1))
        assert 0.1 < lean < np.deg2rad(45.0)
        forward = np.linalg.norm((head - upright["head"][0])[:2])
        assert abs(forward - body.hip_to_head * np.sin(lean)) < 0.005
        human.steer("right_hand", shoulder0 + 0.5 * (target - shoulder0))  # within reach
        assert np.allclose(human.parts()["head"][0], upright["head"][0])  # upright again
    finally:
        world.close()
