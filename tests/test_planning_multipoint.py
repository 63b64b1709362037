"""Algorithm 3: hand, forearm midpoint and elbow plans on seeded tabletop scenes.

The Cartesian plan of points (``real_arm=False``, the thesis' planner) is the benchmark's
baseline and the oracle of these tests; the planner as it ships (held to the real arm)
must give the same answers to bad input, and GOAL_UNREACHABLE where no arm posture clears.
"""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import (
    Box,
    MultiPointConfig,
    MultiPointPlanner,
    PlanStatus,
    Scene,
    SceneError,
    control_points,
    estimate_workspace,
    seed_ompl,
    tabletop_scene,
)


@pytest.fixture(scope="module")
def planner():
    seed_ompl(0)
    return MultiPointPlanner(estimate_workspace(), MultiPointConfig(real_arm=False), seed=0)


@pytest.fixture(scope="module")
def real_planner():
    return MultiPointPlanner(estimate_workspace(), seed=0)


@pytest.fixture(params=["points", "real_arm"])
def any_planner(request, planner, real_planner):
    return planner if request.param == "points" else real_planner


def _hits(points, boxes):
    """Boolean per point (..., 3): inside any box."""
    out = np.zeros(points.shape[:-1], dtype=bool)
    for b in boxes:
        out |= np.all((points >= b.lower_m) & (points <= b.upper_m), axis=-1)
    return out


def _assert_collision_free(plan, scene, step=0.002):
    """Independent dense check: every control point path and the forearm line, raw boxes."""
    boxes = scene.obstacles
    hand, mp, elbow = plan.hand_m, plan.mp_m, plan.elbow_m
    u = np.linspace(0.0, 1.0, 80)[None, :, None]
    for k in range(len(hand) - 1):
        longest = max(np.linalg.norm(p[k + 1] - p[k]) for p in (hand, mp, elbow))
        s = np.linspace(0.0, 1.0, max(3, int(longest / step)))[:, None]
        h = hand[k] + s * (hand[k + 1] - hand[k])
        m = mp[k] + s * (mp[k + 1] - mp[k])
        e = elbow[k] + s * (elbow[k + 1] - elbow[k])
        for name, pts in (("hand", h), ("midpoint", m), ("elbow", e)):
            assert not _hits(pts, boxes).any(), f"{name} in collision on segment {k}"
        forearm = h[:, None, :] + u * (e - h)[:, None, :]
        assert not _hits(forearm, boxes).any(), f"forearm in collision on segment {k}"


@pytest.mark.parametrize("seed", [0, 3, 7, 11, 19, 23, 42, 77])
def test_plans_are_collision_free_on_seeded_scenes(planner, seed):
    scene = tabletop_scene(seed)
    plan = planner.plan(scene)
    assert plan.success, plan.message
    arm = control_points()
    start = arm.positions(arm.home())
    assert np.allclose(plan.hand_m[0], start["hand"])
    assert np.allclose(plan.mp_m[0], start["mp"])
    assert np.allclose(plan.hand_m[-1], scene.goal.centre_m)
    assert plan.hand_m.shape == plan.mp_m.shape == plan.elbow_m.shape  # PAD-VIAPOINT
    _assert_collision_free(plan, scene)
    # the elbow follows from the forearm geometry (FIND-ELBOW)
    geo = planner.geometry
    d = np.linalg.norm(plan.elbow_m - plan.hand_m, axis=1)
    assert np.allclose(d, geo.ee_to_elbow_m)
    u_mp = (plan.mp_m - plan.hand_m) / np.linalg.norm(
        plan.mp_m - plan.hand_m, axis=1, keepdims=True
    )
    u_eb = (plan.elbow_m - plan.hand_m) / d[:, None]
    assert np.allclose(u_mp, u_eb)
    # Eq. 5.3 costs: at least the straight-line distance, and finite
    assert plan.cost_hand_m >= np.linalg.norm(scene.goal.centre_m - start["hand"]) - 1e-9
    assert 0.0 < plan.cost_elbow_m < 3.0


