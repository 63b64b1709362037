"""PPS and touch reshape the joint velocity bounds: Eq. (3.4)/(4.4) as a mink limit.

Each aggregated PPS locus or tactile super-contact :math:`(P_C, n_C, a)` on a link of the
arm pushes the velocity bounds of the joints proximal to that link (thesis §3.2.4, §4.2.5):

.. math::

    s = -J_C^\\top n_C \\, V_C \\, K \\, a, \\qquad
    \\begin{cases}
        \\dot q_{L,j} \\leftarrow \\min(V_{U,j}, s_j) & s_j \\ge 0 \\\\
        \\dot q_{U,j} \\leftarrow \\max(V_{L,j}, s_j) & s_j < 0
    \\end{cases}

:math:`J_C` is the (3, n) position Jacobian of the point :math:`P_C` on its link [m/rad],
:math:`n_C` the unit outward skin normal, :math:`V_C` the avoidance speed, :math:`K` the
input gain (tactile 3x visual) and :math:`a \\in [0, 1]` the activation. Raising the
lower bound of a joint above zero (or lowering the upper bound below zero) makes that
joint move so that the point recedes along :math:`-n_C`: active avoidance, proportional to
the threat and to how much each joint can move the point. Joints distal to the point's
link cannot move it and keep their bounds (their :math:`s_j` would be 0 and would
otherwise freeze them).

Several points reshape the same joint in turn, each only tightening. When two points
disagree (one asks joint j to move up at least :math:`s_j > 0`, another down at least
:math:`s_k < 0`) the bounds would cross; both then become their midpoint, the velocity
that misses both requests by the same amount. So lower <= upper always holds.

:math:`V_C` [rad/s] multiplies a lever arm :math:`J_C^\\top n_C` [m/rad], as in the iCub
``react-control`` module: the product is read as a joint speed [rad/s].
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import mink
import mujoco
import numpy as np

from pps_bt.control.control_model import chain_dofs
from pps_bt.control.errors import ControllerConfigError, UnknownFrameError

__all__ = ["AvoidancePoint", "VelocityBounds", "PPSLimit"]


class AvoidancePoint(Protocol):
    """What the limit reads from a PPS point (``pps_bt.pps.PPSPoint`` is one).

    Attributes:
        link: the robot link (MuJoCo body) the point lies on, e.g. ``"r_forearm"``.
        p_root: (3,) position :math:`P_C` in the robot root frame [m].
        n_root: (3,) unit outward skin normal :math:`n_C`, root frame.
        activation: :math:`a` in [0, 1].
        tactile: True for a skin super-contact (gain :math:`K_{tactile}`), False for visual.
    """

    @property
    def link(self) -> str: ...
    @property
    def p_root(self) -> np.ndarray: ...
    @property
    def n_root(self) -> np.ndarray: ...
    @property
    def activation(self) -> float: ...
    @property
    def tactile(self) -> bool: ...


def _ro(a: np.ndarray, dtype: type = float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class VelocityBounds:
    """Joint velocity bounds of the controlled joints after PPS reshaping.

    Attributes:
        lower: (n,) lower bounds [rad/s].
        upper: (n,) upper bounds [rad/s], ``lower <= upper`` element-wise.
        active: (n,) bool, True where some point changed the joint's nominal bounds.
    """

    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    active: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower", _ro(self.lower))
        object.__setattr__(self, "upper", _ro(self.upper))
        object.__setattr__(self, "active", _ro(self.active, bool))


class PPSLimit(mink.Limit):
    """Velocity bounds of the controlled joints reshaped by PPS and tactile points.

    Call :meth:`set_points` every control period with the current points; the limit is
    inactive (empty ``Constraint``) when no point has a positive activation.

    Args:
        model: the MuJoCo model the configuration runs on.
        joint_names: the controlled joints, in the order of the QP variables.
        max_speed: nominal bound :math:`V_U = -V_L` [rad/s], scalar or (n,).
        avoidance_speed: :math:`V_C` [rad/s] (published default 50 deg/s).
        visual_gain: :math:`K` for visual PPS points (published 0.5).
        tactile_gain: :math:`K` for tactile super-contacts (published 1.5, 3x visual).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        joint_names: Sequence[str],
        max_speed: float | Sequence[float] | np.ndarray,
        avoidance_speed: float = float(np.deg2rad(50.0)),
        visual_gain: float = 0.5,
        tactile_gain: float = 1.5,
    ) -> None:
        known = [model.joint(i).name for i in range(model.njnt)]
        for name in joint_names:
            if name not in known:
                raise UnknownFrameError(name, "joint", known)
        self.model = model
        self.joint_names = tuple(joint_names)
        self.dofs = np.array([model.joint(n).dofadr[0] for n in self.joint_names], dtype=int)
        v_max = np.broadcast_to(np.asarray(max_speed, dtype=float), self.dofs.shape).copy()
        if not (np.isfinite(v_max).all() and (v_max > 0).all()):
            raise ControllerConfigError(f"max_speed must be finite and > 0 [rad/s], got {v_max}")
        for name, value in (("avoidance_speed", avoidance_speed), ("visual_gain", visual_gain),
                            ("tactile_gain", tactile_gain)):
            if not (np.isfinite(value) and value >= 0):
                raise ControllerConfigError(f"{name} must be finite and >= 0, got {value}")
        self.v_upper = _ro(v_max)
        self.v_lower = _ro(-v_max)
        self.avoidance_speed = float(avoidance_speed)
        self.visual_gain = float(visual_gain)
        self.tactile_gain = float(tactile_gain)
        self._points: tuple[AvoidancePoint, ...] = ()
        self._nominal = VelocityBounds(self.v_lower, self.v_upper,
                                       np.zeros(len(self.dofs), dtype=bool))
        self.last_bounds = self._nominal
        """The bounds of the last :meth:`bounds` call (nominal after :meth:`set_points`)."""
        self._proximal: dict[str, np.ndarray] = {}
        self._bodies: dict[str, int] = {}
        self._P: np.ndarray = np.zeros((0, 3))
        self._N: np.ndarray = np.zeros((0, 3))
        self._scale: np.ndarray = np.zeros(0)
        self._prox: np.ndarray = np.zeros((0, len(self.dofs)), dtype=bool)
        self._body_ids: list[int] = []
        self._jac = np.zeros((3, model.nv))

    def set_points(self, points: Iterable[AvoidancePoint]) -> None:
        """Replace the PPS / tactile points that shape the bounds (those with a > 0 count).

        Raises:
            UnknownFrameError: a point's link is not a body of the model.
            ControllerConfigError: an activation outside [0, 1] or a non-finite vector.
        """
        pts = tuple(p for p in points if float(p.activation) > 0.0)
        self.last_bounds = self._nominal
        if not pts:
            self._points = pts
            return
        body_ids = [self._body_id(p.link) for p in pts]
        P = np.array([p.p_root for p in pts], dtype=float)
        N = np.array([p.n_root for p in pts], dtype=float)
        a = np.array([p.activation for p in pts], dtype=float)
        if not (np.isfinite(P).all() and np.isfinite(N).all()):
            links = [p.link for p in pts]
            raise ControllerConfigError(f"PPS points on {links}: p_root/n_root not finite")
        if not (np.isfinite(a).all() and (a <= 1.0).all()):
            raise ControllerConfigError(f"PPS point activations {a.tolist()} not in [0, 1]")
        gain = np.array([self.tactile_gain if p.tactile else self.visual_gain for p in pts])
        self._P, self._N = P, N
        self._scale = -self.avoidance_speed * gain * a
        self._body_ids = body_ids
        self._prox = np.array([self._proximal[p.link] for p in pts])
        self._points = pts

    @property
    def points(self) -> tuple[AvoidancePoint, ...]:
        """The points currently shaping the bounds."""
        return self._points

    def _proximal_mask(self, link: str) -> np.ndarray:
        mask = self._proximal.get(link)
        if mask is None:
            chain = chain_dofs(self.model, link)
            mask = np.array([int(d) in chain for d in self.dofs], dtype=bool)
            mask.setflags(write=False)
            self._proximal[link] = mask
        return mask

    def repulsion(self, data: mujoco.MjData, point: AvoidancePoint) -> np.ndarray:
        """The vector :math:`s = -J_C^T n_C V_C K a` of one point [rad/s], shape (n,).

        Needs kinematics (``mj_kinematics`` + ``mj_comPos``) up to date on ``data``.
        """
        body = self._body_id(point.link)
        mujoco.mj_jac(self.model, data, self._jac, None,
                      np.asarray(point.p_root, dtype=float), body)
        gain = self.tactile_gain if point.tactile else self.visual_gain
        n_C = np.asarray(point.n_root, dtype=float)
        s: np.ndarray = (n_C @ self._jac[:, self.dofs]) * (
            -self.avoidance_speed * gain * float(point.activation))
        return s

    def _body_id(self, link: str) -> int:
        bid = self._bodies.get(link)
        if bid is None:
            self._proximal_mask(link)  # validates the name
            bid = self._bodies[link] = int(self.model.body(link).id)
        return bid

    def bounds(self, data: mujoco.MjData) -> VelocityBounds:
        """Velocity bounds of the controlled joints under the current points.

        Args:
            data: MuJoCo data with kinematics up to date at the current configuration.

        Returns:
            The reshaped bounds; the nominal :math:`[V_L, V_U]` where no point acts.
        """
        k = len(self._points)
        if k == 0:
            self.last_bounds = self._nominal
            return self._nominal
        S = np.empty((k, len(self.dofs)))
        jac = self._jac
        for i in range(k):
            mujoco.mj_jac(self.model, data, jac, None, self._P[i], self._body_ids[i])
            S[i] = self._N[i] @ jac[:, self.dofs]
        S *= self._scale[:, None]
        prox = self._prox
        # each point only tightens: a raised lower bound min(V_U, s_j) where s_j >= 0, a
        # lowered upper bound max(V_L, s_j) where s_j < 0, on its proximal joints
        raise_to = np.where(prox & (S >= 0.0), np.minimum(self.v_upper, S), -np.inf)
        lower_to = np.where(prox & (S < 0.0), np.maximum(self.v_lower, S), np.inf)
        lower = np.maximum(self.v_lower, raise_to.max(axis=0))
        upper = np.minimum(self.v_upper, lower_to.min(axis=0))
        active = np.asarray(prox.any(axis=0), dtype=bool)
        crossed = lower > upper
        if crossed.any():
            mid = 0.5 * (lower[crossed] + upper[crossed])
            lower[crossed] = mid
            upper[crossed] = mid
        self.last_bounds = VelocityBounds(lower, upper, active)
        return self.last_bounds

    def velocity_box(
        self, configuration: mink.Configuration, dofs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The reshaped bounds as a box on the tangent indices ``dofs`` [rad/s].

        Same content as :meth:`compute_qp_inequalities` (±inf where no point acts); the
        controller's problem builder reads it directly instead of scanning rows.

        Returns:
            ``(lower, upper)``, each of shape ``(len(dofs),)``.
        """
        if not self._points:
            self.last_bounds = self._nominal
            inf = np.full(len(dofs), np.inf)
            return -inf, inf
        b = self.bounds(configuration.data)
        lo_own = np.where(b.active, b.lower, -np.inf)
        up_own = np.where(b.active, b.upper, np.inf)
        if np.array_equal(dofs, self.dofs):
            return lo_own, up_own
        lo = np.full(self.model.nv, -np.inf)
        up = np.full(self.model.nv, np.inf)
        lo[self.dofs] = lo_own
        up[self.dofs] = up_own
        return lo[dofs], up[dofs]

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """The reshaped bounds as ``G dq <= h`` over the model's tangent space.

        Args:
            configuration: robot configuration (kinematics up to date).
            dt: control period [s]; the bounds on dq are ``dt`` times those on q̇.

        Returns:
            Rows ``+e_j dq <= dt upper_j`` and ``-e_j dq <= -dt lower_j`` for each joint
            whose bounds a point changed, shape (2k, nv); empty when no point acts.
        """
        if not self._points:
            return mink.Constraint()
        b = self.bounds(configuration.data)
        idx = np.flatnonzero(b.active)
        if idx.size == 0:
            return mink.Constraint()
        P = np.zeros((idx.size, self.model.nv))
        P[np.arange(idx.size), self.dofs[idx]] = 1.0
        G = np.vstack([P, -P])
        h = np.concatenate([dt * b.upper[idx], -dt * b.lower[idx]])
        return mink.Constraint(G=G, h=h)
