"""What the controller reaches for: a static pose, a streamed trajectory, a planner path.

A target is anything with ``sample(t) -> TargetSample``: the hand's reference position
(and optionally orientation) at time ``t`` [s], plus references for other control points
(``mp``, ``elbow``) that Eq. (5.2) keeps within tolerance bands, or that the objective
tracks with a lighter weight beside the hand (``track_cost``). All positions are in the
robot root frame [m]; orientations are (3, 3) rotation matrices ``R_root_hand`` of the
hand DH frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pps_bt.control.errors import TargetError

__all__ = [
    "TargetSample",
    "Target",
    "StaticTarget",
    "CircleTrajectory",
    "PlannerPathTarget",
    "CartesianPath",
]


_ORIENT = "hand target orientation"


def _vec3(value: object, what: str) -> np.ndarray:
    try:
        p = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TargetError(f"{what} must be a (3,) vector [m], got {value!r}") from exc
    if p.shape != (3,) or not np.isfinite(p).all():
        raise TargetError(f"{what} must be a finite (3,) vector [m], got {p!r}")
    p.setflags(write=False)
    return p


def _rotation(value: object, what: str) -> np.ndarray:
    R = np.array(value, dtype=float)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise TargetError(f"{what} must be a finite (3, 3) rotation matrix, got {R!r}")
    if not _is_rotation(R.tolist()):
        raise TargetError(f"{what} is not a rotation (R^T R != I or det < 0): {R!r}")
    R.setflags(write=False)
    return R


def _is_rotation(rows: list[list[float]]) -> bool:
    """``R^T R = I`` within ``np.allclose(..., atol=1e-6)``'s tolerance (1e-6, plus 1e-5
    on the diagonal) and ``det R >= 0``, on the rows of R as floats: a target is sampled
    every control period, and numpy's ``allclose`` and ``det`` on a 3 x 3 cost ~40 us."""
    (a, b, c), (d, e, f), (g, h, i) = rows
    cols = ((a, d, g), (b, e, h), (c, f, i))
    for j in range(3):
        x = cols[j]
        for k in range(j, 3):
            y = cols[k]
            dot = x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
            if not abs(dot - 1.0 if j == k else dot) <= (1.1e-5 if j == k else 1e-6):
                return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) >= 0


@dataclass(frozen=True)
class TargetSample:
    """The references of one control period.

    Attributes:
        p_root_hand: (3,) hand reference position [m].
        R_root_hand: (3, 3) hand reference orientation, or None to track position only.
        points: other control points' references ``name -> (3,)`` [m] (``mp``, ``elbow``).
        band_radius_m: tolerance band ``name -> e_U`` [m] of entries of ``points``.
        track_cost: ``name -> weight`` [1/m] of entries of ``points`` the objective also
            pulls towards their references, beside the hand (whose weight is the
            controller's ``position_cost``): a soft task in the hand's redundancy, where a
            band alone only stops a point from drifting farther out.
    """

    p_root_hand: np.ndarray
    R_root_hand: np.ndarray | None = None
    points: Mapping[str, np.ndarray] = field(default_factory=dict)
    band_radius_m: Mapping[str, float] = field(default_factory=dict)
    track_cost: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_root_hand", _vec3(self.p_root_hand, "hand target position"))
        if self.R_root_hand is not None:
            object.__setattr__(self, "R_root_hand", _rotation(self.R_root_hand, _ORIENT))
        pts = {str(k): _vec3(v, f"target of control point {k!r}") for k, v in self.points.items()}
        object.__setattr__(self, "points", pts)
        radii = dict(self.band_radius_m)
        for k, r in radii.items():
            if not (np.isfinite(r) and r > 0):
                raise TargetError(f"tolerance band of {k!r} must be > 0 [m], got {r}")
        object.__setattr__(self, "band_radius_m", radii)
        costs = {str(k): float(c) for k, c in self.track_cost.items()}
        for k, c in costs.items():
            if k not in pts:
                raise TargetError(f"tracked point {k!r} has no reference; points: {sorted(pts)}")
            if not (np.isfinite(c) and c >= 0):
                raise TargetError(f"tracking cost of {k!r} must be finite and >= 0 [1/m], "
                                  f"got {c}")
        object.__setattr__(self, "track_cost", costs)


class Target(Protocol):
    """A reference for the controller, sampled once per control period."""

    def sample(self, t: float) -> TargetSample:
        """References at time ``t`` [s] (controller time, from the start of the motion)."""
        ...


@dataclass(frozen=True)
class StaticTarget:
    """A fixed hand pose (thesis §3.3.2: hold a point while the partner interferes).

    Attributes:
        p_root_hand: (3,) hand position [m].
        R_root_hand: (3, 3) hand orientation, or None for position only.
    """

    p_root_hand: np.ndarray
    R_root_hand: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_root_hand", _vec3(self.p_root_hand, "hand target position"))
        if self.R_root_hand is not None:
            object.__setattr__(self, "R_root_hand", _rotation(self.R_root_hand, _ORIENT))

    def sample(self, t: float) -> TargetSample:
        """The same pose at every time."""
        del t
        return TargetSample(self.p_root_hand, self.R_root_hand)


