"""The compiled control step pinned to the mink path it replaces.

* :class:`FastProblemBuilder` vs :func:`build_problem` (mink's tasks and limits) and the
  controller's mink assembly (``fast_step=False``): the same W, b, rho, box, P, q to 1e-10.
* Its SE(3) log / right Jacobian port vs mink's, including the small-angle branches.
* :class:`BoxQPSolver` vs :func:`solve_qp`: the same answer bit for bit.
* Whole control steps (filter, integrator, bands fallback) of a fast and a mink controller.
* :meth:`PeripersonalSpace.evaluate_frames` vs :meth:`PeripersonalSpace.evaluate`.
* :meth:`PPSLimit.set_points_fast` vs :meth:`PPSLimit.set_points`.

All on seeded random states.
"""

from __future__ import annotations

import mink
import numpy as np
import pytest
from control_cases import HOME, random_arm_state, random_points

from pps_bt.control import (
    ControllerConfig,
    ReactiveController,
    StaticTarget,
    TargetError,
    TargetSample,
    UnreachableTargetError,
    build_problem,
    solve_qp,
)
from pps_bt.control.fast_step import _se3_jlog, _se3_log
from pps_bt.control.pps_limit import PPSLimit
from pps_bt.control.problem import BoxQPSolver, ControlProblem
from pps_bt.pps import LinkPoseError, PeripersonalSpace, PPSValueError, Stimulus

ARRAYS = ("W", "b", "lower", "upper", "P", "q", "G", "h")


@pytest.fixture(scope="module", params=[False, True], ids=["7dof", "10dof"])
def pair(request) -> tuple[ReactiveController, ReactiveController]:
    """A fast and a mink controller on the same arm."""
    fast = ReactiveController(ControllerConfig(with_torso=request.param))
    ref = ReactiveController(ControllerConfig(with_torso=request.param, fast_step=False))
    fast.reset(HOME)
    ref.reset(HOME)
    assert fast._fast is not None and ref._fast is None
    return fast, ref


def random_rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K



def random_target(c: ReactiveController, rng: np.random.Generator, trial: int) -> TargetSample:
    """Near the hand; no orientation every third trial, else the hand's turned a little."""
    goal = c.hand_position() + rng.normal(0, 0.03, 3)
    R_hand = c.configuration.data.site_xmat[c._hand_sites[0]].reshape(3, 3)
    R = None if trial % 3 == 0 else random_rotation(rng, rng.uniform(0, 0.5)) @ R_hand
    return StaticTarget(goal, R).sample(0.0)


def assert_same_problem(a: ControlProblem, b: ControlProblem, atol: float = 1e-10) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=name)
    assert a.rho == pytest.approx(b.rho, rel=1e-12)
    assert a.joint_names == b.joint_names and a.dt == b.dt


def test_fast_problem_equals_mink_and_the_generic_build(pair):
    fast, ref = pair
    rng = np.random.default_rng(21)
    built = 0
    for trial in range(120):
        q = random_arm_state(fast, rng, 0.4)
        fast.configuration.update(fast._full_q(q))
        target = random_target(fast, rng, trial)
        points = random_points(fast, rng, int(rng.integers(0, 8)))
        try:
            p_fast, b_fast = fast.build(q, target, points)
        except UnreachableTargetError:
            with pytest.raises(UnreachableTargetError):
                ref.build(q, target, points)
            continue
        p_ref, b_ref = ref.build(q, target, points)
        assert_same_problem(p_fast, p_ref)
        np.testing.assert_array_equal(b_fast.lower, b_ref.lower)
        np.testing.assert_array_equal(b_fast.upper, b_ref.upper)
        generic = build_problem(
            fast.configuration, [fast.hand_task, fast.posture_task],
            [fast.position_limit, fast.velocity_limit, fast.pps_limit, fast.band_limit],
            fast.dofs, fast.joint_names, fast.config.dt, fast.config.damping)
        assert_same_problem(p_fast, generic)
        # the validating constructor derives the same objective
        derived = ControlProblem(p_fast.joint_names, p_fast.dt, p_fast.W, p_fast.b,
                                 p_fast.rho, p_fast.lower, p_fast.upper, p_fast.G, p_fast.h)
        np.testing.assert_allclose(p_fast.P, derived.P, rtol=0, atol=1e-15)
        np.testing.assert_allclose(p_fast.q, derived.q, rtol=0, atol=1e-15)
        assert not p_fast.W.flags.writeable and not p_fast.P.flags.writeable
        built += 1
    assert built > 80


