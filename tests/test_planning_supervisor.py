"""The supervisor: via points to timed Cartesian references for the multiple-target mode."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.planning import (
    CartesianTrajectory,
    MultiPointConfig,
    MultiPointPlan,
    MultiPointPlanner,
    PlanningError,
    PlanStatus,
    SceneError,
    estimate_workspace,
    tabletop_scene,
    trajectory_from_plan,
)


@pytest.fixture(scope="module")
def plan():
    # a Cartesian plan of points (no joint via points): its references are straight lines
    points = MultiPointConfig(real_arm=False)
    p = MultiPointPlanner(estimate_workspace(), points).plan(tabletop_scene(3))
    assert p.success
    return p


def test_trajectory_passes_through_via_points_at_rest(plan):
    traj = trajectory_from_plan(plan, peak_speed_m_s=0.1, min_segment_s=0.3, start_s=2.0)
    assert traj.point_names == ("hand", "mp", "elbow")
    assert traj.start_s == 2.0
    for k, t in enumerate(traj.times_s):
        ref = traj.sample(float(t))
        vel = traj.sample_velocity(float(t))
        for name in traj.point_names:
            assert ref[name].shape == (3,)
            assert np.allclose(ref[name], plan.via_points[name][k])
            assert np.allclose(vel[name], 0.0)
    before, after = traj.sample(0.0), traj.sample(traj.end_s + 5.0)
    assert np.allclose(before["hand"], plan.hand_m[0])
    assert np.allclose(after["elbow"], plan.elbow_m[-1])


def test_speed_limit_and_consistency_with_finite_differences(plan):
    limit = 0.12
    traj = trajectory_from_plan(plan, peak_speed_m_s=limit)
    ts = np.linspace(traj.start_s, traj.end_s, 3000)
    dt = 1e-5
    peak = 0.0
    for t in ts[1:-1]:
        v = traj.sample_velocity(float(t))
        a, b = traj.sample(float(t - dt)), traj.sample(float(t + dt))
        for name in traj.point_names:
            assert np.allclose(v[name], (b[name] - a[name]) / (2 * dt), atol=1e-4)
            peak = max(peak, float(np.linalg.norm(v[name])))
    assert peak <= limit * 1.001
    assert peak > 0.5 * limit


def test_all_points_share_progress_on_a_segment(plan):
    traj = trajectory_from_plan(plan)
    t0, t1 = traj.times_s[0], traj.times_s[1]
    ref = traj.sample(float(0.3 * t0 + 0.7 * t1))
    fr = [
        np.linalg.norm(ref[n] - plan.via_points[n][0])
        / np.linalg.norm(plan.via_points[n][1] - plan.via_points[n][0])
        for n in traj.point_names
    ]
    assert np.allclose(fr, fr[0])


def test_failed_plan_and_bad_timing_raise(plan):
    with pytest.raises(PlanningError, match="failed plan"):
        trajectory_from_plan(MultiPointPlan(PlanStatus.TIMEOUT, "no time"))
    with pytest.raises(SceneError):
        trajectory_from_plan(plan, peak_speed_m_s=0.0)
    with pytest.raises(SceneError):
        CartesianTrajectory(np.array([0.0, 0.0]), {"hand": np.zeros((2, 3))})
    with pytest.raises(SceneError):
        CartesianTrajectory(np.array([0.0, 1.0]), {"hand": np.zeros((3, 3))})
