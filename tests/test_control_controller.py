"""ReactiveController: tracking, avoidance with the real PPS, bands, safe stop, bad targets."""

from __future__ import annotations

import numpy as np
import pytest
from control_cases import HOME as ARM_HOME
from control_oracles import repulsion

from pps_bt.control import (
    CircleTrajectory,
    ControllerConfig,
    ControllerConfigError,
    ControlStatus,
    PlannerPathTarget,
    ReactiveController,
    StaticTarget,
    TargetError,
    TargetSample,
    UnknownFrameError,
    UnreachableTargetError,
)
from pps_bt.pps import PPSPoint, Stimulus


def make(torso: bool = False, **kw) -> ReactiveController:
    c = ReactiveController(ControllerConfig(with_torso=torso, **kw))
    c.reset(ARM_HOME)
    return c


def run(c: ReactiveController, target, steps: int, stimulus_at=None, pps=None, points_fn=None):
    """Integrate the controller on the model (ideal servos: q <- q_ref)."""
    q = dict(ARM_HOME)
    log = []
    for k in range(steps):
        t = k * c.config.dt
        c.kinematics(q)
        points = ()
        if stimulus_at is not None:
            points = pps.evaluate(c.link_poses(), stimulus_at(t)).points
            points = tuple(p for p in points if p.side == "right")
        if points_fn is not None:
            points = points_fn(t, c)
        cmd = c.step(q, target.sample(t), points)
        q.update(cmd.joint_references())
        log.append((t, cmd, c.hand_position(), c.point_position("elbow")))
    return log


@pytest.mark.parametrize("torso", [False, True])
def test_circle_tracked_within_1cm_rms_without_interference(torso):
    c = make(torso)
    p0 = c.hand_position()
    R0 = c.hand_pose()[:3, :3].copy()
    circle = CircleTrajectory(p0, 0.05, 8.0, R_root_hand=R0)
    log = run(c, circle, 600)
    errs = np.array([cmd.hand_error_m for t, cmd, *_ in log if t > 2.0])
    rms = float(np.sqrt(np.mean(errs**2)))
    assert rms <= 0.01
    assert all(cmd.status is ControlStatus.OK for _, cmd, *_ in log)
    speeds = np.array([np.abs(cmd.qdot).max() for _, cmd, *_ in log])
    assert speeds.max() <= np.deg2rad(25.0) + 1e-9


def test_static_target_is_reached():
    c = make()
    p0 = c.hand_position()
    log = run(c, StaticTarget(p0 + [0.0, 0.04, 0.04]), 100)
    assert log[0][1].hand_error_m > 0.05
    assert log[-1][1].hand_error_m < 1e-3


def _stimulus_path(p_start, p_end, duration, valence=0.0, contactable=False):
    def at(t):
        s = min(t / duration, 1.0)
        p = (1 - s) * p_start + s * p_end
        return [Stimulus("partner/hand", p, 0.035, valence, contactable)]
    return at


def _hand_normal_offset(c):
    # a point in front of the palm (along the hand DH frame's palm normal)
    R = c.hand_pose()[:3, :3]
    return R[:, 2]


def test_moves_away_from_an_approaching_stimulus(pps):
    c = make()
    p0 = c.hand_position()
    n = _hand_normal_offset(c)
    approach = _stimulus_path(p0 + 0.45 * n, p0 + 0.08 * n, 2.0)
    log = run(c, StaticTarget(p0), 150, approach, pps)
    hand_final = log[-1][2]
    assert max(cmd.active_points for _, cmd, *_ in log) >= 1
    # the hand left its target, away from the stimulus (along -n)
    assert log[-1][1].hand_error_m > 0.02
    assert float((hand_final - p0) @ n) < -0.02
    # and ended farther from the stimulus than if it had held still
    assert np.linalg.norm(hand_final - (p0 + 0.08 * n)) > 0.08 + 0.02


def test_does_not_move_for_a_receding_or_contactable_stimulus(pps):
    c = make()
    p0 = c.hand_position()
    n = _hand_normal_offset(c)
    recede = _stimulus_path(p0 + 0.30 * n, p0 + 0.60 * n, 2.0)
    log = run(c, StaticTarget(p0), 120, recede, pps)
    assert max(cmd.hand_error_m for _, cmd, *_ in log) < 2e-3
    c = make()
    offer = _stimulus_path(p0 + 0.45 * n, p0 + 0.08 * n, 2.0, valence=-1.0, contactable=True)
    log = run(c, StaticTarget(p0), 150, offer, pps)
    assert max(cmd.active_points for _, cmd, *_ in log) == 0
    assert max(cmd.hand_error_m for _, cmd, *_ in log) < 2e-3


