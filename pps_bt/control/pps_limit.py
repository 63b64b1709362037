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
otherwise freeze them); so do proximal joints whose lever arm on the point is zero
(:math:`|s_j| \\le` :data:`ZERO_REPULSION`, 1e-12 rad/s: a point on the joint's axis, or
a normal along it), where the rule would otherwise close half of the joint's range on the
sign of a rounding error.

Several points reshape the same joint in turn, each only tightening. When two points
disagree (one asks joint j to move up at least :math:`s_j > 0`, another down at least
:math:`s_k < 0`) the bounds would cross; both then become their midpoint, the velocity
that misses both requests by the same amount. So lower <= upper always holds.
Given the joint ranges (``range_gain``, ``dt``), a push never asks a joint to pass its
limit within the period: the bound stops at what the position limit allows, so a joint
pinned at its limit holds still while the others retreat, instead of the step becoming
infeasible (a safe stop of the whole arm).

:math:`V_C` [rad/s] multiplies a lever arm :math:`J_C^\\top n_C` [m/rad], as in the iCub
``react-control`` module: the product is read as a joint speed [rad/s].

That published rule moves the point itself at :math:`\\|J_C^\\top n_C\\|^2 V_C K a` [m/s]:
with the iCub's lever arms (0.1-0.3 m) and the published gains a few centimetres per
second, slower than a person leans in (measured: ``pps-bt experiment head-speed-sweep``,
docs/control.md). The ``"normalised"`` rule keeps the direction and divides by the squared
lever arm,

.. math::

    s = -\\frac{J_C^\\top n_C}{\\max(\\|J_C^\\top n_C\\|^2, \\ell^2)} \\, V_C \\, K \\, a,

the least-norm joint velocity that moves :math:`P_C` away along :math:`n_C` at
:math:`V_C K a` [m/s] (then :math:`V_C` is a Cartesian speed and the units agree);
:math:`\\ell` (5 cm) only keeps a point the arm can barely move from asking for infinite
speed. For visual points it replaces :math:`a` by :math:`(a - a_0)/(1 - a_0)` with
:math:`a_0 = 0.2`: zero at the thesis' trigger and negative below it, where
:math:`s` becomes a cap on the approach instead of a push (see ``activation_floor``).

Which side of a joint's range a point bounds is the side on which the joint moves the
point toward the stimulus (lever :math:`(J_C^\\top n_C)_j > 0`: the upper bound becomes
:math:`\\max(V_L, s_j)`; otherwise the lower bound becomes :math:`\\min(V_U, s_j)`).
For a push (:math:`s_j` opposite to the lever) that is the rule above; for an approach cap
it limits the joint's speed toward the stimulus to :math:`|s_j|`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, cast

import mink
import mujoco
import numba
import numpy as np

from pps_bt.arrays import readonly as _ro
from pps_bt.control.control_model import chain_dofs
from pps_bt.control.errors import ControllerConfigError, UnknownFrameError

__all__ = ["AVOIDANCE_RULES", "AvoidancePoint", "AvoidanceRule", "VelocityBounds", "PPSLimit",
           "ZERO_REPULSION"]

AvoidanceRule = Literal["published", "normalised"]
AVOIDANCE_RULES: tuple[AvoidanceRule, ...] = ("published", "normalised")
"""The repulsion rules :class:`PPSLimit` knows (see the module docstring)."""

ZERO_REPULSION = 1e-12
"""|s_j| [rad/s] at or below which a point leaves joint j's bounds alone: the joint cannot
move the point along its normal (a zero lever arm, e.g. a point on the joint's axis), and
the sign of a rounding-level s_j would otherwise decide which half of the joint's range
is closed (see the module docstring)."""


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


def _levi_civita() -> np.ndarray:
    eps = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[i, j, k], eps[j, i, k] = 1.0, -1.0
    eps.setflags(write=False)
    return eps.reshape(9, 3)


