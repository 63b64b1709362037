"""Velocities become position-direct commands: q_ref ← q_ref + T_S q̇, inside the joint range.

The iCub's low-level servos take position references; the controller integrates its
velocity command into them (thesis §3.2.4). Integrating the previous *reference* (not the
measured position) keeps the servo's steady-state lag from eating the motion; if the
reference runs away from the measured joint by more than ``max_lag`` (the arm was
blocked or pushed), it restarts from the measurement.
"""

from __future__ import annotations

import numpy as np

from pps_bt.control.errors import ControllerConfigError

__all__ = ["PositionIntegrator"]


class PositionIntegrator:
    """Integrates joint velocities into position references for n joints.

    Args:
        lower: (n,) joint range lower limits [rad].
        upper: (n,) joint range upper limits [rad].
        dt: control period [s].
        max_lag: largest reference-measurement gap before re-synchronising [rad].
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, dt: float, max_lag: float) -> None:
        if not (np.isfinite(max_lag) and max_lag > 0):
            raise ControllerConfigError(f"max_lag must be > 0 [rad], got {max_lag}")
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.dt = float(dt)
        self.max_lag = float(max_lag)
        self._q_ref: np.ndarray | None = None

    @property
    def reference(self) -> np.ndarray | None:
        """Current position reference [rad], shape (n,), or None before the first step."""
        return None if self._q_ref is None else self._q_ref.copy()

    def reset(self, q: np.ndarray) -> None:
        """Start the reference at ``q`` [rad] (clipped into the range)."""
        self._q_ref = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def step(self, velocity: np.ndarray, q_measured: np.ndarray) -> np.ndarray:
        """Advance the reference by one period of ``velocity`` [rad/s]; return it [rad]."""
        if self._q_ref is None or np.abs(self._q_ref - q_measured).max() > self.max_lag:
            self._q_ref = np.asarray(q_measured, dtype=float).copy()
        # np.clip's bounds, without its wrapper's cost (the command is finite)
        self._q_ref = np.minimum(np.maximum(
            self._q_ref + self.dt * np.asarray(velocity, dtype=float), self.lower), self.upper)
        return self._q_ref.copy()