def test_tactile_push_on_the_forearm_moves_the_elbow_away():
    c = make()
    p0 = c.hand_position()
    c.kinematics(ARM_HOME)
    p_el = c.point_position("elbow")
    p_mp = c.point_position("mp")
    # push on the forearm's outer side, normal pointing away from the body (+y for the right)
    n = np.array([0.0, 1.0, 0.0])

    def touch(t, ctrl):
        if t > 1.0:
            return ()
        p = ctrl.point_position("mp")
        return (PPSPoint("right", "forearm", "r_forearm", p, n, 1.0, True),)

    log = run(c, StaticTarget(p0), 50, points_fn=touch)
    moved = log[49][3] - p_el
    assert float(moved @ n) < -0.01  # the elbow recedes from the push
    lowered = [cmd for _, cmd, *_ in log[:50] if cmd.active_points]
    assert lowered and (lowered[0].upper < np.deg2rad(25.0) - 1e-6).any()
    del p_mp


def test_elbow_band_holds_the_elbow_while_the_hand_moves():
    c = make()
    c.kinematics(ARM_HOME)
    p0, el0 = c.hand_position(), c.point_position("elbow")
    move = p0 + [0.0, 0.08, 0.06]
    free = run(c, StaticTarget(move), 120)
    free_dev = max(np.linalg.norm(e - el0) for *_, e in free)

    class Banded:
        def sample(self, t):
            return TargetSample(move, None, {"elbow": el0}, {"elbow": 0.015})

    c = make()
    banded = run(c, Banded(), 120)
    band_dev = max(np.linalg.norm(e - el0) for *_, e in banded)
    assert free_dev > 0.03
    assert band_dev <= 0.015 + 1e-3
    assert banded[-1][1].band_errors_m["elbow"] <= 0.015 + 1e-3


def test_planner_path_target_tracks_the_path_with_bands():
    from pps_bt.planning.supervisor import CartesianTrajectory

    c = make(torso=True)
    c.kinematics(ARM_HOME)
    p0, el0, mp0 = c.hand_position(), c.point_position("elbow"), c.point_position("mp")
    shift = np.array([0.0, 0.05, 0.05])
    path = CartesianTrajectory(np.array([0.0, 3.0]),
                               {"hand": np.array([p0, p0 + shift]),
                                "elbow": np.array([el0, el0 + shift]),
                                "mp": np.array([mp0, mp0 + shift])})
    target = PlannerPathTarget(path, {"elbow": 0.05, "mp": 0.05})
    log = run(c, target, 200)
    assert log[-1][1].hand_error_m < 5e-3
    assert max(max(cmd.band_errors_m.values()) for _, cmd, *_ in log) <= 0.05 + 1e-3


def _push_on_the_elbow(c, q):
    """A tactile point on the forearm whose repulsion asks r_elbow to flex (s > 0.05)."""
    c.kinematics(q)
    for trial in [np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]), np.array([0, 0, 1.0]),
                  np.array([0, 0, -1.0]), np.array([0, 1.0, 0]), np.array([0, -1.0, 0])]:
        point = PPSPoint("right", "forearm", "r_forearm", c.point_position("mp"), trial, 1.0, True)
        c.pps_limit.set_points([point])
        s = repulsion(c.pps_limit, c.configuration.data, point)
        if s[c.joint_names.index("r_elbow")] > 0.05:
            return point
    raise AssertionError("no direction pushes the elbow")


def test_a_push_into_a_joint_limit_holds_that_joint_and_moves_the_others():
    # elbow at its upper limit, a tactile push asking it to flex further: the joint range
    # wins (the elbow's bound stops at what the range allows), the step stays feasible
    c = make()
    q = dict(ARM_HOME, r_elbow=1.85004901)
    c.reset(q)
    p0 = c.hand_position()
    point = _push_on_the_elbow(c, q)
    cmd = c.step(q, StaticTarget(p0).sample(0.0), [point])
    assert cmd.status is ControlStatus.OK
    j = c.joint_names.index("r_elbow")
    room = 0.95 * (c.q_upper[j] - q["r_elbow"]) / 0.02
    assert cmd.qdot[j] <= max(room, 0.0) + 1e-9
    assert cmd.lower[j] <= max(room, 0.0) + 1e-12  # reported bound: the range's share
    others = [k for k in range(len(c.joint_names)) if k != j]
    assert np.abs(cmd.qdot[others]).max() > np.deg2rad(1.0)  # the rest of the arm yields
    assert (cmd.q_ref <= c.q_upper + 1e-12).all() and (cmd.q_ref >= c.q_lower - 1e-12).all()


