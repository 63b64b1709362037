"""The step's QP: DAQP vs IPOPT, problem values, Jacobians vs finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from control_cases import HOME, random_arm_state
from control_oracles import repulsion

from pps_bt.control import (
    CONTROL_POINTS,
    ControllerConfig,
    ControllerConfigError,
    ControlProblem,
    ControlStatus,
    DaqpSolver,
    IpoptStepSolver,
    MinJerkFilter,
    PositionIntegrator,
    ReactiveController,
    StaticTarget,
    TargetSample,
    control_model,
    safe_stop_velocity,
)
from pps_bt.control.control_model import point_jacobian, point_position, point_sites
from pps_bt.pps import PPSPoint


@pytest.fixture(scope="module")
def ipopt() -> IpoptStepSolver:
    return IpoptStepSolver()


def random_points(c: ReactiveController, rng: np.random.Generator, k: int) -> list[PPSPoint]:
    pts = []
    for i in range(k):
        link, part, cp = (("r_hand", "hand", "hand") if i % 2 == 0
                          else ("r_forearm", "forearm", "mp"))
        n = rng.normal(size=3)
        pts.append(PPSPoint("right", part, link, c.point_position(cp) + rng.normal(0, 0.01, 3),
                            n / np.linalg.norm(n), float(rng.uniform(0.2, 1.0)), bool(i >= 2)))
    return pts


@pytest.mark.parametrize("torso", [False, True])
@pytest.mark.parametrize("k", [0, 2, 10])
def test_qp_agrees_with_ipopt(torso, k, ipopt):
    rng = np.random.default_rng(10 * k + torso)
    c = ReactiveController(ControllerConfig(with_torso=torso))
    c.reset(HOME)
    compared = 0
    for _ in range(4):
        q = random_arm_state(c, rng, 0.3)
        c.kinematics(q)
        target = c.hand_position() + rng.normal(0, 0.05, 3)
        problem = c.build(q, StaticTarget(target).sample(0.0), random_points(c, rng, k))
        a, b = DaqpSolver(c.dofs.size).solve(problem), ipopt.solve(problem)
        assert a.found == b.found
        if a.found:
            assert a.velocity is not None and b.velocity is not None
            assert np.abs(a.velocity - b.velocity).max() <= 1e-3
            compared += 1
    assert compared >= 2


def test_qp_agrees_with_ipopt_with_band_rows(ipopt):
    c = ReactiveController(ControllerConfig(with_torso=True))
    c.reset(HOME)
    el = c.point_position("elbow")
    sample = TargetSample(c.hand_position() + [0, 0.1, 0.05], None, {"elbow": el + 0.01},
                          {"elbow": 0.02})
    problem = c.build(HOME, sample)
    assert problem.G.shape == (14, 10)
    a, b = DaqpSolver(10).solve(problem), ipopt.solve(problem)
    assert a.found and b.found
    assert np.abs(a.velocity - b.velocity).max() <= 1e-3
    assert problem.violation(a.velocity) <= 1e-9 + 1e-6


def test_contradictory_rows_are_reported_not_raised(ipopt):
    p = ControlProblem(("a",), 0.02, np.eye(1), np.ones(1), 0.0, -np.ones(1), np.ones(1),
                       np.array([[1.0], [-1.0]]), np.array([-0.5, -0.5]))  # v <= -.5, v >= .5
    r = DaqpSolver(1).solve(p)
    assert not r.found and r.velocity is None and r.message
    assert not ipopt.solve(p).found
    crossed = ControlProblem(("a",), 0.02, np.eye(1), np.ones(1), 0.0, np.ones(1), -np.ones(1))
    assert "bounds cross on a" in DaqpSolver(1).solve(crossed).message


def test_problem_values_are_immutable_and_checked():
    W, b = np.arange(6.0).reshape(3, 2), np.ones(3)
    p = ControlProblem(("a", "b"), 0.02, W, b, 0.1, -np.ones(2), np.ones(2))
    np.testing.assert_allclose(p.P, 2 * (W.T @ W + 0.1 * np.eye(2)))
    np.testing.assert_allclose(p.q, -2 * W.T @ b)
    W[0, 0] = 99.0  # the problem holds its own copy
    assert p.W[0, 0] == 0.0 and not p.W.flags.writeable and not p.P.flags.writeable
    with pytest.raises(AttributeError, match="immutable"):
        p.dt = 0.01  # type: ignore[misc]
    assert p.objective(np.zeros(2)) == pytest.approx(3.0)
    with pytest.raises(ControllerConfigError, match="lower and upper"):
        ControlProblem(("a", "b"), 0.02, W, b, 0.1, -np.ones(3), np.ones(2))
    with pytest.raises(ControllerConfigError, match="G must be"):
        ControlProblem(("a", "b"), 0.02, W, b, 0.1, -np.ones(2), np.ones(2), np.ones((1, 3)),
                       np.ones(1))
    with pytest.raises(ControllerConfigError, match="buffer"):
        ControlProblem.from_buffer(("a", "b"), 0.02, np.zeros(5), 3)
    banded = p.with_rows(np.ones((1, 2)), np.zeros(1))
    assert banded.G.shape == (1, 2) and banded.without_coupled_rows().G.shape == (0, 2)
    np.testing.assert_array_equal(banded.P, p.P)
    with pytest.raises(ControllerConfigError, match="of 2 variables"):
        DaqpSolver(3).solve(p)


def test_controller_relaxes_bands_before_stopping():
    c = ReactiveController(ControllerConfig())
    c.reset(HOME)
    good = ControlProblem(c.joint_names, 0.02, np.eye(7), np.ones(7), 0.0, -np.ones(7),
                          np.ones(7), np.array([[1.0] + [0.0] * 6, [-1.0] + [0.0] * 6]),
                          np.array([-0.5, -0.5]))
    v, status, message = c.solve(good)
    assert status is ControlStatus.BANDS_RELAXED and "dropped" in message
    np.testing.assert_allclose(v, np.ones(7), atol=1e-6)


def fd_jacobian(model, data, qpos, fn, eps=1e-6):
    base = qpos.copy()
    cols = []
    for i in range(model.nv):
        plus, minus = base.copy(), base.copy()
        plus[i] += eps
        minus[i] -= eps
        data.qpos[:] = plus
        mujoco.mj_kinematics(model, data)
        a = fn()
        data.qpos[:] = minus
        mujoco.mj_kinematics(model, data)
        b = fn()
        cols.append((a - b) / (2 * eps))
    data.qpos[:] = base
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return np.column_stack(cols)


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("point", CONTROL_POINTS)
def test_control_point_jacobians_match_finite_differences(side, point):
    model = control_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        sites = point_sites(model, side, point)
        J = point_jacobian(model, data, sites)
        J_fd = fd_jacobian(model, data, q, lambda s=sites: point_position(data, s))
        np.testing.assert_allclose(J, J_fd, atol=1e-6)


@pytest.mark.parametrize("rule", ["published", "normalised"])
def test_pps_point_jacobian_matches_finite_differences(rule):
    c = ReactiveController(ControllerConfig(with_torso=True, avoidance_rule=rule))
    c.reset(HOME)
    model, data = c.model, c.configuration.data
    body = model.body("r_forearm").id
    p_link = np.array([-0.05, 0.02, 0.01])
    R, x = data.xmat[body].reshape(3, 3).copy(), data.xpos[body].copy()
    p_root = x + R @ p_link
    n = np.array([0.0, 0.0, 1.0])
    point = PPSPoint("right", "forearm", "r_forearm", p_root, n, 0.5, False)
    s = repulsion(c.pps_limit, data, point)
    J_fd = fd_jacobian(model, data, data.qpos.copy(),
                       lambda: data.xpos[body] + data.xmat[body].reshape(3, 3) @ p_link)
    lever = J_fd[:, c.dofs].T @ n
    if rule == "published":  # s = -J^T n V_C K a, V_C = 50 deg/s
        expected = -lever * np.deg2rad(50.0) * 0.5 * 0.5
    else:  # s = -J^T n V_C K (a - 0.2) / 0.8 / |J^T n|^2, V_C = 3 m/s
        expected = -lever * 3.0 * 0.5 * (0.5 - 0.2) / 0.8 / max(lever @ lever, 0.05 ** 2)
    np.testing.assert_allclose(s, expected, atol=1e-7)


def test_control_points_match_the_planners_definitions():
    from pps_bt.planning.control_points import ControlPoints

    cp = ControlPoints("right", with_torso=True)
    model = control_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = cp.clip(rng.uniform(-1.0, 1.0, cp.dof))
        data.qpos[:] = 0.0
        for name, v in zip(cp.joint_names, q, strict=True):
            data.qpos[model.joint(name).qposadr[0]] = v
        mujoco.mj_kinematics(model, data)
        ref = cp.positions(q)
        for point in CONTROL_POINTS:
            p = point_position(data, point_sites(model, "right", point))
            np.testing.assert_allclose(p, ref[point], atol=1e-9)


def test_min_jerk_filter_reaches_the_command_smoothly_and_clamps_without_windup():
    f = MinJerkFilter(2, 0.02, 0.1)
    out = np.array([f.step(np.array([1.0, -0.5])) for _ in range(60)])
    np.testing.assert_allclose(out[-1], [1.0, -0.5], atol=1e-4)
    assert out[0, 0] < 0.1  # starts gently: no velocity step
    assert out[:, 0].max() < 1.03  # overshoot ~1.6 %
    # second difference of the velocity (the position's jerk), from rest: a raw step
    # gives 1 / dt² = 2500 rad/s³; the filter stays near the min-jerk peak 5.8 / T² = 577
    v = np.concatenate([[0.0, 0.0], out[:, 0]])
    assert np.abs(np.diff(v, n=2)).max() / 0.02**2 < 600.0
    f.reset()
    f.step(np.array([1.0, 1.0]))
    for _ in range(10):
        f.step(np.array([1.0, 1.0]))
    v = f.clamp(np.array([-0.1, -1.0]), np.array([0.1, 1.0]))
    assert v[0] == pytest.approx(0.1)
    nxt = f.step(np.array([0.0, 1.0]))
    assert nxt[0] < 0.1  # restarted from the bound, not from the wound-up state
    with pytest.raises(Exception, match="periods"):
        MinJerkFilter(1, 0.02, 0.03)


def test_integrator_clips_to_the_range_and_resyncs_after_a_block():
    integ = PositionIntegrator(np.array([-1.0]), np.array([1.0]), 0.02, max_lag=0.1)
    integ.reset(np.array([0.99]))
    assert integ.step(np.array([5.0]), np.array([0.99]))[0] == pytest.approx(1.0)
    integ.reset(np.array([0.0]))
    for _ in range(10):
        ref = integ.step(np.array([1.0]), np.array([0.0]))  # arm blocked at 0
    assert ref[0] <= 0.1 + 0.02 + 1e-12


def test_safe_stop_decelerates_inside_the_bounds_and_never_returns_nan():
    v = safe_stop_velocity(np.array([0.4, -0.4, np.nan]), -np.ones(3), np.ones(3),
                           -np.ones(3), np.ones(3), np.full(3, 0.5), deceleration=5.0, dt=0.02)
    np.testing.assert_allclose(v, [0.3, -0.3, 0.0])
    # crossed bounds: the joint range decides
    v = safe_stop_velocity(np.array([0.2]), np.array([0.3]), np.array([-0.3]),
                           np.array([-0.5]), np.array([0.0]), np.array([0.4]), 5.0, 0.02)
    assert v[0] <= 0.0 and np.isfinite(v).all()