_EPS = _levi_civita()
"""(9, 3) Levi-Civita symbol, rows (i, j), column k: ``(a × b)_k = Σ ε_ijk a_i b_j``."""


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (k, 3) arrays (as ``np.cross``, in three array calls:
    ``np.cross`` costs ~40 µs of Python on this machine for 10 rows)."""
    out: np.ndarray = (a[:, :, None] * b[:, None, :]).reshape(-1, 9) @ _EPS
    return out


def _trusted_bounds(lower: np.ndarray, upper: np.ndarray, active: np.ndarray) -> VelocityBounds:
    """A :class:`VelocityBounds` of fresh arrays the limit just computed (no copies)."""
    lower.setflags(write=False)
    upper.setflags(write=False)
    b = object.__new__(VelocityBounds)
    object.__setattr__(b, "lower", lower)
    object.__setattr__(b, "upper", upper)
    object.__setattr__(b, "active", active)
    return b


def _bounds_loop(points: np.ndarray, joints: np.ndarray, xaxis: np.ndarray,
                 xanchor: np.ndarray, qpos: np.ndarray) -> np.ndarray:
    """The bounds rule of the module docstring for hinge joints, in plain loops.

    A hinge's Jacobian column on a point is ``a × (P - x)`` (axis ``a``, anchor ``x``),
    so its lever arm along the normal is ``n · (a × (P - x)) = a · (P × n) - (a × x) · n``:
    with ``P × n`` precomputed per point, a handful of multiply-adds per (point, joint).

    Args:
        points: (k, 8 + n) rows ``[P × n (3), n (3), -V_C K a, floor, proximal mask (n, 0/1)]``
            where ``floor`` is 0 for the published rule and, for the lever-normalised rule,
            the floor [m²] under ``‖J_Cᵀ n‖²`` (then ``V_C`` is a speed [m/s]).
        joints: (7, n) rows ``[joint id, V_L, V_U, qpos address, q_L, q_U, g / T_S]`` of
            the controlled joints (±1e300 for q_L, q_U when the range is not enforced).
        xaxis: (njnt, 3) joint axes, root frame (``MjData.xaxis``).
        xanchor: (njnt, 3) joint anchors [m], root frame (``MjData.xanchor``).
        qpos: (nq,) joint positions [rad] (``MjData.qpos``).

    Returns:
        (2, n): lower and upper bounds [rad/s].
    """
    k, n = points.shape[0], joints.shape[1]
    lever = np.zeros((k, n))
    for j in range(n):
        jid = int(joints[0, j])
        ax, ay, az = xaxis[jid, 0], xaxis[jid, 1], xaxis[jid, 2]
        px, py, pz = xanchor[jid, 0], xanchor[jid, 1], xanchor[jid, 2]
        mx, my, mz = ay * pz - az * py, az * px - ax * pz, ax * py - ay * px  # a × x
        for i in range(k):
            if points[i, 8 + j] == 0.0:
                continue
            lever[i, j] = ((ax * points[i, 0] + ay * points[i, 1] + az * points[i, 2])
                           - (mx * points[i, 3] + my * points[i, 4] + mz * points[i, 5]))
    scale = np.empty(k)
    for i in range(k):
        scale[i] = points[i, 6]
        if points[i, 7] > 0.0:
            norm2 = 0.0
            for j in range(n):
                norm2 += lever[i, j] * lever[i, j]
            scale[i] /= max(norm2, points[i, 7])
    out = np.empty((2, n))
    for j in range(n):
        v_lower, v_upper = joints[1, j], joints[2, j]
        lower, upper = v_lower, v_upper
        for i in range(k):
            if points[i, 8 + j] == 0.0:
                continue
            s = scale[i] * lever[i, j]
            if abs(s) <= ZERO_REPULSION:
                continue
            # bound the side on which the joint moves the point toward the stimulus
            if lever[i, j] > 0.0:
                upper = min(upper, max(v_lower, s))
            else:
                lower = max(lower, min(v_upper, s))
        if lower > upper:  # two points disagree: both meet at the midpoint
            lower = upper = 0.5 * (lower + upper)
        # the joint's range wins over a push: at most what the position limit allows
        q = qpos[int(joints[3, j])]
        lower = max(min(lower, joints[6, j] * (joints[5, j] - q)), v_lower)
        upper = min(max(upper, joints[6, j] * (joints[4, j] - q)), v_upper)
        out[0, j] = lower
        out[1, j] = upper
    return out


def _compile_bounds_loop() -> Callable[..., np.ndarray]:
    """``_bounds_loop`` compiled for its one argument signature, cached on disk when
    numba can (else compiled in memory: a second at start-up, nothing else changes)."""
    ro2 = numba.types.Array(numba.types.float64, 2, "C", readonly=True)
    rw2 = numba.types.Array(numba.types.float64, 2, "C")
    rw1 = numba.types.Array(numba.types.float64, 1, "C")
    sig = [(ro2, ro2, rw2, rw2, rw1)]
    try:
        fn: Callable[..., np.ndarray] = numba.njit(sig, cache=True)(_bounds_loop)
    except Exception:  # noqa: BLE001 - an unusable cache: the same compile without it
        fn = numba.njit(sig, cache=False)(_bounds_loop)
    return fn


_bounds_compiled = _compile_bounds_loop()


class PPSLimit(mink.Limit):
    """Velocity bounds of the controlled joints reshaped by PPS and tactile points.

    Call :meth:`set_points` every control period with the current points; the limit is
    inactive (empty ``Constraint``) when no point has a positive activation.

    Args:
        model: the MuJoCo model the configuration runs on.
        joint_names: the controlled joints, in the order of the QP variables.
        max_speed: nominal bound :math:`V_U = -V_L` [rad/s], scalar or (n,).
        avoidance_speed: :math:`V_C`: with ``rule="published"`` a joint speed per unit
            lever arm [rad/s] (published default 50 deg/s); with ``rule="normalised"`` the
            retreat speed of the point along its normal at :math:`K a = 1` [m/s].
        visual_gain: :math:`K` for visual PPS points (published 0.5).
        tactile_gain: :math:`K` for tactile super-contacts (published 1.5, 3x visual).
        rule: ``"published"``: :math:`s = -J_C^T n_C V_C K a` as in react-control;
            ``"normalised"``: the same direction divided by
            :math:`\\max(\\|J_C^T n_C\\|^2, \\ell^2)`, the least-norm joint velocity that
            moves the point away along :math:`n_C` at :math:`V_C K a` [m/s] (see the
            module docstring).
        lever_floor: :math:`\\ell` [m], the smallest lever arm the normalised rule divides
            by (a point the arm can barely move gets saturated bounds, not infinite ones).
        activation_floor: :math:`a_0` (0.2, the thesis' trigger) of the normalised rule
            for visual points: the point must recede at :math:`V_C K (a - a_0) / (1 -
            a_0)` [m/s]; below :math:`a_0` the same line turns negative and caps how fast
            it may approach (points with :math:`0 < a < a_0` reach the limit when the PPS
            threshold is set below :math:`a_0`). The law is continuous through
            :math:`a_0`, so the arm settles at the edge of the PPS instead of being kicked
            away and pulled back at full speed each period. Tactile points keep
            :math:`a` (any touch pushes).
        range_gain: with ``dt``, keep every push inside the joint's range: a bound is
            moved no further than ``range_gain * (q_limit - q) / dt`` (mink's
            ConfigurationLimit with the same gain), so a joint the rule pushes against
            its limit stops there and the step stays feasible; None: not enforced here.
        dt: control period [s] for ``range_gain``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        joint_names: Sequence[str],
        max_speed: float | Sequence[float] | np.ndarray,
        avoidance_speed: float = float(np.deg2rad(50.0)),
        visual_gain: float = 0.5,
        tactile_gain: float = 1.5,
        rule: AvoidanceRule = "published",
        lever_floor: float = 0.05,
        activation_floor: float = 0.2,
        range_gain: float | None = None,
        dt: float | None = None,
    ) -> None:
        if rule not in AVOIDANCE_RULES:
            raise ControllerConfigError(
                f"avoidance rule {rule!r} unknown: use one of {list(AVOIDANCE_RULES)}")
        if (range_gain is None) != (dt is None) or (range_gain is not None and not (
                np.isfinite(range_gain) and 0 < range_gain <= 1 and dt is not None
                and np.isfinite(dt) and dt > 0)):
            raise ControllerConfigError(
                f"range_gain={range_gain} and dt={dt}: give both (gain in (0, 1], dt > 0 [s]) "
                "to keep pushes inside the joint ranges, or neither")
        if not (np.isfinite(activation_floor) and 0.0 <= activation_floor < 1.0):
            raise ControllerConfigError(
                f"activation_floor must lie in [0, 1), got {activation_floor}")
        if not (np.isfinite(lever_floor) and lever_floor > 0):
            raise ControllerConfigError(f"lever_floor must be a length > 0 [m], got {lever_floor}")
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
        self.rule: AvoidanceRule = rule
        self.lever_floor = float(lever_floor)
        self._floor = self.lever_floor ** 2 if rule == "normalised" else 0.0
        self.activation_floor = float(activation_floor)
        self._points: Sequence[AvoidancePoint] = ()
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
        # Every controlled joint a hinge: a point's Jacobian column is axis × (P - anchor)
        # and the whole (k, n) repulsion matrix is two small products (see _lever_arms).
        jnt = model.dof_jntid[self.dofs]
        self._jnt_ids = np.asarray(jnt, dtype=int)
        self._hinges = bool((model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_HINGE).all())
        self._packed: np.ndarray = np.zeros((0, 8 + len(self.dofs)))
        if range_gain is not None and dt is not None:
            rng = model.jnt_range[self._jnt_ids]
            q_lo, q_hi, per_s = rng[:, 0], rng[:, 1], float(range_gain) / float(dt)
        else:
            q_lo, q_hi, per_s = np.full(len(self.dofs), -1e300), np.full(len(self.dofs), 1e300), 1.0
        joints = np.array([self._jnt_ids, self.v_lower, self.v_upper,
                           model.jnt_qposadr[self._jnt_ids], q_lo, q_hi,
                           np.full(len(self.dofs), per_s)], dtype=float)
        joints.setflags(write=False)
        self._joints = joints
        self._active: np.ndarray = np.zeros(len(self.dofs), dtype=bool)

    def _admit(self, points: Iterable[AvoidancePoint], rows: list[float] | None
               ) -> tuple[list[AvoidancePoint], list[float], list[int], list[np.ndarray]]:
        """The points with a > 0, checked in order (NaN or > 1 activation, unknown link),
        with their activations, body ids and proximal masks; with ``rows``, each kept
        point's ``[p_root, n_root, a, tactile]`` is appended to it (8 floats)."""
        pts_list: list[AvoidancePoint] = []
        acts: list[float] = []
        body_ids: list[int] = []
        prox: list[np.ndarray] = []
        bodies, proximal = self._bodies, self._proximal
        for p in points:
            a = float(p.activation)
            if not a > 0.0:
                if a != a:  # NaN
                    raise ControllerConfigError(f"PPS point activation on {p.link} is NaN")
                continue
            if a > 1.0:
                raise ControllerConfigError(f"PPS point activation {a} on {p.link} not in [0, 1]")
            link = p.link
            bid = bodies.get(link)
            if bid is None:
                bid = self._body_id(link)  # validates the name, caches the mask
            pts_list.append(p)
            acts.append(a)
            body_ids.append(bid)
            prox.append(proximal[link])
            if rows is not None:
                try:
                    rows += p.p_root.tolist()
                    rows += p.n_root.tolist()
                except AttributeError:  # not arrays: the protocol allows any (3,) vector
                    rows += np.asarray(p.p_root, dtype=float).tolist()
                    rows += np.asarray(p.n_root, dtype=float).tolist()
                rows.append(a)
                rows.append(1.0 if p.tactile else 0.0)
        return pts_list, acts, body_ids, prox

    def set_points(self, points: Iterable[AvoidancePoint]) -> None:
        """Replace the PPS / tactile points that shape the bounds (those with a > 0 count).

        Raises:
            UnknownFrameError: a point's link is not a body of the model.
            ControllerConfigError: an activation outside [0, 1] or a non-finite vector.
        """
        pts_list, acts, body_ids, prox = self._admit(points, None)
        tactile_gain, visual_gain = self.tactile_gain, self.visual_gain
        gains = [tactile_gain if p.tactile else visual_gain for p in pts_list]
        pts = tuple(pts_list)
        self.last_bounds = self._nominal
        if not pts:
            self._points = pts
            return
        P = np.array([p.p_root for p in pts], dtype=float)
        N = np.array([p.n_root for p in pts], dtype=float)
        if not math.isfinite(float(P.sum() + N.sum())):
            links = [p.link for p in pts]
            raise ControllerConfigError(f"PPS points on {links}: p_root/n_root not finite")
        self._P, self._N = P, N
        drive = np.array(acts)
        if self.rule == "normalised":
            visual = ~np.array([p.tactile for p in pts], dtype=bool)
            a0 = self.activation_floor
            drive[visual] = (drive[visual] - a0) / (1.0 - a0)  # < 0: approach cap
        self._scale = (-self.avoidance_speed * np.array(gains)) * drive
        self._body_ids = body_ids
        self._prox = np.array(prox)
        self._active = np.asarray(self._prox.any(axis=0), dtype=bool)
        self._active.setflags(write=False)
        packed = np.empty((len(pts), 8 + len(self.dofs)))
        packed[:, 0:3] = _cross(P, N)
        packed[:, 3:6] = N
        packed[:, 6] = self._scale
        packed[:, 7] = self._floor
        packed[:, 8:] = self._prox
        packed.setflags(write=False)
        self._packed = packed
        self._points = pts

    @property
    def points(self) -> Sequence[AvoidancePoint]:
        """The points currently shaping the bounds (a tuple, or the read-only packed
        ``pps_bt.pps.PPSPoints`` they came in as)."""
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
        """The vector :math:`s = -J_C^T n_C V_C K a` of one point [rad/s], shape (n,)
        (divided by :math:`\\max(\\|J_C^T n_C\\|^2, \\ell^2)` under the normalised rule).

        Needs kinematics (``mj_kinematics`` + ``mj_comPos``) up to date on ``data``.
        """
        gain = self.tactile_gain if point.tactile else self.visual_gain
        lever = self._lever(data, point)
        a = float(point.activation)
        if self.rule == "normalised" and not point.tactile:
            a = (a - self.activation_floor) / (1.0 - self.activation_floor)
        scale = -self.avoidance_speed * gain * a
        if self.rule == "normalised":
            scale /= max(float(lever @ lever), self._floor)
        s: np.ndarray = lever * scale
        return s

    def _lever(self, data: mujoco.MjData, point: AvoidancePoint) -> np.ndarray:
        """:math:`J_C^T n_C` of one point [m/rad], shape (n,): how fast each controlled
        joint moves the point along its normal (toward the stimulus when positive)."""
        body = self._body_id(point.link)
        mujoco.mj_jac(self.model, data, self._jac, None,
                      np.asarray(point.p_root, dtype=float), body)
        lever: np.ndarray = np.asarray(point.n_root, dtype=float) @ self._jac[:, self.dofs]
        return lever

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
        if not self._points:
            self.last_bounds = self._nominal
            return self._nominal
        if not self._hinges:
            self.last_bounds = self.reference_bounds(data)
            return self.last_bounds
        out = _bounds_compiled(self._packed, self._joints, data.xaxis, data.xanchor, data.qpos)
        self.last_bounds = _trusted_bounds(out[0], out[1], self._active)
        return self.last_bounds

    def reference_bounds(self, data: mujoco.MjData) -> VelocityBounds:
        """:meth:`bounds` written out plainly: one ``mj_jac`` per point and the rule of
        the module docstring applied point by point. The fast :meth:`bounds` is tested
        against it (same bounds to 1e-12); it does not touch :attr:`last_bounds`."""
        n = len(self.dofs)
        lower, upper = self.v_lower.copy(), self.v_upper.copy()
        active = np.zeros(n, dtype=bool)
        for point in self._points:
            s = self.repulsion(data, point)
            lever = self._lever(data, point)
            for j in np.flatnonzero(self._proximal_mask(point.link)):
                active[j] = True
                if abs(s[j]) <= ZERO_REPULSION:
                    continue
                if lever[j] > 0.0:  # moving joint j up brings the point closer
                    upper[j] = min(upper[j], max(self.v_lower[j], s[j]))
                else:
                    lower[j] = max(lower[j], min(self.v_upper[j], s[j]))
        crossed = lower > upper
        mid = 0.5 * (lower + upper)
        lower, upper = np.where(crossed, mid, lower), np.where(crossed, mid, upper)
        jt = self._joints
        q = data.qpos[jt[3].astype(int)]
        lower = np.maximum(np.minimum(lower, jt[6] * (jt[5] - q)), self.v_lower)
        upper = np.minimum(np.maximum(upper, jt[6] * (jt[4] - q)), self.v_upper)
        return VelocityBounds(lower, upper, active)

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

    def set_points_fast(self, points: Iterable[AvoidancePoint]) -> None:
        """:meth:`set_points` with its array work in one compiled call (the controller's
        band-free hot path, :mod:`pps_bt.control.fast_step`): the same checks, in the
        same order, and the same state afterwards (``points``, the packed rows, the active
        mask, nominal ``last_bounds``; tested against :meth:`set_points`), in about a
        fifth of the time. Keep the two in step when the rule's inputs change. Packed
        points (a sequence with ``avoidance_rows`` / ``avoidance_links``, as
        ``pps_bt.pps.PPSPoints``) go to :meth:`set_point_rows`: no Python work per point.

        Raises:
            UnknownFrameError: a point's link is not a body of the model.
            ControllerConfigError: an activation outside [0, 1] or a non-finite vector.
        """
        packed_rows = getattr(points, "avoidance_rows", None)
        if packed_rows is not None:  # packed points (pps_bt.pps.PPSPoints): no loop at all
            self._take_rows(packed_rows, getattr(points, "avoidance_links", ()),
                            points if isinstance(points, Sequence) else None, None)
            return
        from pps_bt.control.fast_step import pack_points

        rows: list[float] = []
        pts_list, _, body_ids, prox = self._admit(points, rows)
        pts = tuple(pts_list)
        self.last_bounds = self._nominal
        if not pts:
            self._points = pts
            return
        k = len(pts)
        if len(rows) != 8 * k:
            raise ControllerConfigError(
                f"PPS points on {[p.link for p in pts]}: p_root/n_root must be (3,) vectors")
        params = self._rule_params()
        flat = np.array(rows).reshape(k, 8)
        prox_rows = np.array(prox)
        out = pack_points(flat, prox_rows, params)
        if not math.isfinite(out[k, 0]):
            raise ControllerConfigError(
                f"PPS points on {[p.link for p in pts]}: p_root/n_root not finite")
        packed = out[:k]
        packed.setflags(write=False)
        self._P, self._N = flat[:, 0:3], flat[:, 3:6]
        self._scale = packed[:, 6]
        self._body_ids = body_ids
        self._prox = prox_rows
        self._active = out[k, 8:] != 0.0
        self._active.setflags(write=False)
        self._packed = packed
        self._points = pts

    def _rule_params(self) -> np.ndarray:
        """The rule's constants as the compiled packers read them (packed on first use)."""
        params: np.ndarray | None = getattr(self, "_fast_params", None)
        if params is None:
            params = np.array([self.avoidance_speed, self.visual_gain, self.tactile_gain,
                               1.0 if self.rule == "normalised" else 0.0,
                               self.activation_floor, self._floor])
            params.setflags(write=False)
            self._fast_params = params
        return params

    def set_point_rows(self, rows: np.ndarray, links: Sequence[str],
                       points: Sequence[AvoidancePoint] | None = None) -> None:
        """:meth:`set_points` for points given as packed rows: one compiled call, no
        Python work per point (what :meth:`set_points_fast` does with the PPS's packed
        ``pps_bt.pps.PPSPoints``).

        The same checks in the same order, the same errors, and the same state afterwards
        as :meth:`set_points` on the points of the rows (tested): points with a > 0 count.

        Args:
            rows: (k, 9) float64 ``[p_root (3) [m], n_root (3), activation, tactile (0/1),
                link index]`` in the root frame; the last column indexes ``links``.
            links: the robot links (MuJoCo bodies) the rows' points lie on.
            points: the same points as objects, in row order (e.g. the ``PPSPoints`` the
                rows come from): what :attr:`points` then holds; None: plain values made
                from the rows.

        Raises:
            UnknownFrameError: a point's link is not a body of the model.
            ControllerConfigError: an activation outside [0, 1], a non-finite vector, or
                rows not of shape (k, 9) / a link index outside ``links``.
        """
        self._take_rows(rows, links, points, None)

    def set_points_and_bounds(self, points: Iterable[AvoidancePoint], data: mujoco.MjData
                              ) -> VelocityBounds:
        """:meth:`set_points_fast` then :meth:`bounds`: the period's bounds from its
        points (the controller's hot path). For packed points (``pps_bt.pps.PPSPoints``)
        both run in one compiled call, the bounds by the same rule (tested equal).

        Args:
            points: this period's points.
            data: MuJoCo data with kinematics up to date at the current configuration.

        Returns:
            The reshaped bounds (also :attr:`last_bounds`).

        Raises:
            As :meth:`set_points`.
        """
        packed_rows = getattr(points, "avoidance_rows", None)
        if packed_rows is None or not self._hinges:
            self.set_points_fast(points)
            return self.bounds(data)
        bounds = self._take_rows(packed_rows, getattr(points, "avoidance_links", ()),
                                 points, data)  # type: ignore[arg-type]  # packed: a Sequence
        assert bounds is not None
        return bounds

    def _take_rows(self, rows: np.ndarray, links: Sequence[str],
                   points: Sequence[AvoidancePoint] | None, data: mujoco.MjData | None
                   ) -> VelocityBounds | None:
        """:meth:`set_point_rows`; with ``data`` also :meth:`bounds` in the same compiled
        call (returned, and kept as :attr:`last_bounds`)."""
        if type(rows) is np.ndarray and rows.shape == (0, 9):  # no point: as set_points(())
            self._points = ()
            self.last_bounds = self._nominal
            return self._nominal
        tables: dict[Sequence[str], tuple[np.ndarray, dict[float, int]]] | None = getattr(
            self, "_row_tables", None)
        if tables is None:
            tables = {}
            self._row_tables = tables
        entry = tables.get(links) if type(links) is tuple else None
        if entry is None:
            key = tuple(links)
            entry = tables[key] = self._row_table(key)
        table, body_of = entry
        n = self._joints.shape[1]
        try:  # the compiled call checks the type (float64, 2-D, C-contiguous) itself
            if rows.shape[1] != 9:
                raise ValueError
            out, flags = self._row_call(rows, table, data)
        except (AttributeError, IndexError, TypeError, ValueError):
            rows = np.ascontiguousarray(rows, dtype=float)
            if rows.ndim != 2 or rows.shape[1] != 9:
                raise ControllerConfigError(
                    f"point rows must be (k, 9) [p_root, n_root, activation, tactile, link "
                    f"index], got shape {rows.shape}") from None
            out, flags = self._row_call(rows, table, data)
        k = rows.shape[0]
        total, status, kept_f = out[k, 0:3].tolist()
        if status or not math.isfinite(total):  # set_points raises the error it names
            self.set_points(points if points is not None else _row_points(rows, tuple(links)))
            raise AssertionError(  # pragma: no cover - set_points raised
                "set_point_rows and set_points disagree on these points")
        if points is None:
            points = _row_points(rows, tuple(links))
        elif type(points) is not tuple and not hasattr(points, "avoidance_rows"):
            points = tuple(points)  # a mutable sequence: the limit keeps its own
        kept = int(kept_f)
        if kept < k:  # points with a <= 0 do not count
            on = rows[:, 6] > 0.0
            rows = rows[on]
            points = tuple(p for p, a in zip(points, on.tolist(), strict=True) if a)
        if not kept:
            self._points = ()
            self.last_bounds = self._nominal
            return self._nominal
        out.setflags(write=False)  # and so every view of it
        flags.setflags(write=False)
        self._packed = packed = out[:kept]
        self._active = active = flags[k]
        self._prox = flags[:kept]
        self._P, self._N, self._scale = rows[:, 0:3], rows[:, 3:6], packed[:, 6]
        self._body_ids = list(map(body_of.__getitem__, rows[:, 8].tolist()))
        # a tuple, or the read-only packed sequence the rows came from
        self._points = cast("Sequence[AvoidancePoint]", points)
        if data is None:
            self.last_bounds = self._nominal
            return None
        bounds = object.__new__(VelocityBounds)  # fresh read-only arrays: as _trusted_bounds
        bounds.__dict__.update(lower=out[k + 1, :n], upper=out[k + 2, :n], active=active)
        self.last_bounds = bounds
        return bounds

    def _row_call(self, rows: np.ndarray, table: np.ndarray, data: mujoco.MjData | None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The compiled packer (with ``data``: packer and bounds) on ``rows``: its output
        and the flags it filled (see :mod:`pps_bt.control.fast_step`)."""
        flags = np.empty((rows.shape[0] + 1, self._joints.shape[1]), dtype=bool)
        if data is None:
            return _packers()[0](rows, table, self._rule_params(), flags), flags
        views = self.__dict__.get("_data_views")
        if views is None or views[0] is not data:  # MjData builds a view per access
            views = (data, data.xaxis, data.xanchor, data.qpos, self._limit_const())
            self._data_views = views
        return _packers()[1](rows, table, views[4], views[1], views[2], views[3], flags), flags

    def _limit_const(self) -> np.ndarray:
        """``[rule params (6), joints (7 n)]`` for the compiled set-and-bounds call."""
        const: np.ndarray | None = getattr(self, "_limit_const_array", None)
        if const is None:
            const = np.concatenate([self._rule_params(), self._joints.ravel()])
            const.setflags(write=False)
            self._limit_const_array = const
        return const

    def _row_table(self, links: tuple[str, ...]) -> tuple[np.ndarray, dict[float, int]]:
        """(L, 2 + n) ``[known, body id, proximal mask]`` per link of a row link table
        and the body id of each link index (as the rows hold it, a float); unknown links
        are marked 0 (a point on one makes :meth:`set_points` raise)."""
        table = np.zeros((len(links), 2 + len(self.dofs)))
        for i, link in enumerate(links):
            try:
                bid = self._body_id(link)
            except UnknownFrameError:
                continue
            table[i, 0], table[i, 1] = 1.0, bid
            table[i, 2:] = self._proximal[link]
        table.setflags(write=False)
        return table, {float(i): int(b) for i, b in enumerate(table[:, 1].tolist())}


@dataclass(frozen=True, eq=False)
class _RowPoint:
    """An :class:`AvoidancePoint` made from a packed row (:meth:`PPSLimit.set_point_rows`
    without point objects); equal to another when every field is."""

    link: str
    p_root: np.ndarray
    n_root: np.ndarray
    activation: float
    tactile: bool

    def _key(self) -> tuple[object, ...]:
        return (self.link, tuple(self.p_root.tolist()), tuple(self.n_root.tolist()),
                self.activation, self.tactile)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, _RowPoint):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


def _row_points(rows: np.ndarray, links: tuple[str, ...]) -> tuple[_RowPoint, ...]:
    """The points of packed rows as plain values (link index outside ``links``: the
    link name is reported as that index, which no model has)."""
    out = []
    for i, r in enumerate(rows.tolist()):
        li = int(r[8]) if math.isfinite(r[8]) else -1
        link = links[li] if 0 <= li < len(links) and li == r[8] else f"<link index {r[8]}>"
        p, n = rows[i, 0:3].copy(), rows[i, 3:6].copy()
        p.setflags(write=False)
        n.setflags(write=False)
        out.append(_RowPoint(link, p, n, r[6], r[7] != 0.0))
    return tuple(out)


def _packers() -> tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]]:
    """The compiled row packers of :mod:`pps_bt.control.fast_step` (``pack_rows``,
    ``limit_rows``), imported on first use (that module imports this one)."""
    global _PACKERS
    if _PACKERS is None:
        from pps_bt.control.fast_step import limit_rows, pack_rows

        _PACKERS = (pack_rows, limit_rows)
    return _PACKERS


_PACKERS: tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]] | None = None
