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

from pps_bt.planning.arm_model import ArmModel, arm_model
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
        joints_rad: the arm's joint angles at the via points, (N, dof) [rad], or None; when
            given (with ``arm``), the trajectory moves linearly in joint space between via
            points and :meth:`sample` gives the forward kinematics of hand, mp and elbow:
            references a rigid arm can follow exactly.
        arm: the kinematics for ``joints_rad``.
    """

    times_s: FloatArray
    via_points_m: Mapping[str, FloatArray]
    joints_rad: FloatArray | None = None
    arm: ArmModel | None = None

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
        if self.joints_rad is not None:
            q = np.array(self.joints_rad, dtype=float)
            if q.ndim != 2 or len(q) != len(t) or not np.all(np.isfinite(q)):
                raise SceneError(f"joints_rad has shape {q.shape}; need ({len(t)}, dof) finite")
            q.flags.writeable = False
            object.__setattr__(self, "joints_rad", q)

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
        if self.joints_rad is not None and self.arm is not None:
            q = self.joints_rad[k] + s * (self.joints_rad[k + 1] - self.joints_rad[k])
            p = self.arm.control_points(q)
            return {n: p[n] for n in self.via_points_m}
        return {n: p[k] + s * (p[k + 1] - p[k]) for n, p in self.via_points_m.items()}

    def sample_joints(self, t_s: float) -> FloatArray | None:
        """The arm's joint angles at ``t_s`` [rad] (None without ``joints_rad``)."""
        if self.joints_rad is None:
            return None
        k, s, _ = self._locate(t_s)
        return np.asarray(self.joints_rad[k] + s * (self.joints_rad[k + 1] - self.joints_rad[k]))

    def sample_velocity(self, t_s: float) -> dict[str, FloatArray]:
        """Reference velocities at ``t_s`` [s]: ``point name -> v_root (3,)`` [m/s]."""
        k, _, ds = self._locate(t_s)
        return {n: ds * (p[k + 1] - p[k]) for n, p in self.via_points_m.items()}


def trajectory_from_plan(
    plan: MultiPointPlan,
    peak_speed_m_s: float = 0.15,
    min_segment_s: float = 0.2,
    start_s: float = 0.0,
    arm: ArmModel | None = None,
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
        arm: kinematics of a plan with joint via points (``plan.q_rad``); the right arm's
            if None.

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
    if len(plan.q_rad):
        model = arm_model("right", plan.q_rad.shape[1] == 10) if arm is None else arm
        seg = np.array([_arc_length(model, a, b) for a, b in zip(plan.q_rad[:-1], plan.q_rad[1:],
                                                                  strict=True)])
    else:
        model = None
        seg = np.max(
            np.stack([np.linalg.norm(np.diff(p, axis=0), axis=1) for p in pts.values()]), axis=0
        )
    durations = np.maximum(min_segment_s, 1.875 * seg / peak_speed_m_s)
    times = start_s + np.concatenate([[0.0], np.cumsum(durations)])
    if model is None:
        return CartesianTrajectory(times_s=times, via_points_m=pts)
    return CartesianTrajectory(times_s=times, via_points_m=pts, joints_rad=plan.q_rad, arm=model)


def _arc_length(model: ArmModel, q_a: FloatArray, q_b: FloatArray) -> float:
    """Longest path any of hand, elbow, wrist travels on the joint motion ``q_a → q_b`` [m]."""
    p = model.dense_points(np.stack([q_a, q_b]))[:, 1:]
    return float(np.max(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=2), axis=0)))
