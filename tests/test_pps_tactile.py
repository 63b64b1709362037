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
def pps() -> PeripersonalSpace:
    return PeripersonalSpace()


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
