"""The OMPL RRT* wrapper for one point among boxes (MODULAR-PLANNER)."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import PlanStatus, PointProblem, PointRRTStar, SceneError, seed_ompl

WALL = (-0.05, -0.6, -0.6, 0.05, 0.4, 0.6)  # a wall across the bounds but for y > 0.4


@pytest.fixture(scope="module")
def problem():
    seed_ompl(0)
    return PointProblem(np.full(3, -0.6), np.full(3, 0.6), (WALL,))


def _dense_free(points, boxes, step=1e-3):
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(2, int(np.linalg.norm(b - a) / step))
        for s in np.linspace(0.0, 1.0, n):
            p = a + s * (b - a)
            for box in boxes:
                if (
                    box[0] <= p[0] <= box[3]
                    and box[1] <= p[1] <= box[4]
                    and box[2] <= p[2] <= box[5]
                ):
                    return False
    return True


def test_finds_a_path_around_a_wall(problem):
    r = PointRRTStar().plan(problem, (-0.4, 0.0, 0.0), (0.4, 0.0, 0.0), 3000)
    assert r.success and r.used_sampling
    assert 0 < r.iterations <= 3000 and not r.wall_capped
    pts = r.path.points_m
    assert np.allclose(pts[0], (-0.4, 0.0, 0.0)) and np.allclose(pts[-1], (0.4, 0.0, 0.0))
    assert len(pts) >= 3  # a straight line would cross the wall
    assert _dense_free(pts, [WALL])
    assert np.max(pts[:, 1]) > 0.4  # through the gap
    assert r.path.cost_m == pytest.approx(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    assert r.path.cost_m < 2.0


def test_free_straight_line_is_returned_without_sampling(problem):
    r = PointRRTStar().plan(problem, (-0.4, 0.0, 0.0), (-0.2, 0.1, 0.0), 3000)
    assert r.success and not r.used_sampling
    assert len(r.path.points_m) == 2
    forced = PointRRTStar().plan(
        problem, (-0.4, 0.0, 0.0), (-0.2, 0.1, 0.0), 1000, straight_first=False
    )
    assert forced.success and forced.used_sampling
    assert forced.path.cost_m == pytest.approx(np.linalg.norm([0.2, 0.1, 0.0]), rel=0.05)


@pytest.mark.parametrize(
    ("start", "goal", "limit", "status"),
    [
        ((0.0, 0.0, 0.0), (0.4, 0.0, 0.0), 500, PlanStatus.START_IN_COLLISION),
        ((-0.4, 0.0, 0.0), (0.0, 0.1, 0.1), 500, PlanStatus.GOAL_UNREACHABLE),
        ((-0.4, 0.0, 0.0), (0.9, 0.0, 0.0), 500, PlanStatus.GOAL_UNREACHABLE),
        ((np.nan, 0.0, 0.0), (0.4, 0.0, 0.0), 500, PlanStatus.INVALID_INPUT),
        ((-0.4, 0.0), (0.4, 0.0, 0.0), 500, PlanStatus.INVALID_INPUT),
        ((-0.4, 0.0, 0.0), (0.4, 0.0, 0.0), 0, PlanStatus.INVALID_INPUT),
        ((-0.4, 0.0, 0.0), (0.4, 0.0, 0.0), 0.5, PlanStatus.INVALID_INPUT),
        ((-0.4, 0.0, 0.0), (0.4, 0.0, 0.0), float("nan"), PlanStatus.INVALID_INPUT),
    ],
)
def test_bad_input_gives_a_failed_result(problem, start, goal, limit, status):
    r = PointRRTStar().plan(problem, start, goal, limit)
    assert r.status is status and not r.success and r.path is None
    assert r.message


def test_enclosed_goal_times_out_without_hanging():
    cage = [
        (0.2, -0.2, -0.2, 0.25, 0.2, 0.2),
        (0.45, -0.2, -0.2, 0.5, 0.2, 0.2),
        (0.2, -0.25, -0.2, 0.5, -0.2, 0.2),
        (0.2, 0.2, -0.2, 0.5, 0.25, 0.2),
        (0.2, -0.25, -0.25, 0.5, 0.25, -0.2),
        (0.2, -0.25, 0.2, 0.5, 0.25, 0.25),
    ]
    p = PointProblem(np.full(3, -0.6), np.full(3, 0.6), tuple(cage))
    r = PointRRTStar().plan(p, (-0.4, 0.0, 0.0), (0.35, 0.0, 0.0), 300)
    assert r.status is PlanStatus.TIMEOUT and "300 iterations" in r.message
    assert r.iterations == 300 and not r.wall_capped
    # the safety net: a wall-time cap far below the budget's time ends the call, and says so
    capped = PointRRTStar(wall_cap_s=1e-3).plan(p, (-0.4, 0.0, 0.0), (0.35, 0.0, 0.0), 10**7)
    assert capped.status is PlanStatus.TIMEOUT and capped.wall_capped
    assert "wall-time cap" in capped.message and capped.iterations < 10**7


def test_same_seed_same_path_whatever_ran_before(problem):
    def plan(seed):
        return PointRRTStar().plan(problem, (-0.4, 0.0, 0.0), (0.4, 0.0, 0.0), 800,
                                   seed=seed).path.points_m

    a = plan(3)
    b = plan(4)  # other draws in between must not matter
    assert np.array_equal(plan(3), a)
    assert not np.array_equal(a, b)  # the seed is used


def test_signed_clearance(problem):
    assert problem.clearance(-0.25, 0.0, 0.0) == pytest.approx(0.2)
    assert problem.clearance(0.0, 0.0, 0.0) == pytest.approx(-0.05)
    assert problem.clearance(0.0, 0.5, 0.0) == pytest.approx(0.1)


def test_region_restricts_states_and_motions():
    def inside_ball(x, y, z):
        return x * x + y * y + z * z < 0.3**2

    p = PointProblem(np.full(3, -0.6), np.full(3, 0.6), (), inside_ball, region_step_m=0.005)
    assert p.valid(0.1, 0.0, 0.0) and not p.valid(0.4, 0.0, 0.0)
    # a chord between two points near the sphere leaves it only through its middle if concave;
    # a straight line out of the ball is rejected
    assert not p.motion_valid((0.0, 0.0, 0.0), (0.5, 0.0, 0.0))
    r = PointRRTStar().plan(p, (-0.2, 0.0, 0.0), (0.2, 0.0, 0.0), 2000)
    assert r.success and np.all(np.linalg.norm(r.path.points_m, axis=1) < 0.3)


def test_malformed_problem_raises():
    with pytest.raises(SceneError):
        PointProblem(np.zeros(3), np.zeros(3))
    with pytest.raises(SceneError):
        PointProblem(np.full(3, -1.0), np.full(3, 1.0), ((0.0, 0.0, 0.0, np.nan, 1.0, 1.0),))
    with pytest.raises(SceneError):
        PointRRTStar(range_m=-1.0)
    with pytest.raises(SceneError):
        PointRRTStar(wall_cap_s=0.0)
