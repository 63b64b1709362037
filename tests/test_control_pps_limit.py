"""PPSLimit: Eq. (3.4)/(4.4) bounds by hand-computed cases on a planar arm, and invariants."""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import pytest
from control_oracles import reference_bounds, repulsion
from hypothesis import given, settings
from hypothesis import strategies as st

from pps_bt.control import ControllerConfigError, PPSLimit, UnknownFrameError, control_model

# Two unit links along x, both hinges about z, at q = 0: joint 1 at the origin, joint 2 at
# (1, 0, 0). A point at (1.5, 0, 0) on link 2 has J = [z × (1.5,0,0), z × (0.5,0,0)]
# = [[0, 0], [1.5, 0.5], [0, 0]].
PLANAR = """
<mujoco>
  <worldbody>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1" range="-3 3"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
      <body name="link2" pos="1 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-3 3"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@dataclass(frozen=True)
class Point:
    link: str
    p_root: np.ndarray
    n_root: np.ndarray
    activation: float
    tactile: bool = False


@pytest.fixture(scope="module")
def planar() -> tuple[mujoco.MjModel, mink.Configuration]:
    model = mujoco.MjModel.from_xml_string(PLANAR)
    return model, mink.Configuration(model)


def limit_for(model: mujoco.MjModel, vmax: float = 1.0) -> PPSLimit:
    return PPSLimit(model, ["j1", "j2"], vmax, avoidance_speed=1.0, visual_gain=0.5,
                    tactile_gain=1.5)


Y = np.array([0.0, 1.0, 0.0])


def test_visual_point_lowers_upper_bounds_by_hand_computed_s(planar):
    model, cfg = planar
    lim = limit_for(model)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.8)])
    # s = -J^T n V_C K a = -[1.5, 0.5] * 1 * 0.5 * 0.8 = [-0.6, -0.2]  (both < 0)
    np.testing.assert_allclose(repulsion(lim, cfg.data, lim.points[0]), [-0.6, -0.2], atol=1e-12)
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.upper, [-0.6, -0.2], atol=1e-12)
    np.testing.assert_allclose(b.lower, [-1.0, -1.0])
    assert b.active.all()


def test_tactile_gain_is_three_times_visual_and_saturates_at_the_nominal_bound(planar):
    model, cfg = planar
    lim = limit_for(model)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.8, tactile=True)])
    # s = [-1.8, -0.6]; upper_j = max(V_L, s_j) = [-1.0, -0.6]
    np.testing.assert_allclose(repulsion(lim, cfg.data, lim.points[0]), [-1.8, -0.6], atol=1e-12)
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.upper, [-1.0, -0.6], atol=1e-12)
    assert (b.lower <= b.upper).all()


def test_threat_from_below_raises_lower_bounds(planar):
    model, cfg = planar
    lim = limit_for(model, vmax=0.5)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), -Y, 1.0)])
    # s = +[0.75, 0.25]; lower_j = min(V_U, s_j) = [0.5, 0.25]
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.lower, [0.5, 0.25], atol=1e-12)
    np.testing.assert_allclose(b.upper, [0.5, 0.5], atol=1e-12)


def test_only_joints_proximal_to_the_points_link_change(planar):
    model, cfg = planar
    lim = limit_for(model)
    lim.set_points([Point("link1", np.array([0.5, 0, 0]), Y, 1.0)])
    b = lim.bounds(cfg.data)
    # joint 1: s = -0.5 * 0.5 = -0.25; joint 2 is distal: untouched (s would be 0 and freeze it)
    np.testing.assert_allclose(b.upper, [-0.25, 1.0], atol=1e-12)
    np.testing.assert_allclose(b.lower, [-1.0, -1.0])
    assert b.active.tolist() == [True, False]
    con = lim.compute_qp_inequalities(cfg, 0.02)
    assert con.G is not None and con.G.shape == (2, 2)
    np.testing.assert_allclose(con.G, [[1, 0], [-1, 0]])
    np.testing.assert_allclose(con.h, [0.02 * -0.25, 0.02 * 1.0])


def test_conflicting_points_meet_at_the_midpoint(planar):
    model, cfg = planar
    lim = limit_for(model)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.8),     # s = [-0.6, -0.2]
                    Point("link2", np.array([1.5, 0, 0]), -Y, 0.4)])   # s = [+0.3, +0.1]
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.lower, [-0.15, -0.05], atol=1e-12)
    np.testing.assert_allclose(b.upper, [-0.15, -0.05], atol=1e-12)


def test_inactive_without_points_or_with_zero_activation(planar):
    model, cfg = planar
    lim = limit_for(model)
    assert lim.compute_qp_inequalities(cfg, 0.02).inactive
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.0)])
    assert lim.compute_qp_inequalities(cfg, 0.02).inactive
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.upper, [1.0, 1.0])
    assert not b.active.any()


def test_bad_inputs_raise_clear_errors(planar):
    model, _ = planar
    with pytest.raises(UnknownFrameError, match="j1"):
        PPSLimit(model, ["nope"], 1.0)
    with pytest.raises(ControllerConfigError):
        PPSLimit(model, ["j1"], -1.0)
    lim = limit_for(model)
    with pytest.raises(UnknownFrameError, match="link2"):
        lim.set_points([Point("r_hand", np.zeros(3), Y, 0.5)])


_icub = {}


def _icub_setup():
    if not _icub:
        model = control_model()
        cfg = mink.Configuration(model)
        names = ["torso_pitch", "torso_roll", "torso_yaw", "r_shoulder_pitch", "r_shoulder_roll",
                 "r_shoulder_yaw", "r_elbow", "r_wrist_prosup", "r_wrist_pitch", "r_wrist_yaw"]
        _icub.update(model=model, cfg=cfg, lim=PPSLimit(model, names, np.deg2rad(25.0)))
    return _icub["model"], _icub["cfg"], _icub["lim"]


vec = st.lists(st.floats(-1, 1), min_size=3, max_size=3)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["r_hand", "r_forearm", "r_elbow_1", "chest"]),
                          vec, vec, st.floats(0.0, 1.0), st.booleans()), max_size=10),
       st.lists(st.floats(-0.5, 0.5), min_size=20, max_size=20))
def test_bounds_stay_consistent_and_inside_the_nominal_box(points, q):
    model, cfg, lim = _icub_setup()
    cfg.update(np.clip(np.array(q), model.jnt_range[:, 0], model.jnt_range[:, 1]))
    pts = []
    for link, p, n, a, tactile in points:
        n = np.array(n) + [0.0, 0.0, 1e-3]
        pts.append(Point(link, 0.3 * np.array(p), n / np.linalg.norm(n), a, tactile))
    lim.set_points(pts)
    b = lim.bounds(cfg.data)
    v = np.deg2rad(25.0)
    assert (b.lower <= b.upper).all()
    assert (b.lower >= -v - 1e-12).all() and (b.upper <= v + 1e-12).all()


def test_a_joint_with_no_lever_arm_on_the_point_keeps_its_bounds(planar):
    """A point on joint 2's axis, (1, 0, 0): J_2 = z × 0 = 0, so s_2 = 0 and joint 2 keeps
    its nominal bounds (not half of them closed on the sign of a rounding error), while
    joint 1 (lever 1 m) gets s_1 = -1 * 1 * 0.5 * 0.8 = -0.4."""
    model, cfg = planar
    lim = limit_for(model)
    lim.set_points([Point("link2", np.array([1.0, 0, 0]), Y, 0.8)])
    np.testing.assert_allclose(repulsion(lim, cfg.data, lim.points[0]), [-0.4, 0.0], atol=1e-12)
    for b in (lim.bounds(cfg.data), reference_bounds(lim, cfg.data)):
        np.testing.assert_allclose(b.upper, [-0.4, 1.0], atol=1e-12)
        np.testing.assert_allclose(b.lower, [-1.0, -1.0], atol=1e-12)


def normalised_limit(model: mujoco.MjModel, vmax: float = 1.0) -> PPSLimit:
    return PPSLimit(model, ["j1", "j2"], vmax, avoidance_speed=1.0, visual_gain=0.5,
                    tactile_gain=1.5, rule="normalised", lever_floor=0.05,
                    activation_floor=0.2)


def test_normalised_rule_moves_the_point_away_at_the_set_speed_by_hand(planar):
    model, cfg = planar
    lim = normalised_limit(model)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.8)])
    # lever J^T n = [1.5, 0.5], |.|^2 = 2.5; drive (0.8 - 0.2) / 0.8 = 0.75
    # s = -[1.5, 0.5] * 1 * 0.5 * 0.75 / 2.5 = [-0.225, -0.075]
    s = repulsion(lim, cfg.data, lim.points[0])
    np.testing.assert_allclose(s, [-0.225, -0.075], atol=1e-12)
    # the point's speed along its normal is exactly -V_C K drive
    assert np.array([1.5, 0.5]) @ s == pytest.approx(-1.0 * 0.5 * 0.75, abs=1e-12)
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.upper, [-0.225, -0.075], atol=1e-12)
    np.testing.assert_allclose(b.lower, [-1.0, -1.0])


def test_normalised_rule_ramps_visual_points_from_the_threshold_not_touch(planar):
    model, cfg = planar
    lim = normalised_limit(model)
    at_edge = Point("link2", np.array([1.5, 0, 0]), Y, 0.2)
    lim.set_points([at_edge])
    b = lim.bounds(cfg.data)  # entering the PPS: no push yet
    np.testing.assert_allclose(b.lower, [-1.0, -1.0])
    np.testing.assert_allclose(b.upper, [1.0, 1.0])
    touch = Point("link2", np.array([1.5, 0, 0]), Y, 0.2, tactile=True)
    lim.set_points([touch])
    # touch keeps its activation: s = -[1.5, 0.5] * 1.5 * 0.2 / 2.5 = [-0.18, -0.06]
    np.testing.assert_allclose(lim.bounds(cfg.data).upper, [-0.18, -0.06], atol=1e-12)


def test_normalised_rule_divides_by_the_lever_floor_near_an_axis(planar):
    model, cfg = planar
    lim = normalised_limit(model)
    # on link 1, 1 cm from joint 1's axis: lever 0.01 m < floor 0.05 m
    point = Point("link1", np.array([0.01, 0, 0]), Y, 1.0)
    lim.set_points([point])
    s = repulsion(lim, cfg.data, lim.points[0])
    np.testing.assert_allclose(s, [-0.01 * 0.5 / 0.05 ** 2, 0.0], atol=1e-12)  # -2 rad/s
    b = lim.bounds(cfg.data)
    assert b.upper[0] == pytest.approx(-1.0)  # clipped to the nominal bound, not beyond
    assert (b.upper[1], b.lower[1]) == (1.0, -1.0)  # distal joint untouched


def test_compiled_bounds_equal_the_reference_under_both_rules_on_the_icub():
    from control_cases import HOME, random_arm_state

    from pps_bt.control import ControllerConfig, ReactiveController
    from pps_bt.pps import PPSPoint

    rng = np.random.default_rng(5)
    for rule in ("published", "normalised"):
        c = ReactiveController(ControllerConfig(with_torso=True, avoidance_rule=rule))
        c.reset(HOME)
        assert c.pps_limit.rule == rule
        moved = 0
        for _ in range(60):
            c.kinematics(random_arm_state(c, rng, 0.4))
            pts = []
            for _ in range(int(rng.integers(1, 6))):
                link, cp = [("r_hand", "hand"), ("r_forearm", "elbow")][int(rng.integers(2))]
                n = rng.normal(size=3)
                pts.append(PPSPoint("right", "hand" if link == "r_hand" else "forearm", link,
                                    c.point_position(cp) + rng.normal(0, 0.03, 3),
                                    n / np.linalg.norm(n), float(rng.uniform(0.2, 1.0)),
                                    bool(rng.integers(2))))
            c.pps_limit.set_points(pts)
            fast = c.pps_limit.bounds(c.configuration.data)
            ref = reference_bounds(c.pps_limit, c.configuration.data,
                                   c.config.position_limit_gain, c.config.dt)
            np.testing.assert_allclose(fast.lower, ref.lower, rtol=0, atol=1e-12)
            np.testing.assert_allclose(fast.upper, ref.upper, rtol=0, atol=1e-12)
            moved += int((ref.upper < c.pps_limit.v_upper - 1e-9).any())
        assert moved > 40


def test_unknown_rule_and_bad_floors_raise(planar):
    model, _ = planar
    with pytest.raises(ControllerConfigError, match="rule"):
        PPSLimit(model, ["j1", "j2"], 1.0, rule="fastest")  # type: ignore[arg-type]
    with pytest.raises(ControllerConfigError, match="lever_floor"):
        PPSLimit(model, ["j1", "j2"], 1.0, rule="normalised", lever_floor=0.0)
    with pytest.raises(ControllerConfigError, match="activation_floor"):
        PPSLimit(model, ["j1", "j2"], 1.0, rule="normalised", activation_floor=1.0)
    from pps_bt.control import ControllerConfig

    with pytest.raises(ControllerConfigError, match="avoidance_rule"):
        ControllerConfig(avoidance_rule="fastest")  # type: ignore[arg-type]


def test_a_push_stops_at_the_joint_range_when_ranges_are_given(planar):
    model, cfg = planar
    lim = PPSLimit(model, ["j1", "j2"], 1.0, avoidance_speed=1.0, rule="published",
                   range_gain=0.95, dt=0.02)
    data = cfg.data
    hi = float(model.jnt_range[0, 1])  # "3" in the MJCF's default degrees
    data.qpos[:] = [hi - 0.001, 0.0]  # joint 1 a milliradian below its upper limit
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    # a point the rule pushes up on both joints: s = [1.8, 0.6] before the range
    tip = data.xpos[model.body("link2").id] + data.xmat[model.body("link2").id].reshape(
        3, 3) @ np.array([0.5, 0.0, 0.0])
    r1 = tip - data.xanchor[model.joint("j1").id]
    n = -np.cross([0.0, 0.0, 1.0], r1)
    n /= np.linalg.norm(n)  # moving joint 1 up moves the point against n: s_1 > 0
    lim.set_points([Point("link2", tip, n, 0.8, tactile=True)])
    s = repulsion(lim, data, lim.points[0])
    assert s[0] > 0.5
    for b in (lim.bounds(data), reference_bounds(lim, data, 0.95, 0.02)):
        assert b.lower[0] == pytest.approx(0.95 * 0.001 / 0.02)  # the range's share, not s
        assert b.lower[1] == pytest.approx(min(1.0, s[1]))  # joint 2 still pushed in full
        assert (b.lower <= b.upper).all()
    data.qpos[:] = 0.0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    with pytest.raises(ControllerConfigError, match="range_gain"):
        PPSLimit(model, ["j1", "j2"], 1.0, range_gain=0.95)


def test_normalised_rule_below_the_trigger_caps_the_approach_by_hand(planar):
    model, cfg = planar
    lim = normalised_limit(model)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.1)])
    # drive (0.1 - 0.2) / 0.8 = -0.125: s = [1.5, 0.5] * 0.5 * 0.125 / 2.5 = [0.0375, 0.0125]
    s = repulsion(lim, cfg.data, lim.points[0])
    np.testing.assert_allclose(s, [0.0375, 0.0125], atol=1e-12)
    for b in (lim.bounds(cfg.data), reference_bounds(lim, cfg.data)):
        # both joints move the point toward the stimulus when turning up: their upper
        # bounds cap that, the way back stays free
        np.testing.assert_allclose(b.upper, [0.0375, 0.0125], atol=1e-12)
        np.testing.assert_allclose(b.lower, [-1.0, -1.0])
    # the fastest approach the caps allow, along n: V_C K 0.125 = 0.0625 m/s
    assert np.array([1.5, 0.5]) @ lim.bounds(cfg.data).upper == pytest.approx(0.0625)