def test_infeasible_step_answers_with_a_safe_stop():
    # the elbow 3 degrees past its upper limit: the position limit asks for a return faster
    # than the 25 deg/s velocity limit allows in one period -> crossed box -> safe stop
    c = make()
    q = dict(ARM_HOME, r_elbow=float(c.q_upper[c.joint_names.index("r_elbow")]) + 0.05)
    c.reset(dict(ARM_HOME))
    p0 = c.hand_position()
    cmd = c.step(q, StaticTarget(p0).sample(0.0))
    assert cmd.status is ControlStatus.SAFE_STOP
    assert "r_elbow" in cmd.message
    assert np.isfinite(cmd.qdot).all() and np.isfinite(cmd.q_ref).all()
    assert np.abs(cmd.qdot).max() <= np.deg2rad(25.0) + 1e-12
    assert (cmd.q_ref <= c.q_upper + 1e-12).all() and (cmd.q_ref >= c.q_lower - 1e-12).all()


def test_bad_targets_raise_clear_errors():
    c = make()
    p0 = c.hand_position()
    with pytest.raises(TargetError, match="finite"):
        StaticTarget([np.nan, 0.0, 0.0])
    with pytest.raises(TargetError, match="rotation"):
        StaticTarget(p0, np.ones((3, 3)))
    with pytest.raises(UnreachableTargetError, match="reach"):
        c.step(ARM_HOME, StaticTarget(p0 + [0.0, 1.0, 0.0]).sample(0.0))
    with pytest.raises(UnknownFrameError) as info:
        c.step(ARM_HOME, TargetSample(p0, None, {"knee": p0}, {"knee": 0.05}))
    assert "elbow" in str(info.value) and "mp" in str(info.value)
    with pytest.raises(TargetError, match="r_elbow"):
        c.step(dict(ARM_HOME, r_elbow=np.nan), StaticTarget(p0).sample(0.0))
    with pytest.raises(TargetError, match="lack"):
        c.step({"r_elbow": 1.0}, StaticTarget(p0).sample(0.0))
    with pytest.raises(TargetError):
        CircleTrajectory(p0, -0.1, 5.0)
    with pytest.raises(ControllerConfigError, match="min_jerk_time_s"):
        ControllerConfig(min_jerk_time_s=0.0)
    with pytest.raises(ControllerConfigError):
        ControllerConfig(dt=0.0)
    with pytest.raises(ControllerConfigError):
        ControllerConfig(side="middle")  # type: ignore[arg-type]


def test_reset_names_the_chain_joints_it_was_not_given():
    """Held joints place the hand too: a reset without the torso is refused, naming it,
    instead of silently modelling the torso at 0 rad."""
    c = ReactiveController()
    arm_only = {k: v for k, v in ARM_HOME.items() if not k.startswith("torso")}
    with pytest.raises(TargetError, match="torso_pitch") as info:
        c.reset(arm_only)
    assert "torso_roll" in str(info.value) and "torso_yaw" in str(info.value)
    with pytest.raises(TargetError, match="reset"):
        c.step(ARM_HOME, StaticTarget([0.0, -0.2, 0.1]).sample(0.0))
    with pytest.raises(TargetError, match="not finite"):
        c.reset(dict(ARM_HOME, torso_yaw=float("inf")))
    # a leaning torso moves the hand: the model follows the torso it was given
    c.reset(ARM_HOME)
    upright = c.hand_position()
    c.reset(dict(ARM_HOME, torso_pitch=0.3))
    assert np.linalg.norm(c.hand_position() - upright) > 0.05
    target = StaticTarget(c.hand_position() + [0.0, 0.0, 0.03])
    q = dict(ARM_HOME, torso_pitch=0.3)
    for k in range(100):
        cmd = c.step(q, target.sample(0.02 * k))
        q.update(cmd.joint_references())
    assert cmd.hand_error_m < 2e-3
    assert q["torso_pitch"] == 0.3  # held, not controlled in 7-DoF mode


