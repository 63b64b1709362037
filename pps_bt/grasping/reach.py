"""The default reachability test of the grasp poses: distance bounds from the shoulder.

:class:`DistanceReach` says a hand pose is reachable when its position lies within the
distances from the shoulder (and the box of root-frame positions) that the hand point of
the arm reaches with the torso, drawn by forward kinematics over the URDF joint limits. It
looks at the position only; a planner's workspace map or an IK check plugs in instead as
any callable ``reachable(side, T_root_hand) -> bool``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.robot import Side, arm_joint_names, joint_limits, pinocchio_model

__all__ = ["DistanceReach", "Reachable", "default_reach"]

Reachable = Callable[[Side, npt.NDArray[np.float64]], bool]
"""A reachability test: ``reachable(side, T_root_hand (4, 4)) -> bool``."""

_SAMPLES = 2000
_PERCENTILES = (1.0, 99.0)


@dataclass(frozen=True)
class DistanceReach:
    """Where one arm's hand can be, from FK samples (torso and arm joints in their limits).

    Attributes:
        side: the arm.
        shoulder_m: the shoulder (``*_shoulder_pitch`` joint) at the home posture (3,) [m].
        distance_range_m: (min, max) distance of the hand from ``shoulder_m`` [m], the 1st
            and 99th percentiles of the samples.
        lower_m: 1st percentile of the hand positions per axis (3,) [m], root frame.
        upper_m: 99th percentile of the hand positions per axis (3,) [m].
    """

    side: Side
    shoulder_m: tuple[float, float, float]
    distance_range_m: tuple[float, float]
    lower_m: tuple[float, float, float]
    upper_m: tuple[float, float, float]

    def __call__(self, side: Side, T_root_hand: npt.NDArray[np.float64]) -> bool:
        """Whether the hand position of ``T_root_hand`` (4, 4) lies in the bounds."""
        if side != self.side:
            return default_reach(side)(side, T_root_hand)
        T = T_root_hand
        x, y, z = float(T[0, 3]), float(T[1, 3]), float(T[2, 3])
        sx, sy, sz = self.shoulder_m
        d = math.sqrt((x - sx) ** 2 + (y - sy) ** 2 + (z - sz) ** 2)
        lo, hi = self.lower_m, self.upper_m
        return (self.distance_range_m[0] <= d <= self.distance_range_m[1]
                and lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2])


@functools.lru_cache(maxsize=2)
def default_reach(side: Side) -> DistanceReach:
    """The :class:`DistanceReach` of one arm (computed once per process, ~0.3 s)."""
    import pinocchio as pin

    model = pinocchio_model()
    data = model.createData()
    prefix = "r" if side == "right" else "l"
    names = arm_joint_names(side, with_torso=True)
    limits = joint_limits()
    idx = [model.idx_qs[model.getJointId(n)] for n in names]
    frame = model.getFrameId(f"{prefix}_hand_dh_frame")
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    shoulder = np.array(data.oMi[model.getJointId(f"{prefix}_shoulder_pitch")].translation)
    rng = np.random.default_rng(0)
    lo = np.array([limits[n][0] for n in names])
    hi = np.array([limits[n][1] for n in names])
    hands = np.empty((_SAMPLES, 3))
    for k in range(_SAMPLES):
        q[idx] = rng.uniform(lo, hi)
        pin.framesForwardKinematics(model, data, q)
        hands[k] = data.oMf[frame].translation
    d = np.linalg.norm(hands - shoulder, axis=1)
    dmin, dmax = np.percentile(d, _PERCENTILES)
    lower = np.percentile(hands, _PERCENTILES[0], axis=0)
    upper = np.percentile(hands, _PERCENTILES[1], axis=0)
    return DistanceReach(
        side=side,
        shoulder_m=(float(shoulder[0]), float(shoulder[1]), float(shoulder[2])),
        distance_range_m=(float(dmin), float(dmax)),
        lower_m=(float(lower[0]), float(lower[1]), float(lower[2])),
        upper_m=(float(upper[0]), float(upper[1]), float(upper[2])),
    )
