"""Multiple-target reaching (Eq. 5.2): extra control points held within tolerance bands.

Besides the hand, which tracks its target through the objective, Eq. (5.2) of the thesis
(§5.2.4) keeps other control points :math:`C_k` (the elbow, the forearm midpoint) within a
distance :math:`e_{U,k}` of their own references with a hard constraint on the one-step
prediction:

.. math::

    \\| x_{d,k} - (\\bar x_k + T_S J_{C,k} \\dot q) \\| \\le e_{U,k}

A QP takes linear constraints only, so the ball is replaced by the polytope of
:data:`BAND_DIRECTIONS` (6 axis and 8 diagonal faces) *inscribed* in it: a solution that
meets the polytope meets Eq. (5.2). The lower band :math:`e_{L,k}` of the thesis is 0 here
(a positive lower band is non-convex). A point outside its band (after a new reference, or
pushed out by avoidance) is not asked to get back within one period, which could be
infeasible; each face then only forbids moving farther out:

.. math::

    n_i^\\top J_{C,k} \\Delta q \\le \\max(r_k - n_i^\\top(\\bar x_k - x_{d,k}), 0)

so :math:`\\Delta q = 0` always satisfies the bands and they alone never make the QP
infeasible.

A band only stops a point from drifting farther out; nothing in it pulls the point back
to its reference, so a point the hand's task does not move settles near its band's edge.
Where the references belong to one rigid arm (a planner's joint path), the same points
can also be tracked softly in the objective (:func:`point_task_rows`), in the residual
form of the hand's task with a lighter weight :math:`w_k`:

.. math::

    \\min \\; \\| w_k (T_S J_{C,k} \\dot q - g (x_{d,k} - \\bar x_k)) \\|^2
"""

from __future__ import annotations

from collections.abc import Mapping

import mink
import mujoco
import numpy as np

from pps_bt.control.control_model import CONTROL_POINTS, point_jacobian, point_position, point_sites
from pps_bt.control.errors import TargetError, UnknownFrameError
from pps_bt.robot import Side

__all__ = ["BAND_DIRECTIONS", "INSCRIBED_FACE_RATIO", "ToleranceBandLimit", "point_task_rows"]


def _directions() -> np.ndarray:
    axes = np.vstack([np.eye(3), -np.eye(3)])
    signs = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], dtype=float)
    d = np.vstack([axes, signs / np.sqrt(3.0)])
    d.setflags(write=False)
    return d


BAND_DIRECTIONS: np.ndarray = _directions()
"""(14, 3) unit face normals of the band polytope."""


def _inscribed_ratio() -> float:
    # The polytope {x : n_i . x <= 1} reaches farthest at its vertices; scaling the faces by
    # 1 / (that distance) puts every vertex on the unit sphere. Vertices of the truncated
    # cube-octahedron family: solve each triple of faces, keep the feasible ones.
    n = BAND_DIRECTIONS
    best = 0.0
    for i in range(len(n)):
        for j in range(i + 1, len(n)):
            for k in range(j + 1, len(n)):
                A = n[[i, j, k]]
                if abs(np.linalg.det(A)) < 1e-9:
                    continue
                x = np.linalg.solve(A, np.ones(3))
                if (n @ x <= 1.0 + 1e-9).all():
                    best = max(best, float(np.linalg.norm(x)))
    return 1.0 / best


INSCRIBED_FACE_RATIO: float = _inscribed_ratio()
"""Face distance / radius of the polytope inscribed in a unit ball (≈ 0.81)."""