def test_elbow_check_rejects_a_forearm_through_an_obstacle(planner):
    geo = planner.geometry
    hand = np.array([[-0.3, 0.1, 0.2], [-0.3, 0.1, 0.05]])
    u = np.array([1.0, 0.0, 0.0])
    mp = hand + geo.ee_to_mp_m * u
    elbow = hand + geo.ee_to_elbow_m * u
    clear = planner._check_elbow(hand, mp, elbow, ())
    assert clear == (True, "")
    # a thin post between hand and elbow at the second via point: points are free, the line is not
    post = (-0.22, 0.09, 0.0, -0.21, 0.11, 0.1)
    ok, why = planner._check_elbow(hand, mp, elbow, (post,))
    assert not ok and "forearm" in why
    # an elbow via point inside a box
    ok, why = planner._check_elbow(hand, mp, elbow, ((-0.12, 0.05, 0.15, -0.05, 0.15, 0.25),))
    assert not ok and "elbow" in why


def test_goal_outside_workspace(any_planner):
    planner = any_planner
    scene = Scene((), Box((-1.5, 0.0, 0.0), (0.15, 0.15, 0.15), name="far"))
    plan = planner.plan(scene)
    assert plan.status is PlanStatus.GOAL_UNREACHABLE
    assert "workspace" in plan.message and len(plan.hand_m) == 0


def test_start_in_collision(any_planner):
    planner = any_planner
    hand = control_points().positions(control_points().home())["hand"]
    scene = tabletop_scene(0)
    on_hand = Box(hand, (0.05, 0.05, 0.05), name="on_hand")
    plan = planner.plan(Scene((*scene.obstacles[:1], on_hand), scene.goal))
    assert plan.status is PlanStatus.START_IN_COLLISION
    assert "on_hand" in plan.message


def test_overlapping_boxes_fail_with_names(any_planner):
    planner = any_planner
    scene = tabletop_scene(0)
    a = Box((-0.25, 0.3, -0.02), (0.06, 0.06, 0.16), name="a")
    b = Box((-0.23, 0.3, -0.02), (0.06, 0.06, 0.16), name="b")
    plan = planner.plan(Scene((scene.obstacles[0], a, b), scene.goal))
    assert plan.status is PlanStatus.INVALID_INPUT
    assert "'a'" in plan.message and "'b'" in plan.message
    on_target = Box(scene.goal.centre_m, (0.05, 0.05, 0.05), name="on_target")
    plan = planner.plan(Scene((scene.obstacles[0], on_target), scene.goal))
    assert plan.status is PlanStatus.INVALID_INPUT and "on_target" in plan.message


@pytest.mark.parametrize("q", [np.full(10, np.nan), np.zeros(7), np.array([np.inf] + [0.0] * 9)])
def test_nan_or_malformed_start_fails(any_planner, q):
    planner = any_planner
    plan = planner.plan(tabletop_scene(0), q)
    assert plan.status is PlanStatus.INVALID_INPUT and "q_start" in plan.message


def test_nan_start_point_fails(any_planner):
    planner = any_planner
    p = {"hand": (np.nan, 0, 0), "mp": (0, 0, 0), "elbow": (0, 0, 0)}
    plan = planner.plan_from_points(tabletop_scene(0), p)
    assert plan.status is PlanStatus.INVALID_INPUT


def test_degenerate_box_is_rejected_at_construction():
    with pytest.raises(SceneError, match="degenerate"):
        Box((0.0, 0.0, 0.0), (0.1, 0.1, 0.0), name="flat")


def _walled_goal() -> Scene:
    """A goal box walled in on all sides but the top, top closed too: no path exists."""
    scene = tabletop_scene(0)
    g = scene.goal
    lo, hi = g.lower_m, g.upper_m
    t = 0.02
    walls = (
        Box.from_bounds((lo[0] - t, lo[1] - t, lo[2]), (lo[0], hi[1] + t, hi[2] + t), "w0"),
        Box.from_bounds((hi[0], lo[1] - t, lo[2]), (hi[0] + t, hi[1] + t, hi[2] + t), "w1"),
        Box.from_bounds((lo[0], lo[1] - t, lo[2]), (hi[0], lo[1], hi[2] + t), "w2"),
        Box.from_bounds((lo[0], hi[1], lo[2]), (hi[0], hi[1] + t, hi[2] + t), "w3"),
        Box.from_bounds((lo[0], lo[1], hi[2]), (hi[0], hi[1], hi[2] + t), "lid"),
    )
    return Scene((scene.obstacles[0], *walls), g)


