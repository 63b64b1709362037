"""Completing one-sided clouds of objects on a table: the table dropped, the footprint and
the hidden side added, so that the fit sits on the table behind the seen surface."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.grasping import PointCloudError, Superquadric, complete_cloud, fit_superquadric

TABLE_Z = -0.10  # Table 2's top, root frame [m]
EYE = np.array([-0.082, -0.034, 0.352])  # the left eye looking down at Table 2 [m]


def _seen(sq: Superquadric, eye: np.ndarray, n: int = 800, seed: int = 0) -> np.ndarray:
    """What one camera sees of a convex object on the table: surface points facing it,
    not the last centimetre above the table (perception leaves it out)."""
    P = sq.sample_surface(n, seed=seed)
    P = P[np.einsum("ij,ij->i", sq.normals(P), eye - P) > 0]
    return np.asarray(P[P[:, 2] > TABLE_Z + 0.01])


def _lowest(sq: Superquadric) -> float:
    return float(sq.sample_surface(2000, seed=1)[:, 2].min())


def test_a_dome_seen_from_above_fits_on_the_table_not_through_it() -> None:
    dome = Superquadric((0.035, 0.0275, 0.02), (1.0, 1.0), (-0.34, 0.03, TABLE_Z + 0.02),
                        (0.6, 0.0, 0.0))  # the ladybug: 4 cm tall
    P = _seen(dome, EYE)
    done = complete_cloud(P, table_z_m=TABLE_Z, viewpoint=EYE)
    assert done.footprint > 0 and done.mirrored == done.seen == len(P)
    assert done.points[:, 2].min() >= TABLE_Z
    fit = fit_superquadric(done.points).superquadric
    assert abs(_lowest(fit) - TABLE_Z) < 0.006
    assert np.linalg.norm(np.subtract(fit.center, dome.center)) < 0.008
    assert abs(2 * fit.sizes[2] - 0.04) < 0.01 or abs(max(fit.sizes) * 2 - 0.07) < 0.015


def test_the_hidden_side_is_mirrored_behind_the_seen_one() -> None:
    # a cylinder seen from its own height: only the front half shows, the top barely
    cyl = Superquadric((0.03, 0.03, 0.05), (0.1, 1.0), (-0.40, 0.05, TABLE_Z + 0.05))
    eye = np.array([-0.05, 0.05, TABLE_Z + 0.06])
    P = _seen(cyl, eye)
    done = complete_cloud(P, table_z_m=TABLE_Z, viewpoint=eye)
    true_depth = float(np.linalg.norm(np.subtract(cyl.center, eye)[:2]))
    assert abs(done.centre_depth_m - true_depth) < 0.006
    fit = fit_superquadric(done.points).superquadric
    assert np.linalg.norm(np.subtract(fit.center, cyl.center)) < 0.008
    assert np.all(np.abs(np.sort(fit.sizes) - np.sort(cyl.sizes)) < 0.01)


def test_table_points_are_dropped_and_bad_arguments_refused() -> None:
    box = Superquadric((0.03, 0.03, 0.04), (0.1, 0.1), (-0.35, 0.0, TABLE_Z + 0.04))
    P = _seen(box, EYE)
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.45, -0.25, 50), rng.uniform(-0.1, 0.1, 50),
                             np.full(50, TABLE_Z + 0.001)])
    done = complete_cloud(np.vstack([P, table, [[np.nan, 0.0, 0.0]]]), table_z_m=TABLE_Z)
    assert done.table_dropped == 50 and done.seen == len(P) and done.mirrored == 0
    # a cloud with nothing above the table is left as it is, not emptied
    low = complete_cloud(P - (0.0, 0.0, 0.2), table_z_m=TABLE_Z)
    assert low.table_dropped == 0 and low.footprint == 0 and len(low.points) == len(P)
    with pytest.raises(PointCloudError, match="plane"):  # the table alone is no object
        complete_cloud(table, table_z_m=TABLE_Z)
    with pytest.raises(ConfigurationError, match="viewpoint"):
        complete_cloud(P, viewpoint=(0.0, np.nan, 0.0))
    with pytest.raises(PointCloudError, match=r"\(N, 3\)"):
        complete_cloud(P[:, :2])
