"""The vectorised evaluator: thesis numbers end to end, against loops, posing, aggregation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_bt.experiments.bench_pps import loop_evaluate, random_scene
from pps_bt.pps import (
    LinkKinematics,
    LinkPoseError,
    PeripersonalSpace,
    PPSPoint,
    PPSPointError,
    ReceptiveField,
    SkinLayout,
    SkinState,
    Stimulus,
    StimulusError,
    aggregate,
    pose_skin,
)
from pps_bt.robot import all_taxels

ELBOW_BENT = {"r_elbow": 1.0, "l_elbow": 1.0, "r_shoulder_pitch": -0.5, "l_shoulder_pitch": -0.5}


@pytest.fixture(scope="module")
def kin() -> LinkKinematics:
    return LinkKinematics()


@pytest.fixture(scope="module")
def poses(kin):
    return kin.poses(ELBOW_BENT)


def on_normal(skin: SkinState, i: int, height_m: float) -> np.ndarray:
    return skin.p_root[i] + height_m * skin.n_root[i]


def crossing(pps, poses, i, radius, valence, contactable) -> float:
    """Largest height above taxel i (along its normal) where its activation is >= 0.2."""
    skin = pps.pose(poses)
    lo, hi = 0.0, 0.45 + radius
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        s = Stimulus("probe", on_normal(skin, i, mid), radius, valence, contactable)
        a = pps.evaluate(poses, [s]).taxel_activation[i]
        lo, hi = (mid, hi) if a >= 0.2 else (lo, mid)
    return lo


@pytest.mark.parametrize("taxel", ["r_forearm_skin_7", "l_palm_2", "r_palm_0", "l_forearm_skin_25"])
@pytest.mark.parametrize(
    ("valence", "contactable", "skin_cm", "apex_to_hand_cm"),
    [(0.0, False, 19.2, 28.6), (-0.5, True, 11.1, 20.5), (1.0, False, 23.6, 33.0)],
)
def test_thesis_crossings_end_to_end(pps, poses, taxel, valence, contactable, skin_cm,
                                     apex_to_hand_cm):
    i = pps.layout.index(taxel)
    d_point = crossing(pps, poses, i, 0.0, valence, contactable)
    assert d_point * 100 == pytest.approx(skin_cm, abs=0.5)
    # a 3.5 cm hand: its centre is farther by the radius; Fig. 3.3 measures from the apex
    d_hand = crossing(pps, poses, i, 0.035, valence, contactable)
    assert (d_hand + pps.rf.apex_offset_m) * 100 == pytest.approx(apex_to_hand_cm, abs=0.5)


def test_outside_the_sector_gives_zero(pps, poses):
    skin = pps.pose(poses)
    i = pps.layout.index("r_forearm_skin_3")
    n = skin.n_root[i]
    side = np.cross(n, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    inside = Stimulus("in", skin.p_root[i] + 0.1 * n + 0.05 * side, 0.0, 0.0, False)
    outside = Stimulus("out", skin.p_root[i] + 0.05 * n + 0.2 * side, 0.0, 0.0, False)
    behind = Stimulus("behind", skin.p_root[i] - 0.1 * n, 0.0, 0.0, False)
    far = Stimulus("far", skin.p_root[i] + 0.6 * n, 0.0, 0.0, False)
    a = pps.pair_activations(skin, [inside, outside, behind, far])[i]
    assert a[0] > 0.3
    assert a[1] == 0.0 and a[2] == 0.0 and a[3] == 0.0


def test_contactable_hand_silent_head_next_to_it_activates(pps, poses):
    skin = pps.pose(poses)
    i = pps.layout.index("r_palm_1")
    hand = Stimulus("partner/right_hand", on_normal(skin, i, 0.08), 0.035, -1.0, True)
    state = pps.evaluate(poses, [hand])
    assert state.taxel_activation.max() == pytest.approx(0.0, abs=1e-12)
    assert state.points == () and state.point("right", "hand") is None
    side = np.cross(skin.n_root[i], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    head = Stimulus("partner/head", hand.p_root + 0.15 * skin.n_root[i] + 0.05 * side, 0.10,
                    1.0, False)
    state = pps.evaluate(poses, [hand, head])
    point = state.point("right", "hand")
    assert point is not None and point.activation > 0.5 and not point.tactile
    assert point.link == "r_hand"
    # every active taxel is driven by the head, not the hand
    active = state.taxel_activation > 0
    assert set(state.taxel_stimulus[active].tolist()) == {1}
    assert state.stimulus_names == ("partner/right_hand", "partner/head")


def test_vectorised_equals_per_pair_loop(pps, kin):
    rng = np.random.default_rng(7)
    for n_stimuli in (1, 5, 40):
        T, stimuli = random_scene(rng, kin, n_stimuli)
        state = pps.evaluate(T, stimuli)
        acts, points = loop_evaluate(T, stimuli, pps.rf, pps.threshold)
        np.testing.assert_allclose(state.taxel_activation, acts, atol=1e-9)
        assert [(p.side, p.part) for p in state.points] == [(s, q) for s, q, *_ in points]
        for got, (_, _, P, N, a) in zip(state.points, points, strict=True):
            np.testing.assert_allclose(got.p_root, P, atol=1e-9)
            np.testing.assert_allclose(got.n_root, N, atol=1e-9)
            assert got.activation == pytest.approx(a)


def test_pair_activations_match_exact_parzen_in_taxel_frames(pps, kin):
    """Independent of the evaluator's algebra: each stimulus transformed into an explicit
    taxel frame, then the RF's geometry and the exact Parzen sum."""
    rng = np.random.default_rng(3)
    T, stimuli = random_scene(rng, kin, 30)
    skin = pps.pose(T)
    got = pps.pair_activations(skin, stimuli)
    for i, taxel in enumerate(all_taxels()):
        T_link = T[taxel.link]
        z = taxel.n_link
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        R_link_taxel = np.column_stack([x, np.cross(z, x), z])
        R = T_link[:3, :3] @ R_link_taxel
        origin = T_link[:3, :3] @ taxel.p_link + T_link[:3, 3]
        for k, s in enumerate(stimuli):
            d = pps.rf.sector_distance(R.T @ (s.p_root - origin), s.radius)
            expected = min(float(pps.rf.parzen(d) if np.isfinite(d) else 0.0) * s.gain, 1.0)
            assert got[i, k] == pytest.approx(expected, abs=1.5e-4)


