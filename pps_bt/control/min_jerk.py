"""A minimum-jerk filter on the commanded joint velocities (thesis §3.2.4).

Each period the filter plans, from its current velocity, acceleration and jerk
:math:`(v, \\dot v, \\ddot v)`, the minimum-jerk (quintic) transition to the new command
:math:`v^*` that arrives with zero acceleration and jerk after the trajectory time
:math:`T`, and moves one period :math:`T_S` along it (receding horizon). Because the
quintic's coefficients are linear in the boundary values, one step is the linear map

.. math::

    x_{k+1} = A x_k + B v^*_k, \\qquad x = (v, \\dot v, \\ddot v)

with :math:`A` (3, 3) and :math:`B` (3,) computed once from :math:`T` and :math:`T_S`. The
map is stable for :math:`T > 2 T_S` (spectral radius checked at construction) and reaches a
constant command with unit gain; its step response rises in about :math:`T` and overshoots
by about 1.6 %. The velocity can be overwritten after a
step (:meth:`MinJerkFilter.clamp`), so that clipping to the current bounds also resets
the filter's state (no wind-up).
"""

from __future__ import annotations

import numpy as np

from pps_bt.control.errors import ControllerConfigError

__all__ = ["MinJerkFilter", "min_jerk_matrices"]


def min_jerk_matrices(duration_s: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The one-period map ``(A, B)`` of the receding-horizon minimum-jerk filter.

    Args:
        duration_s: trajectory time :math:`T` of each planned transition [s].
        dt: control period :math:`T_S` [s].

    Returns:
        ``A`` (3, 3) and ``B`` (3,), acting on the state (velocity, its rate, its 2nd rate).
    """
    T = float(duration_s)
    # Quintic y(t) = sum c_k t^k with c0..c2 from the state; c3..c5 from y(T)=u, y'(T)=y''(T)=0.
    M = np.array([[T**3, T**4, T**5],
                  [3 * T**2, 4 * T**3, 5 * T**4],
                  [6 * T, 12 * T**2, 20 * T**3]])
    E = np.array([[t**k for k in range(6)] for t in [dt]])[0]
    Ed = np.array([k * dt ** (k - 1) if k > 0 else 0.0 for k in range(6)])
    Edd = np.array([k * (k - 1) * dt ** (k - 2) if k > 1 else 0.0 for k in range(6)])
    out = np.vstack([E, Ed, Edd])  # (3, 6): state at t = dt from coefficients

    def coeffs(x: np.ndarray, u: float) -> np.ndarray:
        c012 = np.array([x[0], x[1], x[2] / 2.0])
        lhs = np.array([u, 0.0, 0.0]) - np.array([
            c012 @ [1, T, T**2], c012 @ [0, 1, 2 * T], c012 @ [0, 0, 2]])
        return np.concatenate([c012, np.linalg.solve(M, lhs)])

    A = np.column_stack([out @ coeffs(e, 0.0) for e in np.eye(3)])
    B = out @ coeffs(np.zeros(3), 1.0)
    return A, B


class MinJerkFilter:
    """Per-joint minimum-jerk smoothing of a velocity command.

    Args:
        n: number of joints.
        dt: control period [s].
        duration_s: trajectory time :math:`T` [s] (larger: smoother, slower); must be
            > 2 dt.
    """

    def __init__(self, n: int, dt: float, duration_s: float) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ControllerConfigError(f"period dt must be > 0 [s], got {dt}")
        if not (np.isfinite(duration_s) and duration_s > 2 * dt):
            raise ControllerConfigError(
                f"min-jerk trajectory time {duration_s} s must exceed 2 periods ({2 * dt} s)")
        self.A, self.B = min_jerk_matrices(duration_s, dt)
        self._B_col = self.B[:, None]
        rho = float(np.max(np.abs(np.linalg.eigvals(self.A))))
        if rho >= 1.0:  # pragma: no cover - guarded by the duration check
            raise ControllerConfigError(f"min-jerk filter unstable (spectral radius {rho:.3f})")
        self.dt = float(dt)
        self.duration_s = float(duration_s)
        self._x: np.ndarray = np.zeros((3, n))

    @property
    def velocity(self) -> np.ndarray:
        """Current filtered velocity [rad/s], shape (n,) (a copy)."""
        return np.array(self._x[0], dtype=float)

    def reset(self, velocity: np.ndarray | None = None) -> None:
        """Restart at ``velocity`` [rad/s] (zeros if None) with zero rate and jerk."""
        self._x[:] = 0.0
        if velocity is not None:
            self._x[0] = velocity

    def step(self, command: np.ndarray) -> np.ndarray:
        """Advance one period toward ``command`` [rad/s], shape (n,); return the velocity."""
        self._x = self.A @ self._x + self._B_col * command  # B command^T, as np.outer
        return np.array(self._x[0], dtype=float)

    def override(self, velocity: np.ndarray) -> None:
        """Replace the filtered velocity [rad/s], shape (n,); changed joints restart at rest."""
        changed = np.abs(self._x[0] - velocity) > 1e-15
        self._x[0] = velocity
        self._x[1:, changed] = 0.0

    def clamp(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Clip the filtered velocity into ``[lower, upper]`` [rad/s]; reset the clipped joints.

        A clipped joint's rate and jerk are zeroed, so the filter restarts from the bound.

        Returns:
            The clipped velocity, shape (n,).
        """
        v = self._x[0]
        clipped = (v < lower) | (v > upper)
        if clipped.any():
            self._x[0] = np.clip(v, lower, upper)
            self._x[1:, clipped] = 0.0
        return np.array(self._x[0], dtype=float)
