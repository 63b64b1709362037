"""Where a held object sits: the fitted superquadric registered to the points seen now.

After a grasp the object is no longer where the fit put it: it turns and slides while the
fingers wrap it and while it is lifted. The robot sees the object in its hand (the points
near the hand that are the object's, not the fingers'), and it knows the object's shape
from the fit made on the table. :func:`locate_in_hand` moves that shape, its sizes and
exponents fixed, onto the points seen now: a bounded least-squares fit of its pose (a
translation and a small rotation about the predicted pose) to the signed radial distance
of the points,

.. math::  r_i = |p_i - c| \\left(1 - F(p_i)^{-\\varepsilon_1 / 2}\\right) ,

with a weak pull of the rotation towards the prediction (a one-sided view of a round
object says little about its turn). A one-sided cloud is enough: the known shape puts the
centre behind the visible surface, where a centroid would not.

All positions are in the robot root frame [m]; rotations are rotation vectors [rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from pps_bt.errors import ConfigurationError
from pps_bt.grasping.errors import FitError, PointCloudError
from pps_bt.grasping.superquadric import (
    MIN_POINTS,
    Superquadric,
    _inside_outside,
    _rotvec_matrix,
    euler_zyz_from_matrix,
)

__all__ = ["InHandEstimate", "locate_in_hand"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class InHandEstimate:
    """What :func:`locate_in_hand` found.

    Attributes:
        superquadric: the object model at its estimated pose, root frame.
        shift_m: distance of the estimated centre from the predicted one [m].
        turn_rad: angle of the estimated orientation from the predicted one [rad].
        rms_m: RMS radial distance of the points used to the moved surface [m].
        points_used: points the estimate rests on.
    """

    superquadric: Superquadric
    shift_m: float
    turn_rad: float
    rms_m: float
    points_used: int


def locate_in_hand(predicted: Superquadric, points: npt.ArrayLike, *,
                   max_shift_m: float = 0.06, max_turn_rad: float = 0.8,
                   turn_weight: float = 0.01, max_points: int = 300,
                   seed: int = 0) -> InHandEstimate:
    """Register the object model ``predicted`` (its pose: where the grasp says the object
    is now) to ``points`` seen of it now.

    Args:
        predicted: the fitted superquadric at its predicted pose, root frame.
        points: (N, 3) the object's points seen now, root frame [m]; non-finite rows are
            left out.
        max_shift_m: the centre moves at most this far from the prediction [m].
        max_turn_rad: the rotation vector's components stay within this [rad].
        turn_weight: weight [m/rad] of the pull of the rotation towards the prediction.
        max_points: seeded subsample size the optimiser sees.
        seed: seed of the subsample.

    Returns:
        The estimate; its ``superquadric`` has ``predicted``'s sizes and exponents.

    Raises:
        PointCloudError: ``points`` not (N, 3) or fewer than
            :data:`pps_bt.grasping.MIN_POINTS` finite rows.
        FitError: the optimiser failed.
        ConfigurationError: a bound that is not > 0.
    """
    if not (max_shift_m > 0 and max_turn_rad > 0 and turn_weight >= 0):
        raise ConfigurationError(f"max_shift_m and max_turn_rad must be > 0 and turn_weight "
                                 f">= 0: {max_shift_m}, {max_turn_rad}, {turn_weight}")
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise PointCloudError(f"points must have shape (N, 3), got {P.shape}")
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < MIN_POINTS:
        raise PointCloudError(f"{len(P)} finite points of the held object; at least "
                              f"{MIN_POINTS} are needed to locate it")
    if len(P) > max_points:
        P = P[np.random.default_rng(seed).choice(len(P), max_points, replace=False)]
    a = np.asarray(predicted.sizes)
    e1, e2 = predicted.exponents
    R0 = np.asarray(predicted.R_root_sq)
    c0 = np.asarray(predicted.center)

    def residuals(x: FloatArray) -> FloatArray:
        R = R0 @ _rotvec_matrix(x[3:6])
        local = (P - (c0 + x[0:3])) @ R
        F = _inside_outside(local, a, e1, e2)
        r = np.linalg.norm(local, axis=1) * (1.0 - F ** (-e1 / 2))
        return np.concatenate([r, turn_weight * x[3:6]])

    lo = np.r_[np.full(3, -max_shift_m), np.full(3, -max_turn_rad)]
    hi = -lo
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        try:
            sol = least_squares(residuals, np.zeros(6), bounds=(lo, hi), method="trf",
                                x_scale=np.r_[np.full(3, 0.01), np.full(3, 0.1)],
                                max_nfev=200)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            raise FitError(f"locating the held object failed: {exc}") from exc
    x = sol.x
    if not np.all(np.isfinite(x)):
        raise FitError(f"locating the held object diverged: {x}")
    R = R0 @ _rotvec_matrix(x[3:6])
    c = c0 + x[0:3]
    sq = Superquadric(predicted.sizes, predicted.exponents, (c[0], c[1], c[2]),
                      euler_zyz_from_matrix(R))
    r = residuals(x)[:-3]
    return InHandEstimate(superquadric=sq, shift_m=float(np.linalg.norm(x[0:3])),
                          turn_rad=float(np.linalg.norm(x[3:6])),
                          rms_m=float(np.sqrt(np.mean(r**2))), points_used=len(P))