def test_posing_follows_each_link(pps, kin):
    rng = np.random.default_rng(11)
    T, _ = random_scene(rng, kin, 0)
    skin = pose_skin(T)
    for i, taxel in enumerate(all_taxels()):
        T_link = T[taxel.link]
        np.testing.assert_allclose(skin.p_root[i], T_link[:3, :3] @ taxel.p_link + T_link[:3, 3],
                                   atol=1e-12)
        np.testing.assert_allclose(skin.n_root[i], T_link[:3, :3] @ taxel.n_link, atol=1e-12)
    np.testing.assert_allclose(skin.features[:, 6], np.einsum("ij,ij->i", skin.p_root, skin.p_root))
    np.testing.assert_allclose(skin.features[:, 7], np.einsum("ij,ij->i", skin.n_root, skin.p_root))
    again = SkinState.from_arrays(skin.p_root, skin.n_root)
    np.testing.assert_allclose(again.features, skin.features, atol=1e-12)


def test_pps_follows_the_arm(pps, kin):
    """A stimulus fixed in space: the forearm bends towards it, then away from it."""
    skin = pps.pose(kin.poses({"r_elbow": 1.0}))
    i = pps.layout.index("r_forearm_skin_10")
    stim = [Stimulus("cup", on_normal(skin, i, 0.1), 0.03, 0.0, False)]
    near = pps.evaluate(kin.poses({"r_elbow": 1.0}), stim).taxel_activation[i]
    away = pps.evaluate(kin.poses({"r_elbow": 1.8}), stim).taxel_activation[i]
    assert near > 0.5 and away < near - 0.2


def test_link_poses_equal_mujoco_bodies(kin):
    import mujoco

    from pps_bt.robot import robot_spec

    model = robot_spec(visual_meshes=False).compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    q = {}
    for j in range(model.njnt):
        lo, hi = model.jnt_range[j]
        q[model.joint(j).name] = rng.uniform(lo, hi)
        data.qpos[model.jnt_qposadr[j]] = q[model.joint(j).name]
    mujoco.mj_kinematics(model, data)
    poses = kin.poses(q)
    for name, T in poses.items():
        body = model.body(name).id
        np.testing.assert_allclose(T[:3, 3], data.xpos[body], atol=1e-9)
        np.testing.assert_allclose(T[:3, :3], data.xmat[body].reshape(3, 3), atol=1e-9)


