"""The compiled control step pinned to the plain references it replaced (control_oracles).

* :meth:`ReactiveController.build` vs mink's own tasks and limits (``FrameTask``,
  ``PostureTask``, ``ConfigurationLimit``, ``VelocityLimit``, and the ``PPSLimit`` /
  ``ToleranceBandLimit`` through mink's ``compute_qp_inequalities`` contract): the same W,
  b, rho, box, P, q, G, h on seeded random states, with and without orientation, bands,
  posture and the integrator's reference.
* The SE(3) log and its right Jacobian in the kernel vs mink's, small-angle branches too.
* :class:`DaqpSolver` vs qpsolvers' DAQP on the same problems.
* Packed points (``PPSPoints`` from the PPS, or ``PointRows``) vs the same points as objects.
"""

from __future__ import annotations

import mink
import numpy as np
import pytest
from control_cases import HOME, random_arm_state, random_points
from control_oracles import mink_problem, qpsolvers_solve, reference_bounds

from pps_bt.control import (
    ControllerConfig,
    ControllerConfigError,
    ControlProblem,
    DaqpSolver,
    ReactiveController,
    StaticTarget,
    TargetSample,
    UnknownFrameError,
    UnreachableTargetError,
)
from pps_bt.kernels.control import _se3_jlog, _se3_log
from pps_bt.kernels.point_rows import POINT_ROW, PointRows
from pps_bt.pps import Stimulus

ARRAYS = ("W", "b", "lower", "upper", "P", "q", "G", "h")


@pytest.fixture(scope="module", params=[False, True], ids=["7dof", "10dof"])
def ctrl(request) -> ReactiveController:
    c = ReactiveController(ControllerConfig(with_torso=request.param))
    c.reset(HOME)
    return c


def random_rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def random_target(c: ReactiveController, rng: np.random.Generator, trial: int) -> TargetSample:
    """Near the hand; no orientation every third trial, else the hand's turned a little."""
    goal = c.hand_position() + rng.normal(0, 0.03, 3)
    turn = random_rotation(rng, rng.uniform(0, 0.5))
    R = None if trial % 3 == 0 else turn @ c.hand_pose()[:3, :3]
    return StaticTarget(goal, R).sample(0.0)


def assert_same_problem(a: ControlProblem, b: ControlProblem, atol: float = 1e-10) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=name)
    assert a.rho == pytest.approx(b.rho, rel=1e-12)
    assert a.joint_names == b.joint_names and a.dt == b.dt


def test_build_equals_mink_tasks_and_limits(ctrl):
    rng = np.random.default_rng(21)
    built = banded = 0
    for trial in range(120):
        q = random_arm_state(ctrl, rng, 0.4)
        ctrl.kinematics(q)
        target = random_target(ctrl, rng, trial)
        if trial % 5 == 0:
            target = TargetSample(target.p_root_hand, target.R_root_hand,
                                  {"elbow": ctrl.point_position("elbow") + rng.normal(0, 0.01, 3)},
                                  {"elbow": 0.02})
        points = random_points(ctrl, rng, int(rng.integers(0, 8)))
        try:
            problem = ctrl.build(q, target, points)
        except UnreachableTargetError:
            continue
        assert_same_problem(problem, mink_problem(ctrl, target, HOME))
        assert not problem.W.flags.writeable and not problem.P.flags.writeable
        built += 1
        banded += problem.G.shape[0] > 0
    assert built > 80 and banded > 10


def test_build_follows_a_new_posture_and_the_integrator_reference(ctrl):
    rng = np.random.default_rng(22)
    posture = random_arm_state(ctrl, rng, 0.3)
    try:
        ctrl.reset(HOME, posture)
        ctrl.step(HOME, StaticTarget(ctrl.hand_position() + 0.01).sample(0.0))  # a reference
        for _ in range(10):
            q = random_arm_state(ctrl, rng, 0.05)  # within the tracking lag: reference used
            target = StaticTarget(ctrl.hand_position() + rng.normal(0, 0.01, 3)).sample(0.0)
            problem = ctrl.build(q, target)
            reference = ctrl.integrator.reference
            assert reference is not None
            np.testing.assert_array_equal(ctrl.q, reference)
            assert_same_problem(problem, mink_problem(ctrl, target, posture))
    finally:
        ctrl.reset(HOME)