@dataclass(frozen=True)
class CircleTrajectory:
    """A hand position moving on a circle at constant speed (thesis §3.3.4).

    ``p(t) = centre + r (cos(φ0 + ωt) u + sin(φ0 + ωt) v)`` with ``u, v`` an orthonormal
    basis of the circle's plane, ``ω = 2π / period_s``.

    Attributes:
        centre_root: (3,) circle centre [m].
        radius_m: circle radius [m], > 0.
        period_s: time of one lap [s], > 0.
        normal_root: (3,) plane normal (any length); default x (the robot's front-back axis,
            so the circle lies in the robot's frontal plane).
        phase_rad: start angle φ0 [rad].
        R_root_hand: hand orientation held along the circle, or None for position only.
    """

    centre_root: np.ndarray
    radius_m: float
    period_s: float
    normal_root: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    phase_rad: float = 0.0
    R_root_hand: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre_root", _vec3(self.centre_root, "circle centre"))
        n = _vec3(self.normal_root, "circle normal")
        if np.linalg.norm(n) < 1e-9:
            raise TargetError("circle normal must be non-zero")
        if not (np.isfinite(self.radius_m) and self.radius_m > 0):
            raise TargetError(f"circle radius must be > 0 [m], got {self.radius_m}")
        if not (np.isfinite(self.period_s) and self.period_s > 0):
            raise TargetError(f"circle period must be > 0 [s], got {self.period_s}")
        if not np.isfinite(self.phase_rad):
            raise TargetError(f"circle phase must be finite [rad], got {self.phase_rad}")
        n = n / np.linalg.norm(n)
        object.__setattr__(self, "normal_root", _vec3(n, "circle normal"))
        if self.R_root_hand is not None:
            object.__setattr__(self, "R_root_hand", _rotation(self.R_root_hand, _ORIENT))

    def _basis(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.normal_root
        seed = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(seed, n)
        u /= np.linalg.norm(u)
        return u, np.cross(n, u)

    def position(self, t: float) -> np.ndarray:
        """Hand reference position at ``t`` [s], shape (3,) [m]."""
        u, v = self._basis()
        a = self.phase_rad + 2.0 * np.pi * t / self.period_s
        return np.asarray(self.centre_root + self.radius_m * (np.cos(a) * u + np.sin(a) * v))

    def sample(self, t: float) -> TargetSample:
        """The point of the circle at ``t``."""
        return TargetSample(self.position(t), self.R_root_hand)


class CartesianPath(Protocol):
    """A planner's timed path (``pps_bt.planning``'s ``CartesianTrajectory`` is one)."""

    def sample(self, t: float) -> Mapping[str, np.ndarray]:
        """Control point name (``hand``, ``mp``, ``elbow``) -> (3,) position [m] at ``t`` [s]."""
        ...


@dataclass(frozen=True)
class PlannerPathTarget:
    """A planner path: the hand tracks it, the other points stay within bands (Eq. 5.2).

    Attributes:
        path: the planner's trajectory; its ``"hand"`` entry drives the hand.
        band_radius_m: tolerance ``e_U`` [m] per other control point (e.g. ``{"elbow": 0.05,
            "mp": 0.05}``).
        R_root_hand: hand orientation, or None for position only (planners give positions).
        track_cost: weight [1/m] per other control point that the objective also pulls
            towards its reference (e.g. ``{"elbow": 0.5}``; the hand's is the controller's
            ``position_cost``). The planner's points belong to one rigid arm, so the pulls
            agree with the hand's; points of the path in neither map are ignored.
    """

    path: CartesianPath
    band_radius_m: Mapping[str, float] = field(default_factory=lambda: {"elbow": 0.05, "mp": 0.05})
    R_root_hand: np.ndarray | None = None
    track_cost: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for k, r in self.band_radius_m.items():
            if not (np.isfinite(r) and r > 0):
                raise TargetError(f"tolerance band of {k!r} must be > 0 [m], got {r}")
        if self.R_root_hand is not None:
            object.__setattr__(self, "R_root_hand", _rotation(self.R_root_hand, _ORIENT))

    def sample(self, t: float) -> TargetSample:
        """The path's points at ``t``, the banded ones with their radii."""
        pts = dict(self.path.sample(t))
        if "hand" not in pts:
            raise TargetError(f"planner path sample has no 'hand' point; it has {sorted(pts)}")
        others = {k: v for k, v in pts.items()
                  if k in self.band_radius_m or k in self.track_cost}
        return TargetSample(pts["hand"], self.R_root_hand, others,
                            {k: r for k, r in self.band_radius_m.items() if k in others},
                            {k: c for k, c in self.track_cost.items() if k in others})