def test_fast_build_follows_a_new_posture_and_the_integrator_reference(pair):
    fast, ref = pair
    rng = np.random.default_rng(22)
    posture = random_arm_state(fast, rng, 0.3)
    try:
        for c in (fast, ref):
            c.reset(HOME, posture)
            c.step(HOME, StaticTarget(c.hand_position() + 0.01).sample(0.0))  # sets a reference
        for _ in range(10):
            q = random_arm_state(fast, rng, 0.05)  # within the tracking lag: reference used
            target = StaticTarget(fast.hand_position() + rng.normal(0, 0.01, 3)).sample(0.0)
            assert_same_problem(fast.build(q, target)[0], ref.build(q, target)[0])
            np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-12)
    finally:
        for c in (fast, ref):
            c.reset(HOME)


def test_band_targets_take_the_mink_path(pair):
    fast, ref = pair
    rng = np.random.default_rng(23)
    q = random_arm_state(fast, rng, 0.3)
    fast.configuration.update(fast._full_q(q))
    sample = StaticTarget(fast.hand_position() + 0.02).sample(0.0)
    banded = TargetSample(sample.p_root_hand, None, {"elbow": fast.point_position("elbow")},
                          {"elbow": 0.01})
    p_fast, _ = fast.build(q, banded)
    p_ref, _ = ref.build(q, banded)
    assert p_fast.G.shape[0] > 0
    assert_same_problem(p_fast, p_ref, atol=0.0)
    # and back to the compiled path once the bands are gone
    assert_same_problem(fast.build(q, sample)[0], ref.build(q, sample)[0])
    assert not fast.band_limit.bands


def test_fast_build_raises_as_the_mink_path(pair):
    fast, _ = pair
    far = StaticTarget(fast.hand_position() + np.array([2.0, 0.0, 0.0])).sample(0.0)
    with pytest.raises(UnreachableTargetError, match="beyond the arm's reach"):
        fast.build(HOME, far)
    near = StaticTarget(fast.hand_position()).sample(0.0)
    missing = {k: v for k, v in HOME.items() if k != fast.joint_names[2]}
    with pytest.raises(TargetError, match=fast.joint_names[2]):
        fast.build(missing, near)
    bad = dict(HOME, **{fast.joint_names[1]: float("nan")})
    with pytest.raises(TargetError, match="not finite"):
        fast.build(bad, near)
    fast.reset(HOME)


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


def test_box_solver_equals_solve_qp_bit_for_bit(pair):
    fast, _ = pair
    rng = np.random.default_rng(25)
    solver = BoxQPSolver(len(fast.dofs))
    solved = crossed = 0
    for trial in range(60):
        q = random_arm_state(fast, rng, 0.4)
        fast.configuration.update(fast._full_q(q))
        try:
            problem, _ = fast.build(q, random_target(fast, rng, trial),
                                    random_points(fast, rng, int(rng.integers(0, 8))))
        except UnreachableTargetError:
            continue
        if trial % 7 == 0:  # crossed bounds: both must refuse with the same message
            lower = problem.lower.copy()
            lower[0] = problem.upper[0] + 0.1
            problem = ControlProblem(problem.joint_names, problem.dt, problem.W, problem.b,
                                     problem.rho, lower, problem.upper, problem.G, problem.h)
        a, b = solver.solve(problem), solve_qp(problem, "daqp")
        assert (a.found, a.message) == (b.found, b.message)
        if a.found:
            assert a.velocity is not None and b.velocity is not None
            np.testing.assert_array_equal(a.velocity, b.velocity)
            solved += 1
        else:
            crossed += 1
    assert solved > 40 and crossed > 5
    with pytest.raises(ValueError, match="solve_qp"):
        BoxQPSolver(3).solve(problem)