def test_the_iteration_budget_gives_a_clear_timeout():
    cfg = MultiPointConfig(modular_iterations=100, max_replans=2, real_arm=False)
    planner = MultiPointPlanner(estimate_workspace(), cfg)
    plan = planner.plan(_walled_goal())
    assert plan.status is PlanStatus.TIMEOUT, plan.message
    assert "after 2 replans" in plan.message and "100 iterations" in plan.message
    assert plan.replans == 2 and plan.modular_calls == 3 and not plan.wall_capped


def test_the_wall_time_cap_is_a_reported_safety_net():
    cfg = MultiPointConfig(modular_iterations=10**6, wall_cap_s=0.05, real_arm=False)
    plan = MultiPointPlanner(estimate_workspace(), cfg).plan(_walled_goal())
    assert plan.status is PlanStatus.TIMEOUT and plan.wall_capped
    assert "wall-time cap" in plan.message
    assert plan.plan_time_s < 2.0
    # it covers the goal-posture search of the real-arm mode too
    real = MultiPointPlanner(estimate_workspace(), MultiPointConfig(wall_cap_s=1e-3))
    plan = real.plan(tabletop_scene(217))
    assert plan.status is PlanStatus.TIMEOUT and plan.wall_capped
    assert "goal postures" in plan.message and plan.plan_time_s < 2.0


def test_a_goal_no_arm_posture_clears_is_unreachable_with_evidence(real_planner):
    # the hand fits at the goal (its point is clear of the walls), the arm's links do not
    plan = real_planner.plan(_walled_goal())
    assert plan.status is PlanStatus.GOAL_UNREACHABLE, plan.message
    cfg = real_planner.config
    # at the centre both clearances from both pools of samples, then random restarts; at
    # every raised goal clear of the lid both clearances from the nearest pool
    n = cfg.goal_ik_seeds
    half = 0.5 * tabletop_scene(0).goal.size_m[2]
    raised = sum(h < half - cfg.margin_m for h in cfg.goal_raise_m)
    assert raised == 2
    runs = 2 * (n + 4 * n) + 2 * n + raised * 2 * n
    assert f"({runs} IK runs" in plan.message and "clear of the obstacles" in plan.message
    assert plan.modular_calls == 0  # refused before any Cartesian search


def test_the_planner_holds_plans_to_the_real_arm_by_default(real_planner):
    assert MultiPointConfig().real_arm
    plan = real_planner.plan(tabletop_scene(3))
    assert plan.success and plan.q_rad.shape == (len(plan.hand_m), 10)
    assert 0.0 < plan.plan_cpu_s <= plan.plan_time_s + 0.01  # one thread: CPU <= wall


def test_config_is_validated():
    with pytest.raises(SceneError):
        MultiPointConfig(wall_cap_s=0.0)
    with pytest.raises(SceneError):
        MultiPointConfig(modular_iterations=0)
    with pytest.raises(SceneError):
        MultiPointConfig(max_replans=-1)
    with pytest.raises(SceneError):
        MultiPointConfig(mp_band=1.5)
    with pytest.raises(SceneError):
        MultiPointConfig(margin_m=float("nan"))
    with pytest.raises(SceneError):
        MultiPointConfig(goal_postures=0)
    with pytest.raises(SceneError):
        MultiPointConfig(approach_m=-0.1)


def test_a_goal_centre_no_posture_clears_is_reached_from_above(real_planner):
    # tabletop scene 217: a 0.18 m box 8 cm in front of the goal, in line with it; no arm
    # posture found puts the hand on the goal box's centre with every link clear (288 IK
    # runs, and 200 more restarts in the benchmark's evidence search): the hand's goal
    # rises 2 cm inside the goal box, and the plan passes the independent check
    from pps_bt.planning import trajectory_from_plan
    from pps_bt.planning.trajectory_check import check_trajectory

    scene = tabletop_scene(217)
    plan = real_planner.plan(scene)
    assert plan.success, plan.message
    assert plan.goal_raise_m == pytest.approx(0.02)
    target = np.asarray(scene.goal.centre_m) + (0.0, 0.0, 0.02)
    assert np.linalg.norm(plan.hand_m[-1] - target) <= real_planner.config.ik_tolerance_m
    check = check_trajectory(trajectory_from_plan(plan, arm=real_planner.model), scene)
    assert check.clear and not check.penetrates, check.first_hit
