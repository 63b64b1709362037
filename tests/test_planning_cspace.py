"""C-space baselines: OMPL RRT*, PRM* and RRTConnect over the 10 torso and arm joints."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import (
    CSPACE_PLANNERS,
    Box,
    CSpacePlanner,
    PlanStatus,
    Scene,
    UnknownPlannerError,
    seed_ompl,
    tabletop_scene,
)
from pps_bt.robot import arm_joint_names


@pytest.fixture(scope="module")
def easy_scene():
    seed_ompl(0)
    table = tabletop_scene(0).obstacles[0]
    return Scene((table,), tabletop_scene(0).goal)


def _link_points(planner, q, n=40):
    segs = planner.link_segments(q)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return np.concatenate([np.asarray(a) + s * (np.asarray(b) - np.asarray(a)) for a, b in segs])


@pytest.mark.parametrize("name", CSPACE_PLANNERS)
def test_each_planner_solves_an_easy_scene(easy_scene, name):
    planner = CSpacePlanner(name)
    assert planner.arm.joint_names == arm_joint_names("right", with_torso=True)
    r = planner.plan(easy_scene, time_limit_s=1.0)
    assert r.success, r.message
    assert r.path_q.shape[1] == 10
    arm = planner.arm
    assert np.allclose(r.path_q[0], arm.home())
    end = arm.positions(r.path_q[-1])["hand"]
    assert np.linalg.norm(end - easy_scene.goal.centre_m) < 0.006
    assert np.all(r.path_q >= arm.lower - 1e-9) and np.all(r.path_q <= arm.upper + 1e-9)
    # every link, densely along the densified path, stays out of the raw boxes
    table = easy_scene.obstacles[0]
    step = max(1, len(r.hand_m) // 200)
    from pps_bt.planning.cspace import _densify

    for q in _densify(r.path_q, 0.02)[::step]:
        pts = _link_points(planner, q)
        assert not np.any(np.all((pts >= table.lower_m) & (pts <= table.upper_m), axis=1))
    assert (
        r.cost_hand_m
        >= np.linalg.norm(easy_scene.goal.centre_m - arm.positions(arm.home())["hand"]) - 0.01
    )
    assert r.cost_elbow_m > 0.0


def test_unknown_planner_raises():
    with pytest.raises(UnknownPlannerError, match="rrtconnect"):
        CSpacePlanner("bitstar")


def test_bad_inputs_give_failed_results(easy_scene):
    planner = CSpacePlanner("rrtconnect")
    r = planner.plan(easy_scene, q_start=np.full(10, np.nan), time_limit_s=0.5)
    assert r.status is PlanStatus.INVALID_INPUT
    r = planner.plan(easy_scene, time_limit_s=-1.0)
    assert r.status is PlanStatus.INVALID_INPUT
    hand = planner.arm.positions(planner.arm.home())["hand"]
    blocked = Scene(
        (*easy_scene.obstacles, Box(hand, (0.05, 0.05, 0.05), name="on_hand")), easy_scene.goal
    )
    assert planner.plan(blocked, time_limit_s=0.5).status is PlanStatus.START_IN_COLLISION
    far = Scene(easy_scene.obstacles, Box((-1.5, 0.0, 0.0), (0.15, 0.15, 0.15)))
    r = planner.plan(far, time_limit_s=0.5)
    assert r.status is PlanStatus.GOAL_UNREACHABLE and "IK" in r.message and r.ik_time_s > 0


def test_rrtconnect_path_is_collision_free_in_clutter():
    scene = tabletop_scene(1)
    planner = CSpacePlanner("rrtconnect")
    r = planner.plan(scene, time_limit_s=5.0)
    assert r.success, r.message
    from pps_bt.planning.cspace import _densify

    lo = np.array([b.lower_m for b in scene.obstacles])
    hi = np.array([b.upper_m for b in scene.obstacles])
    for q in _densify(r.path_q, 0.01):
        pts = _link_points(planner, q)[:, None, :]
        inside = np.all((pts >= lo) & (pts <= hi), axis=2)
        assert not inside.any()


def test_rrtstar_reports_its_first_solution_and_refines_to_the_limit(easy_scene):
    plan = CSpacePlanner("rrtstar").plan(easy_scene, time_limit_s=1.5)
    assert plan.success
    assert plan.ik_time_s <= plan.first_solution_s <= plan.plan_time_s
    assert plan.plan_time_s >= 1.4  # it kept refining after the first solution
