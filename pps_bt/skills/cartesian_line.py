"""A straight hand motion with a minimum-jerk time law: the reach when the way is clear.

The position moves on the segment from ``T_start`` to ``T_goal`` and the orientation turns
about one fixed axis (the rotation vector of ``R_start^T R_goal``), both along the same
minimum-jerk profile :math:`s(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5`,
:math:`\\tau = t / T`, so the hand starts and stops with zero velocity and acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from pps_bt.arrays import readonly
from pps_bt.control.targets import TargetSample
from pps_bt.skills.skill import SkillGoalError

__all__ = ["CartesianLine", "MIN_JERK_PEAK_RATIO", "check_pose"]

MIN_JERK_PEAK_RATIO = 1.875
"""Peak over mean speed of a minimum-jerk profile (ds/dτ at τ = 1/2)."""


def check_pose(T: object, what: str) -> np.ndarray:
    """``T`` as a read-only (4, 4) homogeneous pose with a proper rotation, or raise
    :class:`SkillGoalError` naming ``what``."""
    try:
        M = np.array(T, dtype=float)
    except (TypeError, ValueError):
        raise SkillGoalError(f"{what} must be a (4, 4) pose [m], got {T!r}") from None
    if M.shape != (4, 4) or not np.isfinite(M).all():
        raise SkillGoalError(f"{what} must be a finite (4, 4) pose [m], got shape {M.shape}")
    R = M[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise SkillGoalError(f"{what}: the upper-left (3, 3) block is not a rotation matrix")
    if not np.allclose(M[3], (0.0, 0.0, 0.0, 1.0)):
        raise SkillGoalError(f"{what}: the last row must be (0, 0, 0, 1), got {M[3]}")
    return readonly(M)


@dataclass(frozen=True)
class CartesianLine:
    """A :class:`~pps_bt.control.targets.Target`: hand pose from ``T_start`` to ``T_goal``.

    Attributes:
        T_start: (4, 4) hand pose at t = 0, root frame [m].
        T_goal: (4, 4) hand pose at t >= ``duration_s``, root frame [m].
        duration_s: motion time T [s], > 0.
        orientation: track the orientation too (False: position only).
    """

    T_start: np.ndarray
    T_goal: np.ndarray
    duration_s: float
    orientation: bool = True
    _rotvec: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_start", check_pose(self.T_start, "line start"))
        object.__setattr__(self, "T_goal", check_pose(self.T_goal, "line goal"))
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise SkillGoalError(f"line duration must be > 0 [s], got {self.duration_s}")
        rel = self.T_start[:3, :3].T @ self.T_goal[:3, :3]
        object.__setattr__(self, "_rotvec", readonly(Rotation.from_matrix(rel).as_rotvec()))

    @classmethod
    def timed(cls, T_start: np.ndarray, T_goal: np.ndarray, peak_speed_m_s: float = 0.15,
              peak_rate_rad_s: float = 0.8, min_duration_s: float = 0.4,
              orientation: bool = True) -> CartesianLine:
        """The line whose peak hand speed is ``peak_speed_m_s`` [m/s] and peak turn rate
        ``peak_rate_rad_s`` [rad/s] (whichever needs longer), lasting at least
        ``min_duration_s`` [s]."""
        A = check_pose(T_start, "line start")
        B = check_pose(T_goal, "line goal")
        d = float(np.linalg.norm(B[:3, 3] - A[:3, 3]))
        angle = float(np.linalg.norm(Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).as_rotvec()))
        T = MIN_JERK_PEAK_RATIO * max(d / peak_speed_m_s,
                                      angle / peak_rate_rad_s if orientation else 0.0)
        return cls(A, B, max(T, min_duration_s), orientation)

    @property
    def length_m(self) -> float:
        """Distance the hand travels [m]."""
        return float(np.linalg.norm(self.T_goal[:3, 3] - self.T_start[:3, 3]))

    def progress(self, t: float) -> float:
        """Minimum-jerk phase s(t) in [0, 1]."""
        tau = min(max(t / self.duration_s, 0.0), 1.0)
        return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)

    def pose(self, t: float) -> np.ndarray:
        """(4, 4) hand pose at ``t`` [s]."""
        s = self.progress(t)
        T = np.eye(4)
        T[:3, 3] = self.T_start[:3, 3] + s * (self.T_goal[:3, 3] - self.T_start[:3, 3])
        T[:3, :3] = self.T_start[:3, :3] @ Rotation.from_rotvec(s * self._rotvec).as_matrix()
        return T

    def sample(self, t: float) -> TargetSample:
        """The controller's references at ``t`` [s] from the start of the motion."""
        T = self.pose(t)
        return TargetSample(T[:3, 3], T[:3, :3] if self.orientation else None)