def test_fast_and_mink_controllers_command_the_same_steps(pair, pps):
    """Closed loop on the model: same commands to 1e-9 over a second of control with PPS
    points, a target that turns the hand, and a period with a band in the middle."""
    fast, ref = pair
    rng = np.random.default_rng(26)
    for c in (fast, ref):
        c.reset(HOME)
    q = dict(HOME)
    goal = fast.hand_position() + np.array([0.03, -0.02, 0.04])
    R = random_rotation(rng, 0.3) @ fast.configuration.data.site_xmat[
        fast._hand_sites[0]].reshape(3, 3)
    rows = np.array([fast.model.body(n).id for n in pps.layout.links], dtype=np.int64)
    try:
        for k in range(50):
            data = fast.kinematics(q)
            stim = [Stimulus("hand", fast.hand_position() + [0.0, 0.0, 0.08], 0.04, 0.0, False)]
            _, points = pps.evaluate_frames(data.xpos, data.xmat, rows, stim)
            sample = StaticTarget(goal, R if k % 2 else None).sample(0.0)
            if k == 25:
                sample = TargetSample(sample.p_root_hand, None,
                                      {"elbow": fast.point_position("elbow")}, {"elbow": 0.02})
            a = fast.step(q, sample, points)
            b = ref.step(q, sample, points)
            for name in ("q_ref", "qdot", "qdot_solution", "lower", "upper"):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                           atol=1e-9, err_msg=f"step {k}: {name}")
            assert (a.status, a.active_points) == (b.status, b.active_points)
            assert a.hand_error_m == pytest.approx(b.hand_error_m, abs=1e-12)
            q.update(a.position_targets())
        assert a.active_points > 0  # the stimulus shaped the bounds
    finally:
        for c in (fast, ref):
            c.reset(HOME)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_evaluate_frames_equals_evaluate(pair, backend):
    fast, _ = pair
    pps = PeripersonalSpace(backend=backend)
    rng = np.random.default_rng(27)
    rows = np.array([fast.model.body(n).id for n in pps.layout.links], dtype=np.int64)
    rows.setflags(write=False)
    found = 0
    for _ in range(40):
        data = fast.kinematics(random_arm_state(fast, rng, 0.4))
        hand, mp = fast.hand_position(), fast.point_position("mp")
        stimuli = [Stimulus("hand", hand + rng.normal(0, 0.05, 3), 0.035, 0.0, False),
                   Stimulus("head", mp + rng.normal(0, 0.08, 3), 0.1, 1.0, False)]
        ref = pps.evaluate(fast.link_poses(), stimuli)
        skin, points = pps.evaluate_frames(data.xpos, data.xmat, rows, stimuli)
        np.testing.assert_allclose(skin.features, ref.skin.features, rtol=0, atol=1e-12)
        assert len(points) == len(ref.points)
        for p, r in zip(points, ref.points, strict=True):
            assert (p.side, p.part, p.link, p.tactile) == (r.side, r.part, r.link, r.tactile)
            np.testing.assert_allclose(p.p_root, r.p_root, rtol=0, atol=1e-12)
            np.testing.assert_allclose(p.n_root, r.n_root, rtol=0, atol=1e-12)
            assert p.activation == pytest.approx(r.activation, abs=1e-12)
        found += len(points)
    assert found > 20
    with pytest.raises(PPSValueError, match="one row per skin link"):
        pps.evaluate_frames(data.xpos, data.xmat, rows[:-1].copy(), stimuli)
    xpos = data.xpos.copy()
    xpos[rows[1], 0] = np.nan
    with pytest.raises(LinkPoseError, match=pps.layout.links[1]):
        pps.evaluate_frames(xpos, data.xmat, rows, stimuli)


@pytest.mark.skipif(not hasattr(PPSLimit, "set_points_fast"),
                    reason="PPSLimit has no set_points_fast")
@pytest.mark.parametrize("rule", ["published", "normalised"])
def test_set_points_fast_leaves_the_limit_as_set_points(rule):
    c = ReactiveController(ControllerConfig(avoidance_rule=rule))
    c.reset(HOME)
    lim = c.pps_limit
    rng = np.random.default_rng(28)
    shaped = 0
    for _ in range(60):
        c.configuration.update(c._full_q(random_arm_state(c, rng, 0.4)))
        pts = random_points(c, rng, int(rng.integers(0, 10)))
        lim.set_points(pts)
        expected = (lim.points, lim._packed, lim._active, lim.bounds(c.configuration.data))
        lim.set_points_fast(pts)
        assert lim.last_bounds is lim._nominal
        assert lim.points == expected[0]
        if not lim.points:
            continue
        np.testing.assert_array_equal(lim._packed, expected[1])
        np.testing.assert_array_equal(lim._active, expected[2])
        b = lim.bounds(c.configuration.data)
        np.testing.assert_array_equal(b.lower, expected[3].lower)
        np.testing.assert_array_equal(b.upper, expected[3].upper)
        shaped += 1
    assert shaped > 40
    good = random_points(c, rng, 1)[0]
    for bad, error in ((dict(activation=float("nan")), "NaN"),
                       (dict(activation=1.5), "not in"),
                       (dict(link="r_upper_leg_nope"), "r_upper_leg_nope"),
                       (dict(p_root=np.array([np.inf, 0.0, 0.0])), "not finite")):
        point = type("P", (), {**{k: getattr(good, k) for k in
                                  ("link", "p_root", "n_root", "activation", "tactile")},
                               **bad})()
        for method in (lim.set_points, lim.set_points_fast):
            with pytest.raises(Exception, match=error) as info:
                method([good, point])
            assert type(info.value).__name__ in ("ControllerConfigError", "UnknownFrameError")
