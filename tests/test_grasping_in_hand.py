"""locate_in_hand: the fitted shape moved onto the points seen of the held object."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_bt.grasping import PointCloudError, Superquadric, locate_in_hand
from pps_bt.grasping.superquadric import matrix_from_euler_zyz

_EYE = np.array([-0.08, -0.03, 0.35])  # the robot's left eye, root frame [m]


def _seen(sq: Superquadric, n: int = 600, seed: int = 0) -> np.ndarray:
    """The points of ``sq`` whose normal faces the eye (one side seen)."""
    P = sq.sample_surface(n, seed=seed)
    return P[np.einsum("ij,ij->i", sq.normals(P), _EYE - P) > 0]


@pytest.mark.parametrize("shape", [((0.03, 0.025, 0.04), (0.2, 0.2)),   # a box
                                   ((0.028, 0.028, 0.09), (0.1, 1.0)),  # a bottle
                                   ((0.035, 0.03, 0.025), (0.8, 0.9))])  # a blob
def test_a_shifted_and_turned_object_is_found_from_its_seen_side(shape):
    sizes, exps = shape
    rng = np.random.default_rng(3)
    predicted = Superquadric(sizes, exps, (-0.33, 0.12, 0.0), (0.3, 0.2, 0.0))
    shift = rng.uniform(-0.025, 0.025, 3)
    R = matrix_from_euler_zyz((0.3, 0.2, 0.0))
    turn = matrix_from_euler_zyz((0.15, 0.1, -0.1))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = turn @ R, np.asarray(predicted.center) + shift
    truth = Superquadric.from_pose(sizes, exps, T)
    P = _seen(truth) + rng.normal(0.0, 0.001, (1, 3))  # a millimetre of depth bias
    est = locate_in_hand(predicted, P)
    err = np.linalg.norm(np.subtract(est.superquadric.center, truth.center))
    assert err < 0.004, err  # the centre behind the seen side, not the points' centroid
    centroid_err = np.linalg.norm(P.mean(axis=0) - np.asarray(truth.center))
    assert err < centroid_err
    assert est.shift_m == pytest.approx(np.linalg.norm(shift), abs=0.005)
    assert est.rms_m < 0.002
    assert est.superquadric.sizes == predicted.sizes


def test_the_shift_is_bounded_and_bad_clouds_raise():
    sq = Superquadric((0.03, 0.03, 0.03), (1.0, 1.0), (0.0, 0.0, 0.0))
    far = Superquadric((0.03, 0.03, 0.03), (1.0, 1.0), (0.2, 0.0, 0.0))
    est = locate_in_hand(sq, _seen(far), max_shift_m=0.05)
    assert est.shift_m <= 0.05 * math.sqrt(3) + 1e-9
    with pytest.raises(PointCloudError, match="at least"):
        locate_in_hand(sq, np.full((5, 3), 0.01))
    with pytest.raises(PointCloudError, match="shape"):
        locate_in_hand(sq, np.zeros((10, 2)))