def test_pps_bounds_equal_the_reference_rule(ctrl):
    rng = np.random.default_rng(23)
    lim, moved = ctrl.pps_limit, 0
    for _ in range(60):
        ctrl.kinematics(random_arm_state(ctrl, rng, 0.4))
        lim.set_points(random_points(ctrl, rng, int(rng.integers(1, 8))))
        fast = lim.bounds(ctrl.configuration.data)
        ref = reference_bounds(lim, ctrl.configuration.data, ctrl.config.position_limit_gain,
                               ctrl.config.dt)
        np.testing.assert_allclose(fast.lower, ref.lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.upper, ref.upper, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(fast.active, ref.active)
        moved += int((ref.upper < lim.v_upper - 1e-9).any())
    assert moved > 30


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-6, 0.3, 2.0, 3.1])
def test_se3_port_equals_mink(angle):
    rng = np.random.default_rng(24)
    for _ in range(10):
        R = random_rotation(rng, angle)
        T = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), rng.normal(0, 0.1, 3))
        log = np.empty(6)
        _se3_log(T.wxyz_xyz, log)
        jlog = np.empty((6, 6))
        _se3_jlog(T.wxyz_xyz, jlog)
        np.testing.assert_allclose(log, T.log(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(jlog, T.jlog(), rtol=0, atol=1e-10)


def test_daqp_solver_equals_qpsolvers(ctrl):
    rng = np.random.default_rng(25)
    solver = DaqpSolver(len(ctrl.dofs))
    solved = refused = 0
    for trial in range(60):
        q = random_arm_state(ctrl, rng, 0.4)
        ctrl.kinematics(q)
        target = random_target(ctrl, rng, trial)
        if trial % 4 == 0:
            target = TargetSample(target.p_root_hand, None,
                                  {"mp": ctrl.point_position("mp")}, {"mp": 0.01})
        try:
            problem = ctrl.build(q, target, random_points(ctrl, rng, int(rng.integers(0, 8))))
        except UnreachableTargetError:
            continue
        if trial % 7 == 0:  # crossed bounds: refused with the joint named
            lower = problem.lower.copy()
            lower[0] = problem.upper[0] + 0.1
            problem = ControlProblem(problem.joint_names, problem.dt, problem.W, problem.b,
                                     problem.rho, lower, problem.upper, problem.G, problem.h)
            result = solver.solve(problem)
            assert not result.found and ctrl.joint_names[0] in result.message
            refused += 1
            continue
        result, expected = solver.solve(problem), qpsolvers_solve(problem)
        assert result.found and expected is not None
        assert result.velocity is not None
        np.testing.assert_allclose(result.velocity, expected, rtol=0, atol=1e-9)
        assert problem.violation(result.velocity) <= 1e-6
        solved += 1
    assert solved > 35 and refused > 5


def test_packed_points_shape_the_same_bounds_as_objects(ctrl, pps):
    rng = np.random.default_rng(26)
    lim = ctrl.pps_limit
    links = np.array([ctrl.model.body(n).id for n in pps.layout.links], dtype=np.int64)
    shaped = 0
    for _ in range(30):
        data = ctrl.kinematics(random_arm_state(ctrl, rng, 0.4))
        hand, mp = ctrl.hand_position(), ctrl.point_position("mp")
        stimuli = [Stimulus("hand", hand + rng.normal(0, 0.04, 3), 0.035, 0.0, False),
                   Stimulus("head", mp + rng.normal(0, 0.06, 3), 0.1, 1.0, False)]
        names = rng.choice(pps.layout.names, size=4, replace=False)
        _, packed = pps.evaluate_frames_points(data.xpos, data.xmat, links, stimuli,
                                               {n: 0.6 for n in names}, "right")
        lim.set_points(packed)
        from_rows = lim.bounds(data)
        assert lim.points == tuple(packed)
        lim.set_points(list(packed))  # the same points as PPSPoint objects
        from_objects = lim.bounds(data)
        np.testing.assert_array_equal(from_rows.lower, from_objects.lower)
        np.testing.assert_array_equal(from_rows.upper, from_objects.upper)
        # and as plain rows, with one point switched off (a = 0 does not count)
        rows = packed.point_rows.rows.copy()
        if len(rows):
            rows[0, POINT_ROW.activation] = 0.0
            lim.set_points(PointRows(rows, packed.point_rows.links))
            assert lim.n_points == len(rows) - 1
            assert [p.link for p in lim.points] == [p.link for p in packed[1:]]
            shaped += 1
    assert shaped > 15


def test_bad_points_are_refused_and_the_previous_ones_kept(ctrl):
    rng = np.random.default_rng(27)
    lim = ctrl.pps_limit
    ctrl.kinematics(HOME)
    good = random_points(ctrl, rng, 2)
    for p in good:
        object.__setattr__(p, "activation", 0.9)
    lim.set_points(good)
    before = lim.bounds(ctrl.configuration.data)
    cases = ((dict(activation=float("nan")), ControllerConfigError, "NaN"),
             (dict(activation=1.5), ControllerConfigError, "not in"),
             (dict(link="r_upper_leg_nope"), UnknownFrameError, "r_upper_leg_nope"),
             (dict(p_root=np.array([np.inf, 0.0, 0.0])), ControllerConfigError, "not finite"),
             (dict(n_root=np.zeros(2)), ControllerConfigError, "vectors"))
    for bad, error, match in cases:
        point = type("P", (), {**{k: getattr(good[0], k) for k in
                                  ("link", "p_root", "n_root", "activation", "tactile")},
                               **bad})()
        with pytest.raises(error, match=match):
            lim.set_points([good[1], point])
        assert lim.points == tuple(good)
        after = lim.bounds(ctrl.configuration.data)
        np.testing.assert_array_equal(after.upper, before.upper)
    rows = np.zeros((1, POINT_ROW.width))
    rows[0, POINT_ROW.activation] = 0.5
    rows[0, POINT_ROW.link] = 3.0
    with pytest.raises(ControllerConfigError, match="outside the 1 links"):
        lim.set_points(PointRows(rows, ("r_hand",)))
    with pytest.raises(ValueError, match=r"\(k, 9\)"):
        PointRows(np.zeros((2, 4)), ("r_hand",))
