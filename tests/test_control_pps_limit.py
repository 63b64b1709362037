"""PPSLimit: Eq. (3.4)/(4.4) bounds by hand-computed cases on a planar arm, and invariants."""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import pytest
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
    np.testing.assert_allclose(lim.repulsion(cfg.data, lim.points[0]), [-0.6, -0.2], atol=1e-12)
    b = lim.bounds(cfg.data)
    np.testing.assert_allclose(b.upper, [-0.6, -0.2], atol=1e-12)
    np.testing.assert_allclose(b.lower, [-1.0, -1.0])
    assert b.active.all()


def test_tactile_gain_is_three_times_visual_and_saturates_at_the_nominal_bound(planar):
    model, cfg = planar
    lim = limit_for(model)
    lim.set_points([Point("link2", np.array([1.5, 0, 0]), Y, 0.8, tactile=True)])
    # s = [-1.8, -0.6]; upper_j = max(V_L, s_j) = [-1.0, -0.6]
    np.testing.assert_allclose(lim.repulsion(cfg.data, lim.points[0]), [-1.8, -0.6], atol=1e-12)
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
    np.testing.assert_allclose(lim.repulsion(cfg.data, lim.points[0]), [-0.4, 0.0], atol=1e-12)
    for b in (lim.bounds(cfg.data), lim.reference_bounds(cfg.data)):
        np.testing.assert_allclose(b.upper, [-0.4, 1.0], atol=1e-12)
        np.testing.assert_allclose(b.lower, [-1.0, -1.0], atol=1e-12)
