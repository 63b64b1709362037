"""The supervisor of §5.2.1: via points → timed Cartesian trajectories for every control point.

The controller's multiple-target mode (Eq. 5.2) tracks the hand and extra control points
(forearm midpoint, elbow) at once, so every point needs a reference at the same instants.
:func:`trajectory_from_plan` times the plan's segments (all control points move through
segment k together, so one duration per segment) and :class:`CartesianTrajectory` samples
positions and velocities with a minimum-jerk profile along each straight segment, at rest
at every via point. Because all points share the same progress ``s(t)`` on a segment, the
references lie exactly on the straight lines the planner checked for collisions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.planning.errors import PlanningError, SceneError
from pps_bt.planning.multipoint_planner import MultiPointPlan

__all__ = ["CartesianTrajectory", "trajectory_from_plan"]

FloatArray = npt.NDArray[np.float64]


def _min_jerk(tau: float) -> tuple[float, float]:
    """Minimum-jerk progress and its derivative for ``tau`` in [0, 1]."""
    t2 = tau * tau
    s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
    return s, ds


@dataclass(frozen=True)
class CartesianTrajectory:
    """Timed references for several control points, robot root frame.

    Attributes:
        times_s: instants of the via points, strictly increasing, shape (N,) [s].
        via_points_m: ``point name -> (N, 3)`` via points [m] (e.g. "hand", "mp", "elbow").
    """

    times_s: FloatArray
    via_points_m: Mapping[str, FloatArray]

    def __post_init__(self) -> None:
        t = np.array(self.times_s, dtype=float).reshape(-1)
        if len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise SceneError(f"times_s must hold >= 2 strictly increasing finite instants, got {t}")
        t.flags.writeable = False
        object.__setattr__(self, "times_s", t)
        pts: dict[str, FloatArray] = {}
        for name, arr in self.via_points_m.items():
            a = np.array(arr, dtype=float)
            if a.shape != (len(t), 3) or not np.all(np.isfinite(a)):
                raise SceneError(
                    f"via points of {name!r} have shape {a.shape}; need ({len(t)}, 3) finite"
                )
            a.flags.writeable = False
            pts[str(name)] = a
        if not pts:
            raise SceneError("a trajectory needs at least one control point")
        object.__setattr__(self, "via_points_m", pts)

    @property
    def point_names(self) -> tuple[str, ...]:
        """Names of the control points."""
        return tuple(self.via_points_m)

    @property
    def start_s(self) -> float:
        """First instant [s]."""
        return float(self.times_s[0])

    @property
    def end_s(self) -> float:
        """Last instant [s]; the trajectory rests at the goal afterwards."""
        return float(self.times_s[-1])

    @property
    def duration_s(self) -> float:
        """Length of the trajectory [s]."""
        return self.end_s - self.start_s

    def _locate(self, t_s: float) -> tuple[int, float, float]:
        t = self.times_s
        if not math.isfinite(t_s):
            raise SceneError(f"t_s={t_s} must be finite [s]")
        if t_s <= t[0]:
            return 0, 0.0, 0.0
        if t_s >= t[-1]:
            return len(t) - 2, 1.0, 0.0
        k = int(np.searchsorted(t, t_s, side="right")) - 1
        dt = float(t[k + 1] - t[k])
        s, ds = _min_jerk((t_s - float(t[k])) / dt)
        return k, s, ds / dt

    def sample(self, t_s: float) -> dict[str, FloatArray]:
        """Reference positions at time ``t_s`` [s]: ``point name -> p_root (3,)`` [m].

        Held at the first via point before :attr:`start_s` and at the last after :attr:`end_s`.
        """
        k, s, _ = self._locate(t_s)
        return {n: p[k] + s * (p[k + 1] - p[k]) for n, p in self.via_points_m.items()}

    def sample_velocity(self, t_s: float) -> dict[str, FloatArray]:
        """Reference velocities at ``t_s`` [s]: ``point name -> v_root (3,)`` [m/s]."""
        k, _, ds = self._locate(t_s)
        return {n: ds * (p[k + 1] - p[k]) for n, p in self.via_points_m.items()}


def trajectory_from_plan(
    plan: MultiPointPlan,
    peak_speed_m_s: float = 0.15,
    min_segment_s: float = 0.2,
    start_s: float = 0.0,
) -> CartesianTrajectory:
    """Time a successful plan so no control point exceeds ``peak_speed_m_s``.

    Each segment lasts ``max(min_segment_s, 1.875 · L / peak_speed_m_s)``, L the longest
    distance any control point travels on it (1.875 is the peak-to-mean speed ratio of
    a minimum-jerk profile).

    Args:
        plan: a SOLVED :class:`MultiPointPlan`.
        peak_speed_m_s: speed limit of every control point [m/s].
        min_segment_s: shortest segment [s].
        start_s: time of the first via point [s].

    Raises:
        PlanningError: the plan failed (it holds no via points).
        SceneError: a non-positive speed or duration.
    """
    if not plan.success:
        raise PlanningError(f"cannot time a failed plan ({plan.status.value}: {plan.message})")
    if not (peak_speed_m_s > 0 and math.isfinite(peak_speed_m_s)):
        raise SceneError(f"peak_speed_m_s={peak_speed_m_s} must be a positive speed [m/s]")
    if not (min_segment_s > 0 and math.isfinite(min_segment_s)):
        raise SceneError(f"min_segment_s={min_segment_s} must be a positive duration [s]")
    pts = plan.via_points
    seg = np.max(
        np.stack([np.linalg.norm(np.diff(p, axis=0), axis=1) for p in pts.values()]), axis=0
    )
    durations = np.maximum(min_segment_s, 1.875 * seg / peak_speed_m_s)
    times = start_s + np.concatenate([[0.0], np.cumsum(durations)])
    return CartesianTrajectory(times_s=times, via_points_m=pts)
