"""Completing a one-sided cloud of an object standing on a table before the fit.

A cloud from the robot's eyes shows an object from one side: the front and the top, not
the back, and not the last centimetre above the table (perception drops the points that
touch the support plane). A superquadric fitted to such a cloud is free to be thin in
depth, to sit too close to the camera, or to grow far below the table (a dome seen from
above fits a tall ellipsoid as well as a flat one). :func:`complete_cloud` adds what the
scene says about the hidden part, so the fit need not guess:

* **the table**: points at or below ``table_z_m + table_clearance_m`` are the table, not
  the object, and are dropped; the object stands on the table, so the cloud's footprint
  (its points projected onto the table top) is added as the object's bottom face;
* **the hidden side** (with a ``viewpoint``): the object is taken to be mirror-symmetric
  about the vertical plane across the line of sight through its centre. The centre's
  depth along the horizontal line of sight is the larger of the middle of the seen depth
  range (right when the top is seen whole, as from the iCub's eyes looking down at a
  table) and the front plus the half width across the line of sight (right for a round or
  square section seen from the side); the seen points are mirrored through that plane.

All positions are in the robot root frame [m] (z up). The completed cloud goes to
:func:`pps_bt.grasping.fit_superquadric` without a ``viewpoint`` (it is no longer one
side seen).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.errors import ConfigurationError
from pps_bt.grasping.superquadric import MIN_POINTS, _check_cloud, _principal_axes

__all__ = ["CompletedCloud", "complete_cloud"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CompletedCloud:
    """What :func:`complete_cloud` made of a cloud.

    Attributes:
        points: (M, 3) the completed cloud, root frame [m]: the kept points, their mirror
            images (with a viewpoint) and the footprint (with a table).
        seen: points kept of the input (finite, above the table).
        table_dropped: input points dropped as the table's.
        mirrored: mirror images added.
        footprint: bottom-face points added.
        centre_depth_m: the estimated centre's depth along the horizontal line of sight
            from the viewpoint [m] (nan without a viewpoint).
    """

    points: FloatArray
    seen: int
    table_dropped: int
    mirrored: int
    footprint: int
    centre_depth_m: float


def complete_cloud(points: npt.ArrayLike, *, table_z_m: float | None = None,
                   viewpoint: npt.ArrayLike | None = None,
                   table_clearance_m: float = 0.003, footprint_share: float = 0.25,
                   seed: int = 0) -> CompletedCloud:
    """Complete a cloud of one object standing on a table (see the module docstring).

    Args:
        points: (N, 3) the object's points, root frame [m]; non-finite rows are left out.
        table_z_m: the table top the object stands on [m], or None (no table terms).
        viewpoint: (3,) the camera that saw the cloud [m], or None (no mirroring: the
            cloud is taken as complete around).
        table_clearance_m: points this close above the table top or lower are the table's
            [m].
        footprint_share: footprint points added, as a share of the (mirrored) cloud.
        seed: seed of the footprint's subsample.

    Returns:
        The completed cloud and what was done. With fewer than
        :data:`pps_bt.grasping.MIN_POINTS` points above the table, the table is not
        applied (the cloud is returned as the fit would see it, finite rows only).

    Raises:
        PointCloudError: ``points`` not (N, 3), under :data:`pps_bt.grasping.MIN_POINTS`
            finite rows, or on a point, a line or a plane (as the fit would say).
        ConfigurationError: a non-finite table height or viewpoint.
    """
    P, _ = _check_cloud(points)
    _principal_axes(P)  # a point, a line or a plane stays refused: completion would hide it
    n_in = len(P)
    if table_z_m is not None:
        if not np.isfinite(table_z_m):
            raise ConfigurationError(f"table_z_m must be finite [m] or None: {table_z_m}")
        above = P[:, 2] > table_z_m + table_clearance_m
        if int(above.sum()) >= MIN_POINTS:
            P = P[above]
        else:
            table_z_m = None  # no object above this table: leave the cloud as it is
    dropped = n_in - len(P)
    depth_c = float("nan")
    mirrored = 0
    if viewpoint is not None and len(P) >= MIN_POINTS:
        eye = np.asarray(viewpoint, dtype=float).reshape(-1)
        if eye.shape != (3,) or not np.isfinite(eye).all():
            raise ConfigurationError(f"viewpoint must be a finite (3,) position [m]: "
                                     f"{viewpoint}")
        v = P.mean(axis=0) - eye
        v[2] = 0.0
        if np.linalg.norm(v) > 1e-6:  # a camera straight above: nothing to mirror
            v /= np.linalg.norm(v)
            across = np.cross((0.0, 0.0, 1.0), v)
            d = (P - eye) @ v
            lat = P @ across
            half_width = 0.5 * float(np.percentile(lat, 98) - np.percentile(lat, 2))
            front, back = float(np.percentile(d, 2)), float(np.percentile(d, 98))
            depth_c = max(0.5 * (front + back), front + half_width)
            M = P + (2.0 * (depth_c - d))[:, None] * v
            P = np.vstack([P, M])
            mirrored = len(M)
    n_foot = 0
    if table_z_m is not None and len(P):
        n_foot = int(round(footprint_share * len(P)))
        rng = np.random.default_rng(seed)
        F = P[rng.choice(len(P), size=n_foot, replace=n_foot > len(P))].copy()
        F[:, 2] = table_z_m + 0.5 * table_clearance_m
        P = np.vstack([P, F])
    return CompletedCloud(points=np.asarray(P), seen=n_in - dropped, table_dropped=dropped,
                          mirrored=mirrored, footprint=n_foot, centre_depth_m=depth_c)
