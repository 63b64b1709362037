"""Tactile super-contacts: adjacent pressed taxels merged into PPS points."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.pps import (
    LinkKinematics,
    PeripersonalSpace,
    PPSValueError,
    SkinLayout,
    TaxelNameError,
)


@pytest.fixture(scope="module")
def poses():
    return LinkKinematics().poses({"r_elbow": 0.8, "l_elbow": 1.2})


def test_neighbours_are_the_first_ring():
    nb = SkinLayout.default().neighbours(0.025)
    layout = SkinLayout.default()
    assert nb.shape == (58, 58) and (nb == nb.T).all() and not nb.diagonal().any()
    degrees = nb.sum(axis=1)
    assert degrees.min() >= 1  # every taxel has a neighbour
    # never across body parts
    assert not (nb & (layout.part_index[:, None] != layout.part_index[None, :])).any()


def test_one_pressed_taxel_is_one_contact_at_that_taxel(pps, poses):
    skin = pps.pose(poses)
    i = pps.layout.index("r_forearm_skin_4")
    (pt,) = pps.tactile_points(poses, {"r_forearm_skin_4": 0.6})
    assert pt.tactile and (pt.side, pt.part, pt.link) == ("right", "forearm", "r_forearm")
    np.testing.assert_allclose(pt.p_root, skin.p_root[i])
    np.testing.assert_allclose(pt.n_root, skin.n_root[i])
    assert pt.activation == pytest.approx(0.6)


def test_adjacent_taxels_merge_far_ones_do_not(pps, poses):
    layout = pps.layout
    nb = layout.neighbours(pps.touch_adjacency_m)
    skin = pps.pose(poses)
    a = layout.index("r_forearm_skin_0")
    b = int(np.flatnonzero(nb[a])[0])
    far = next(j for j in range(len(layout))
               if layout.part_index[j] == layout.part_index[a]
               and np.linalg.norm(layout.p_link[j] - layout.p_link[a]) > 0.06)
    points = pps.tactile_points(poses, {layout.names[a]: 0.3, layout.names[b]: 0.9,
                                        layout.names[far]: 0.5})
    assert len(points) == 2
    merged = max(points, key=lambda p: p.activation)
    assert merged.activation == pytest.approx(0.9)  # the highest pressure
    w = np.array([0.3, 0.9])
    np.testing.assert_allclose(merged.p_root, (w @ skin.p_root[[a, b]]) / w.sum())
    assert abs(np.linalg.norm(merged.n_root) - 1.0) < 1e-9
    lone = min(points, key=lambda p: p.activation)
    np.testing.assert_allclose(lone.p_root, skin.p_root[far])


def test_parts_and_sides_stay_apart(pps, poses):
    points = pps.tactile_points(poses, {"r_palm_0": 0.4, "r_forearm_skin_22": 0.4,
                                        "l_palm_1": 0.7, "l_palm_2": 0.2})
    assert [(p.side, p.part) for p in points] == [("right", "hand"), ("right", "forearm"),
                                                  ("left", "hand")]
    assert points[2].activation == pytest.approx(0.7)


def test_threshold_full_scale_and_clipping(poses):
    pps = PeripersonalSpace(touch_full_scale=255.0, touch_threshold=0.05)
    assert pps.tactile_points(poses, {"r_palm_0": 10.0}) == ()  # 0.04 of full scale
    (pt,) = pps.tactile_points(poses, {"r_palm_0": 400.0})
    assert pt.activation == 1.0


def test_bad_pressures(pps, poses):
    with pytest.raises(TaxelNameError, match="r_palm_9"):
        pps.tactile_points(poses, {"r_palm_9": 0.5})
    with pytest.raises(PPSValueError):
        pps.tactile_points(poses, {"r_palm_0": float("nan")})
    with pytest.raises(PPSValueError):
        pps.tactile_points(poses, {"r_palm_0": -1.0})
    with pytest.raises(PPSValueError):
        PeripersonalSpace(touch_full_scale=0.0)
    with pytest.raises(PPSValueError):
        PeripersonalSpace(threshold=1.5)


def _reference_and_compiled(pps, skin, pressure):
    from pps_bt.pps.compiled import CompiledTouch
    from pps_bt.pps.tactile import MIN_NORMAL_SUM, neighbour_lists, super_contacts

    lists = neighbour_lists(pps.layout.neighbours(pps.touch_adjacency_m))
    ref = super_contacts(skin, pressure, lists, pps.touch_threshold)
    fast = CompiledTouch(pps.layout, lists, MIN_NORMAL_SUM).super_contacts(
        skin.features, pressure, pps.touch_threshold)
    return ref, fast


def _assert_same_points(ref, fast):
    assert len(ref) == len(fast)
    for r, f in zip(ref, fast, strict=True):
        assert (r.side, r.part, r.link, r.tactile) == (f.side, f.part, f.link, f.tactile)
        np.testing.assert_allclose(f.p_root, r.p_root, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.n_root, r.n_root, rtol=0, atol=1e-12)
        assert abs(f.activation - r.activation) <= 1e-12


def test_compiled_super_contacts_equal_the_reference(pps):
    """The numba kernel gives the reference's points, in its order, on seeded random
    skins and pressure patterns (sparse to dense: single taxels up to merged patches)."""
    from pps_bt.pps import LinkKinematics

    rng = np.random.default_rng(7)
    kin = LinkKinematics()
    n = len(pps.layout)
    groups = 0
    for trial in range(60):
        q = {"r_elbow": rng.uniform(0.2, 1.5), "l_elbow": rng.uniform(0.2, 1.5),
             "r_shoulder_pitch": rng.uniform(-1.0, 0.0), "torso_yaw": rng.uniform(-0.5, 0.5)}
        skin = pps.pose(kin.poses(q))
        density = (0.05, 0.2, 0.5, 0.9)[trial % 4]
        pressure = np.where(rng.random(n) < density, rng.uniform(0.0, 1.0, n), 0.0)
        ref, fast = _reference_and_compiled(pps, skin, pressure)
        _assert_same_points(ref, fast)
        groups += len(ref)
    assert groups > 100  # the patterns did exercise merging and many groups


def test_compiled_super_contacts_normal_fallback_equals_the_reference(pps, poses):
    """Two adjacent taxels with opposite normals and equal pressure: the weighted normal
    vanishes and both paths take the most pressed (first) taxel's normal."""
    from pps_bt.pps import SkinState

    skin = pps.pose(poses)
    layout = pps.layout
    a = layout.index("r_forearm_skin_0")
    b = int(np.flatnonzero(layout.neighbours(pps.touch_adjacency_m)[a])[0])
    n = np.array(skin.n_root)
    n[b] = -n[a]
    flipped = SkinState.from_arrays(skin.p_root, n, layout)
    pressure = np.zeros(len(layout))
    pressure[[a, b]] = 0.5
    ref, fast = _reference_and_compiled(pps, flipped, pressure)
    assert len(ref) == 1
    np.testing.assert_array_equal(ref[0].n_root, n[min(a, b)])
    _assert_same_points(ref, fast)


def test_tactile_points_on_a_posed_skin_match_posing_again(pps, poses):
    pressures = {"r_palm_0": 0.4, "r_forearm_skin_3": 0.8, "r_forearm_skin_4": 0.2}
    skin = pps.evaluate(poses, []).skin
    _assert_same_points(pps.tactile_points(poses, pressures),
                        pps.tactile_points_skin(skin, pressures))
    numpy_pps = PeripersonalSpace(backend="numpy")
    _assert_same_points(numpy_pps.tactile_points(poses, pressures),
                        pps.tactile_points(poses, pressures))