def test_aggregation_eq_3_3():
    layout = SkinLayout.default()
    rng = np.random.default_rng(2)
    p = rng.normal(size=(len(layout), 3))
    n = rng.normal(size=(len(layout), 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    skin = SkinState.from_arrays(p, n, layout)
    a = np.zeros(len(layout))
    forearm = np.flatnonzero(layout.part_index == layout.part("left", "forearm"))
    a[forearm[:3]] = [0.9, 0.5, 0.2]  # 0.2 is not above the threshold
    a[forearm[3]] = 0.15
    points = aggregate(skin, a, 0.2)
    assert len(points) == 1
    pt = points[0]
    assert (pt.side, pt.part, pt.link, pt.tactile) == ("left", "forearm", "l_forearm", False)
    w = np.array([0.9, 0.5])
    np.testing.assert_allclose(pt.p_root, (w @ p[forearm[:2]]) / w.sum())
    n_c = w @ n[forearm[:2]]
    np.testing.assert_allclose(pt.n_root, n_c / np.linalg.norm(n_c))
    assert pt.activation == pytest.approx(0.9)
    assert aggregate(skin, np.full(len(layout), 0.2), 0.2) == ()
    # opposite normals cancel: n_C falls back to the most active taxel's normal
    n2 = n.copy()
    n2[forearm[1]] = -n2[forearm[0]]
    a2 = np.zeros(len(layout))
    a2[forearm[:2]] = [0.6, 0.6 - 1e-12]
    pt2 = aggregate(SkinState.from_arrays(p, n2, layout), a2)[0]
    assert abs(np.linalg.norm(pt2.n_root) - 1) < 1e-9


def test_points_are_validated_values(pps, poses):
    with pytest.raises(PPSPointError):
        PPSPoint("up", "hand", "r_hand", np.zeros(3), np.array([0, 0, 1.0]), 0.5, False)
    with pytest.raises(PPSPointError):
        PPSPoint("right", "hand", "r_hand", np.zeros(3), np.array([0, 0, 2.0]), 0.5, False)
    with pytest.raises(PPSPointError):
        PPSPoint("right", "hand", "r_hand", np.zeros(3), np.array([0, 0, 1.0]), 1.5, False)
    skin = pps.pose(poses)
    stim = [Stimulus("s", on_normal(skin, 3, 0.05), 0.0, 0.0, False)]
    for point in pps.evaluate(poses, stim).points:
        again = PPSPoint(point.side, point.part, point.link, point.p_root, point.n_root,
                         point.activation, point.tactile)  # the fast path makes valid points
        assert again.activation == point.activation
        assert not point.p_root.flags.writeable and not point.n_root.flags.writeable


def test_state_shapes_and_empty_input(pps, poses):
    state = pps.evaluate(poses, [])
    assert state.taxel_activation.shape == (58,) and state.points == ()
    assert (state.taxel_stimulus == -1).all()
    assert state.activation_of("right", "hand") == 0.0
    assert not state.taxel_activation.flags.writeable


def test_bad_inputs(pps, poses):
    with pytest.raises(LinkPoseError, match="r_hand"):
        pps.evaluate({k: v for k, v in poses.items() if k != "r_hand"}, [])
    bad = dict(poses)
    bad["l_forearm"] = poses["l_forearm"].copy()
    bad["l_forearm"][0, 3] = math.nan
    with pytest.raises(LinkPoseError, match="l_forearm"):
        pps.evaluate(bad, [])
    sheared = dict(poses)
    sheared["r_forearm"] = poses["r_forearm"].copy()
    sheared["r_forearm"][:3, :3] *= 1.1
    with pytest.raises(LinkPoseError, match="r_forearm"):
        pps.evaluate(sheared, [])
    with pytest.raises(LinkPoseError):
        pps.evaluate({k: np.eye(3) for k in poses}, [])
    with pytest.raises(StimulusError):
        pps.evaluate(poses, [(0.0, 0.0, 0.0)])  # type: ignore[list-item]
    with pytest.raises(LinkPoseError, match="unknown joint"):
        LinkKinematics().poses({"r_elbowz": 1.0})


def test_learned_field_changes_the_evaluator(poses):
    rf = ReceptiveField.uniform().with_samples(np.full(300, 0.3), np.ones(300, dtype=bool))
    wide = PeripersonalSpace(rf)
    nominal = PeripersonalSpace()
    skin = nominal.pose(poses)
    s = [Stimulus("s", on_normal(skin, 0, 0.3), 0.0, 0.0, False)]
    boosted = wide.evaluate(poses, s).taxel_activation[0]
    assert boosted > nominal.evaluate(poses, s).taxel_activation[0] + 0.1


def test_time_to_contact_input(poses):
    pos = np.outer(np.array(ReceptiveField.uniform().positive) + 50, np.linspace(1.0, 0.05, 10))
    rf = ReceptiveField(pos, np.full((20, 10), 100.0), ttc_range_s=(0.0, 3.0))
    pps = PeripersonalSpace(rf)
    skin = pps.pose(poses)
    i = 5
    c = on_normal(skin, i, 0.15)
    n = skin.n_root[i]
    approaching = Stimulus("a", c, 0.0, 0.0, False, v_root=-1.0 * n)
    receding = Stimulus("r", c, 0.0, 0.0, False, v_root=+1.0 * n)
    unknown = Stimulus("u", c, 0.0, 0.0, False)
    a = pps.pair_activations(skin, [approaching, receding, unknown])[i]
    assert a[0] > a[1] + 0.1  # 0.15 s to contact vs never
    assert a[2] == pytest.approx(float(rf.activation(0.15)), abs=1e-4)
    assert float(rf.activation(0.15, 0.15)) == pytest.approx(a[0], abs=2e-3)


def test_points_compare_by_value():
    n = np.array([0.0, 0.0, 1.0])
    a = PPSPoint("right", "hand", "r_hand", np.zeros(3), n, 0.5, False)
    assert a == PPSPoint("right", "hand", "r_hand", np.zeros(3), n.copy(), 0.5, False)
    assert a != PPSPoint("right", "hand", "r_hand", np.zeros(3), n, 0.5, True)
    assert len({a, a}) == 1
