"""The control step's fast paths pinned to the plain formulations they replace.

* PPS bounds: the compiled hinge-joint kernel of ``PPSLimit.bounds`` vs
  ``PPSLimit.reference_bounds`` (one ``mj_jac`` per point, the rule point by point).
* The QP solve: DAQP called directly vs ``qpsolvers.solve_qp(..., solver="daqp")``.
* The link poses the controller hands to PPS vs MuJoCo's body frames.
* Tactile super-contacts on the posed skin of the visual evaluation vs posing again.

All on seeded random states and points; equal to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from control_cases import HOME, random_arm_state, random_points

from pps_bt.control import ControllerConfig, ReactiveController, StaticTarget, solve_qp
from pps_bt.control.pps_limit import ZERO_REPULSION
from pps_bt.pps import PeripersonalSpace, PPSPoint, Stimulus


@pytest.fixture(scope="module", params=[False, True], ids=["7dof", "10dof"])
def ctrl(request) -> ReactiveController:
    c = ReactiveController(ControllerConfig(with_torso=request.param))
    c.reset(HOME)
    return c



def real_points(c: ReactiveController, pps: PeripersonalSpace, rng: np.random.Generator
                ) -> list[PPSPoint]:
    """Visual points from two stimuli near the hand and forearm plus tactile ones."""
    hand, mp = c.hand_position(), c.point_position("mp")
    stimuli = [Stimulus("hand", hand + rng.normal(0, 0.05, 3), 0.035, 0.0, False),
               Stimulus("head", mp + [0.0, 0.0, 0.14] + rng.normal(0, 0.03, 3), 0.1, 1.0, False)]
    state = pps.evaluate(c.link_poses(), stimuli)
    names = [n for n in pps.layout.names if n.startswith("r_")]
    pressed = rng.choice(names, size=int(rng.integers(1, 12)), replace=False)
    touch = pps.tactile_points_skin(state.skin, {n: float(rng.uniform(0.05, 1.0))
                                                 for n in pressed})
    return [p for p in state.points + touch if p.side == "right"]


def test_compiled_pps_bounds_equal_the_reference(ctrl, pps):
    rng = np.random.default_rng(11)
    lim = ctrl.pps_limit
    checked = moved = 0
    for trial in range(150):
        ctrl.configuration.update(ctrl._full_q(random_arm_state(ctrl, rng, 0.4)))
        pts = (real_points(ctrl, pps, rng) if trial % 2
               else random_points(ctrl, rng, int(rng.integers(1, 12))))
        lim.set_points(pts)
        if not lim.points:
            continue
        data = ctrl.configuration.data
        fast, ref = lim.bounds(data), lim.reference_bounds(data)
        np.testing.assert_allclose(fast.lower, ref.lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.upper, ref.upper, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(fast.active, ref.active)
        assert (fast.lower <= fast.upper).all()
        checked += 1
        moved += int(((ref.lower > lim.v_lower) | (ref.upper < lim.v_upper)).any())
    assert checked > 100 and moved > 50  # the bounds were really reshaped


def test_reference_bounds_follow_the_rule_of_each_points_repulsion(ctrl):
    """The reference itself, against s = -J_C^T n V_C K a computed per point."""
    rng = np.random.default_rng(12)
    lim = ctrl.pps_limit
    ctrl.configuration.update(ctrl._full_q(random_arm_state(ctrl, rng, 0.4)))
    (point,) = random_points(ctrl, rng, 1)
    point = PPSPoint(point.side, point.part, point.link, point.p_root, point.n_root, 0.7, False)
    lim.set_points([point])
    s = lim.repulsion(ctrl.configuration.data, point)
    b = lim.reference_bounds(ctrl.configuration.data)
    prox = lim._proximal_mask(point.link)
    for j in range(len(s)):
        if not prox[j] or abs(s[j]) <= ZERO_REPULSION:
            assert (b.lower[j], b.upper[j]) == (lim.v_lower[j], lim.v_upper[j])
        elif s[j] > 0:
            assert b.lower[j] == pytest.approx(min(lim.v_upper[j], s[j]), abs=1e-15)
            assert b.upper[j] == lim.v_upper[j]
        else:
            assert b.upper[j] == pytest.approx(max(lim.v_lower[j], s[j]), abs=1e-15)
            assert b.lower[j] == lim.v_lower[j]


def test_direct_daqp_equals_qpsolvers(ctrl):
    rng = np.random.default_rng(13)
    solved = banded = 0
    for trial in range(40):
        q = random_arm_state(ctrl, rng, 0.4)
        ctrl.configuration.update(ctrl._full_q(q))
        sample = StaticTarget(ctrl.hand_position() + rng.normal(0, 0.03, 3)).sample(0.0)
        if trial % 2:  # with coupled rows: an elbow band
            sample = StaticTarget(ctrl.hand_position() + rng.normal(0, 0.03, 3)).sample(0.0)
            sample = type(sample)(sample.p_root_hand, sample.R_root_hand,
                                  {"elbow": ctrl.point_position("elbow")}, {"elbow": 0.01})
        problem, _ = ctrl.build(q, sample, random_points(ctrl, rng, int(rng.integers(0, 6))))
        banded += int(problem.G.shape[0] > 0)
        fast = solve_qp(problem)
        scale = 2.0 / max(float(np.trace(problem.P)), 1e-12)
        G = problem.G.copy() if problem.G.shape[0] else None
        h = problem.h.copy() if problem.G.shape[0] else None
        x = qpsolvers.solve_qp(scale * problem.P, scale * problem.q, G, h,
                               lb=problem.lower.copy(), ub=problem.upper.copy(), solver="daqp")
        if x is None or not problem.box_consistent():
            assert not fast.found
            continue
        assert fast.found and fast.velocity is not None
        np.testing.assert_allclose(fast.velocity, x, rtol=0, atol=1e-12)
        solved += 1
    assert solved > 30 and banded >= 15


def test_link_poses_are_the_body_frames(ctrl):
    rng = np.random.default_rng(14)
    ctrl.configuration.update(ctrl._full_q(random_arm_state(ctrl, rng, 0.4)))
    data, model = ctrl.configuration.data, ctrl.model
    poses = ctrl.link_poses()
    assert list(poses) == ["r_hand", "r_forearm", "l_hand", "l_forearm"]
    for name, T in poses.items():
        bid = model.body(name).id
        np.testing.assert_array_equal(T[:3, :3], data.xmat[bid].reshape(3, 3))
        np.testing.assert_array_equal(T[:3, 3], data.xpos[bid])
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


def test_tactile_points_on_the_evaluated_skin_equal_posing_again(ctrl, pps):
    rng = np.random.default_rng(15)
    for _ in range(20):
        ctrl.configuration.update(ctrl._full_q(random_arm_state(ctrl, rng, 0.4)))
        poses = ctrl.link_poses()
        skin = pps.evaluate(poses, []).skin
        names = rng.choice(pps.layout.names, size=10, replace=False)
        pressures = {n: float(rng.uniform(0.0, 1.0)) for n in names}
        a, b = pps.tactile_points(poses, pressures), pps.tactile_points_skin(skin, pressures)
        assert a == b and len(a) > 0


def test_controller_problem_equals_the_generic_build(ctrl):
    """The controller's own assembly (no bands) gives build_problem's W, b, rho and box."""
    from pps_bt.control import build_problem

    rng = np.random.default_rng(16)
    for trial in range(30):
        q = random_arm_state(ctrl, rng, 0.4)
        ctrl.configuration.update(ctrl._full_q(q))
        goal = ctrl.hand_position() + rng.normal(0, 0.03, 3)
        R = None if trial % 3 == 0 else ctrl.configuration.data.site_xmat[
            ctrl._hand_sites[0]].reshape(3, 3)
        problem, _ = ctrl.build(q, StaticTarget(goal, R).sample(0.0),
                                random_points(ctrl, rng, int(rng.integers(0, 8))))
        generic = build_problem(
            ctrl.configuration, [ctrl.hand_task, ctrl.posture_task],
            [ctrl.position_limit, ctrl.velocity_limit, ctrl.pps_limit, ctrl.band_limit],
            ctrl.dofs, ctrl.joint_names, ctrl.config.dt, ctrl.config.damping)
        for name in ("W", "b", "lower", "upper", "P", "q", "G", "h"):
            a, b = getattr(problem, name), getattr(generic, name)
            assert a.shape == b.shape, name
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=name)
        assert problem.rho == pytest.approx(generic.rho, rel=1e-15)