def test_hand_pose_is_the_dh_frame_of_the_urdf():
    from pps_bt.robot import fixed_frame

    c = make()
    T = c.hand_pose()
    link, T_link_dh = fixed_frame("r_hand_dh_frame")
    T_link = c.link_poses([link])[link]
    np.testing.assert_allclose(T, T_link @ T_link_dh, atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], c.hand_position(), atol=0)
    assert c.hand_site == "r_hand_dh"


def _joint_line_path(c: ReactiveController, q_b: dict[str, float], duration_s: float):
    """References of hand, elbow and midpoint along the joint line HOME -> q_b (FK of one
    rigid arm, as a planner's joint path gives them), 11 via points."""
    from pps_bt.planning.supervisor import CartesianTrajectory

    pts: dict[str, list[np.ndarray]] = {"hand": [], "elbow": [], "mp": []}
    for s in np.linspace(0.0, 1.0, 11):
        c.kinematics({k: ARM_HOME[k] + s * (q_b[k] - ARM_HOME[k]) for k in ARM_HOME})
        for p, v in pts.items():
            v.append(c.point_position(p))
    return CartesianTrajectory(np.linspace(0.0, duration_s, 11),
                               {k: np.array(v) for k, v in pts.items()})


def test_tracked_elbow_follows_its_reference_where_the_band_alone_lets_it_lag():
    q_b = dict(ARM_HOME, r_shoulder_roll=0.65, r_shoulder_yaw=0.5, r_elbow=1.0, torso_yaw=0.15)
    path = _joint_line_path(make(torso=True), q_b, 3.0)
    final = {}
    for cost in (0.0, 0.5):
        c = make(torso=True)
        target = PlannerPathTarget(path, {"elbow": 0.02, "mp": 0.02},
                                   track_cost={"elbow": cost, "mp": cost})
        q = dict(ARM_HOME)
        worst = 0.0
        for k in range(200):
            t = k * c.config.dt
            cmd = c.step(q, target.sample(t + c.config.dt))
            q.update(cmd.joint_references())
            c.kinematics(q)
            worst = max(worst, float(np.linalg.norm(
                c.point_position("elbow") - path.sample(t + c.config.dt)["elbow"])))
            assert cmd.status is ControlStatus.OK
        final[cost] = (worst, cmd.band_errors_m["elbow"], cmd.hand_error_m)
    assert final[0.0][1] > 0.02  # the band alone: the elbow settles at its band's edge
    assert final[0.5][0] < 0.01 and final[0.5][1] < 0.005  # tracked: within 1 cm throughout
    assert final[0.5][2] < 5e-3 and final[0.0][2] < 5e-3  # the hand reaches its goal either way


def test_point_task_rows_are_the_points_jacobian_and_error():
    import mujoco

    from pps_bt.control import point_task_rows
    from pps_bt.control.control_model import point_position, point_sites

    c = make(torso=True)
    data = c.kinematics(ARM_HOME)
    ref = c.point_position("elbow") + [0.01, -0.02, 0.03]
    W, b = point_task_rows(c.model, data, "right", {"elbow": ref, "mp": ref},
                           {"elbow": 0.5, "mp": 0.0}, c.dofs, 0.02, 0.3)
    assert W.shape == (3, len(c.dofs)) and b.shape == (3,)  # a zero cost adds no rows
    np.testing.assert_allclose(b, 0.5 * 0.3 * (ref - c.point_position("elbow")))
    sites = point_sites(c.model, "right", "elbow")
    rng = np.random.default_rng(0)
    for j in rng.choice(len(c.dofs), 4, replace=False):  # columns vs finite differences
        eps = 1e-6
        d = mujoco.MjData(c.model)
        d.qpos[:] = data.qpos
        d.qpos[c.model.jnt_qposadr[c.model.dof_jntid[c.dofs[j]]]] += eps
        mujoco.mj_kinematics(c.model, d)
        fd = (point_position(d, sites) - point_position(data, sites)) / eps
        np.testing.assert_allclose(W[:, j], 0.5 * 0.02 * fd, atol=1e-6)
    with pytest.raises(UnknownFrameError):
        point_task_rows(c.model, data, "right", {"hand": ref}, {"hand": 1.0}, c.dofs, 0.02, 0.3)
    with pytest.raises(TargetError, match="no reference"):
        TargetSample(ref, None, {}, {}, {"elbow": 0.5})
    with pytest.raises(TargetError, match="tracking cost"):
        TargetSample(ref, None, {"elbow": ref}, {}, {"elbow": -1.0})