class ToleranceBandLimit(mink.Limit):
    """Hard tolerance bands on control points other than the hand (Eq. 5.2), as a mink limit.

    Args:
        model: the controller's model (:func:`~pps_bt.control.control_model.control_model`).
        side: the arm.
        dof_mask: (nv,) bool, True for the controlled DoFs (others are frozen; their
            Jacobian columns are zeroed so the rows only involve the QP variables).
    """

    def __init__(self, model: mujoco.MjModel, side: Side, dof_mask: np.ndarray) -> None:
        self.model = model
        self.side: Side = side
        self.dof_mask = np.asarray(dof_mask, dtype=bool)
        self._sites = {p: point_sites(model, side, p) for p in CONTROL_POINTS if p != "hand"}
        self._bands: dict[str, tuple[np.ndarray, float]] = {}

    def set_bands(
        self, references: Mapping[str, np.ndarray], radius_m: Mapping[str, float]
    ) -> None:
        """Set the references :math:`x_{d,k}` [m] and band radii :math:`e_{U,k}` [m].

        Only points present in both maps get a band; the hand is tracked by the objective.

        Raises:
            UnknownFrameError: a name is not one of the band points (``mp``, ``elbow``).
            TargetError: a reference is not a finite (3,) vector or a radius is not > 0.
        """
        bands: dict[str, tuple[np.ndarray, float]] = {}
        for name, r in radius_m.items():
            if name not in self._sites:
                raise UnknownFrameError(name, "band control point", tuple(self._sites))
            if not (np.isfinite(r) and r > 0):
                raise TargetError(f"tolerance band of {name!r} must be > 0 [m], got {r}")
            if name not in references:
                continue
            p = np.asarray(references[name], dtype=float)
            if p.shape != (3,) or not np.isfinite(p).all():
                raise TargetError(
                    f"reference of {name!r} must be a finite (3,) vector [m], got {p}")
            bands[name] = (p, float(r))
        self._bands = bands

    @property
    def bands(self) -> dict[str, tuple[np.ndarray, float]]:
        """``name -> (reference (3,) [m], radius [m])`` of the active bands."""
        return dict(self._bands)

    def errors(self, data: mujoco.MjData) -> dict[str, float]:
        """Distance of each banded point from its reference [m] at the current configuration."""
        return {name: float(np.linalg.norm(point_position(data, self._sites[name]) - ref))
                for name, (ref, _) in self._bands.items()}

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """Face rows of every band, shape (14 k, nv); empty without bands.

        Args:
            configuration: robot configuration (kinematics up to date).
            dt: control period [s] (unused: the rows bound the displacement dq directly).
        """
        del dt
        if not self._bands:
            return mink.Constraint()
        G_list: list[np.ndarray] = []
        h_list: list[np.ndarray] = []
        data = configuration.data
        for name, (ref, radius) in self._bands.items():
            sites = self._sites[name]
            J = point_jacobian(self.model, data, sites)
            J[:, ~self.dof_mask] = 0.0
            offset = point_position(data, sites) - ref
            G_list.append(BAND_DIRECTIONS @ J)
            h_list.append(np.maximum(radius * INSCRIBED_FACE_RATIO - BAND_DIRECTIONS @ offset, 0.0))
        return mink.Constraint(G=np.vstack(G_list), h=np.concatenate(h_list))


def point_task_rows(model: mujoco.MjModel, data: mujoco.MjData, side: Side,
                    references: Mapping[str, np.ndarray], costs: Mapping[str, float],
                    dofs: np.ndarray, dt: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Objective rows pulling control points towards their references (soft Eq. 5.2).

    Args:
        model: the controller's model.
        data: its data, kinematics up to date (``mink.Configuration.update``).
        side: the arm.
        references: ``name -> (3,)`` reference [m] per point (``mp``, ``elbow``), root frame.
        costs: ``name -> w_k`` [1/m]; points with a cost of 0 or without a reference add
            no rows.
        dofs: (n,) the controlled DoF indices (the QP's variables, in order).
        dt: control period :math:`T_S` [s].
        gain: share of the error one step asks to remove (the hand task's gain).

    Returns:
        ``(W (3 k, n), b (3 k,))``: rows of ``‖W v − b‖²`` in the joint velocities v [rad/s].

    Raises:
        UnknownFrameError: a name is not one of the arm's control points other than the hand.
    """
    W_rows: list[np.ndarray] = []
    b_rows: list[np.ndarray] = []
    for name, w in costs.items():
        if name not in CONTROL_POINTS or name == "hand":
            raise UnknownFrameError(name, "tracked control point",
                                    [p for p in CONTROL_POINTS if p != "hand"])
        if w <= 0.0 or name not in references:
            continue
        sites = point_sites(model, side, name)
        J = point_jacobian(model, data, sites)[:, dofs]
        W_rows.append(w * dt * J)
        b_rows.append(w * gain * (np.asarray(references[name], dtype=float)
                                  - point_position(data, sites)))
    if not W_rows:
        return np.zeros((0, len(dofs))), np.zeros(0)
    return np.vstack(W_rows), np.concatenate(b_rows)
