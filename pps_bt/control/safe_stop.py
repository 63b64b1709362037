"""The answer when the QP has none: slow to a stop inside the bounds, never None or NaN.

Used when the step's QP is infeasible (the PPS bounds cross the position limits, a band
and an avoidance push disagree) or the solver fails. Each joint's velocity moves toward
zero by at most ``deceleration * dt`` and is clipped into the step's bounds; where those
bounds cross (no velocity meets them all), the joint-range part wins, so the arm never
leaves its position limits, and the nominal speed bound still caps the result.
"""

from __future__ import annotations

import numpy as np

__all__ = ["safe_stop_velocity"]


def safe_stop_velocity(
    previous: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    range_lower: np.ndarray,
    range_upper: np.ndarray,
    max_speed: np.ndarray,
    deceleration: float,
    dt: float,
) -> np.ndarray:
    """One period of a controlled stop.

    Args:
        previous: (n,) last commanded velocity [rad/s] (non-finite entries count as 0).
        lower: (n,) the step's lower bounds (position, velocity and PPS) [rad/s].
        upper: (n,) the step's upper bounds [rad/s].
        range_lower: (n,) lower bound from the joint range alone, ``(q_L - q) / dt`` [rad/s].
        range_upper: (n,) upper bound from the joint range alone [rad/s].
        max_speed: (n,) nominal speed bound :math:`V_U = -V_L` [rad/s].
        deceleration: largest speed change per second [rad/s²].
        dt: control period [s].

    Returns:
        (n,) finite velocity [rad/s], within ``[-max_speed, max_speed]``.
    """
    v = np.nan_to_num(np.asarray(previous, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    step = deceleration * dt
    v = v - np.clip(v, -step, step)
    lo = np.nan_to_num(np.asarray(lower, dtype=float), nan=-np.inf)
    up = np.nan_to_num(np.asarray(upper, dtype=float), nan=np.inf)
    crossed = lo > up
    lo = np.where(crossed, np.maximum(range_lower, -max_speed), lo)
    up = np.where(crossed, np.minimum(range_upper, max_speed), up)
    still = lo > up  # the joint is outside its range by more than one period at full speed
    lo = np.where(still, np.minimum(range_lower, max_speed), lo)
    up = np.where(still, lo, up)
    v = np.clip(v, lo, up)
    out: np.ndarray = np.clip(np.nan_to_num(v, nan=0.0), -max_speed, max_speed)
    return out
