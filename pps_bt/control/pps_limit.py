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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import mink
import mujoco
import numpy as np

from pps_bt.arrays import readonly
from pps_bt.control.control_model import chain_dofs
from pps_bt.control.errors import ControllerConfigError, UnknownFrameError
from pps_bt.kernels import control as kernels
from pps_bt.kernels.point_rows import POINT_ROW, PointRows

__all__ = ["AVOIDANCE_RULES", "AvoidancePoint", "AvoidanceRule", "PPSLimit", "VelocityBounds"]

AvoidanceRule = Literal["published", "normalised"]
AVOIDANCE_RULES: tuple[AvoidanceRule, ...] = ("published", "normalised")
"""The repulsion rules :class:`PPSLimit` knows (see the module docstring)."""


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
        active: (n,) bool, True where some point is on a link the joint moves.
    """

    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    active: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower", readonly(self.lower))
        object.__setattr__(self, "upper", readonly(self.upper))
        object.__setattr__(self, "active", readonly(self.active, bool))


@dataclass(frozen=True)
class _RowPoint:
    """An :class:`AvoidancePoint` read back from a packed row."""

    link: str
    p_root: np.ndarray = field(repr=False)
    n_root: np.ndarray = field(repr=False)
    activation: float
    tactile: bool


class PPSLimit(mink.Limit):
    """Velocity bounds of the controlled joints reshaped by PPS and tactile points.

    Call :meth:`set_points` every control period with the current points; the limit is
    inactive (empty ``Constraint``) when no point has a positive activation.

    Args:
        model: the MuJoCo model the configuration runs on (controlled joints: hinges).
        joint_names: the controlled joints, in the order of the QP variables.
        max_speed: nominal bound :math:`V_U = -V_L` [rad/s], scalar or (n,).
        avoidance_speed: :math:`V_C`: with ``rule="published"`` a joint speed per unit
            lever arm [rad/s] (published default 50 deg/s); with ``rule="normalised"`` the
            retreat speed of the point along its normal at :math:`K a = 1` [m/s].
        visual_gain: :math:`K` for visual PPS points (published 0.5).
        tactile_gain: :math:`K` for tactile super-contacts (published 1.5, 3x visual).
        rule: ``"published"`` or ``"normalised"`` (see the module docstring).
        lever_floor: :math:`\\ell` [m], the smallest lever arm the normalised rule divides
            by (a point the arm can barely move gets saturated bounds, not infinite ones).
        activation_floor: :math:`a_0` (0.2, the thesis' trigger) of the normalised rule
            for visual points: the point must recede at :math:`V_C K (a - a_0) / (1 -
            a_0)` [m/s]; below :math:`a_0` the same line turns negative and caps how fast
            it may approach, so the arm settles at the edge of the PPS instead of being
            kicked away and pulled back each period. Tactile points keep :math:`a`.
        range_gain: with ``dt``, keep every push inside the joint's range: a bound is
            moved no further than ``range_gain * (q_limit - q) / dt`` (mink's
            ConfigurationLimit with the same gain), so a joint the rule pushes against
            its limit stops there and the step stays feasible; None: not enforced here.
        dt: control period [s] for ``range_gain``.

    Raises:
        UnknownFrameError: a joint is not in the model.
        ControllerConfigError: a setting out of range, or a controlled joint that is not
            a hinge.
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
        for name, value in (("avoidance_speed", avoidance_speed), ("visual_gain", visual_gain),
                            ("tactile_gain", tactile_gain)):
            if not (np.isfinite(value) and value >= 0):
                raise ControllerConfigError(f"{name} must be finite and >= 0, got {value}")
        known = [model.joint(i).name for i in range(model.njnt)]
        for name in joint_names:
            if name not in known:
                raise UnknownFrameError(name, "joint", known)
        self.model = model
        self.joint_names = tuple(joint_names)
        self.dofs = np.array([model.joint(n).dofadr[0] for n in self.joint_names], dtype=int)
        jnt = np.asarray(model.dof_jntid[self.dofs], dtype=int)
        hinge = model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_HINGE
        if not hinge.all():
            others = [n for n, h in zip(self.joint_names, hinge, strict=True) if not h]
            raise ControllerConfigError(f"PPSLimit controls hinge joints only, not {others}")
        v_max = np.broadcast_to(np.asarray(max_speed, dtype=float), self.dofs.shape).copy()
        if not (np.isfinite(v_max).all() and (v_max > 0).all()):
            raise ControllerConfigError(f"max_speed must be finite and > 0 [rad/s], got {v_max}")
        self.v_upper = readonly(v_max)
        self.v_lower = readonly(-v_max)
        self.avoidance_speed = float(avoidance_speed)
        self.visual_gain = float(visual_gain)
        self.tactile_gain = float(tactile_gain)
        self.rule: AvoidanceRule = rule
        self.lever_floor = float(lever_floor)
        self.activation_floor = float(activation_floor)
        n = len(self.dofs)
        self._params = readonly(np.array([
            self.avoidance_speed, self.visual_gain, self.tactile_gain,
            1.0 if rule == "normalised" else 0.0, self.activation_floor,
            self.lever_floor ** 2 if rule == "normalised" else 0.0]))
        if range_gain is not None and dt is not None:
            rng = model.jnt_range[jnt]
            q_lo, q_hi, per_s = rng[:, 0], rng[:, 1], float(range_gain) / float(dt)
        else:
            q_lo, q_hi, per_s = np.full(n, -1e300), np.full(n, 1e300), 1.0
        self._joints = readonly(np.array([jnt, self.v_lower, self.v_upper,
                                          model.jnt_qposadr[jnt], q_lo, q_hi,
                                          np.full(n, per_s)], dtype=float))
        self._nominal = VelocityBounds(self.v_lower, self.v_upper, np.zeros(n, dtype=bool))
        self._tables: dict[tuple[str, ...], np.ndarray] = {}
        self._last_links: tuple[str, ...] | None = None
        self._last_table: np.ndarray = np.zeros((0, 2 + len(self.dofs)))
        self._link_index: dict[str, int] = {}
        self._links: list[str] = []
        self._packed = readonly(np.zeros((0, 8 + n)))
        self._active = self._nominal.active
        self._given: Sequence[AvoidancePoint] | PointRows = ()
        self._kept: np.ndarray | None = None
        self._points: tuple[AvoidancePoint, ...] | None = ()
        self.last_bounds = self._nominal
        """The bounds of the last :meth:`bounds` call (nominal after :meth:`set_points`)."""

    # -- points ------------------------------------------------------------------------
    def set_points(self, points: Iterable[AvoidancePoint] | PointRows) -> None:
        """Replace the PPS / tactile points that shape the bounds (those with a > 0 count).

        Args:
            points: :class:`AvoidancePoint` values (``pps_bt.pps.PPSPoint``), packed rows
                (:class:`~pps_bt.kernels.point_rows.PointRows`) or a sequence that carries
                its rows as ``point_rows`` (``pps_bt.pps.PPSPoints``: no Python work per
                point).

        Raises:
            UnknownFrameError: a point's link is not a body of the model.
            ControllerConfigError: an activation outside [0, 1] or a non-finite or
                malformed vector. The limit keeps its previous points then.
        """
        try:
            empty = len(points) == 0  # type: ignore[arg-type]  # sized inputs only
        except TypeError:  # an iterator: packed below
            empty = False
        if empty:  # the usual period: nothing near
            self._given, self._kept, self._points = (), None, ()
            self._packed, self._active = self._packed[:0], self._nominal.active
            self.last_bounds = self._nominal
            return
        packed = points if isinstance(points, PointRows) else getattr(points, "point_rows", None)
        if packed is None:
            points = tuple(points)  # type: ignore[arg-type]  # objects (PointRows handled)
            packed = self._rows_of(points)
        links = packed.links
        if links is self._last_links:  # a loop hands the same links every period
            table = self._last_table
        else:
            known = self._tables.get(links)
            table = known if known is not None else self._link_table(links)
            self._tables[links] = table
            self._last_links, self._last_table = links, table
        rows = packed.rows
        k = rows.shape[0]
        flags = np.empty((k + 1, len(self.dofs)), dtype=bool)
        out = kernels.pack_points(rows, table, self._params, flags)
        status, kept, total = out[k, 0:3].tolist()
        if status or not math.isfinite(total):
            self._raise_for(packed, table)
        kept = int(kept)
        out.setflags(write=False)
        flags.setflags(write=False)
        self.last_bounds = self._nominal
        self._given = points  # type: ignore[assignment]  # objects or rows, read on demand
        self._kept = None if kept == k else rows[:, POINT_ROW.activation] > 0.0
        self._points = None
        self._packed = out[:kept]
        self._active = flags[k] if kept else self._nominal.active

    def _rows_of(self, points: tuple[AvoidancePoint, ...]) -> PointRows:
        """Point objects as packed rows (their links numbered in this limit's link list)."""
        values: list[float] = []
        index = self._link_index
        for p in points:
            link = p.link
            li = index.get(link)
            if li is None:
                li = index[link] = len(self._links)
                self._links.append(link)
            try:
                pn = np.concatenate([np.asarray(p.p_root, dtype=float).reshape(3),
                                     np.asarray(p.n_root, dtype=float).reshape(3)])
            except (TypeError, ValueError):
                raise ControllerConfigError(
                    f"PPS point on {link}: p_root and n_root must be (3,) vectors [m], got "
                    f"{p.p_root!r} and {p.n_root!r}") from None
            values += pn.tolist()
            values += (float(p.activation), 1.0 if p.tactile else 0.0, float(li))
        rows = np.array(values).reshape(len(points), POINT_ROW.width)
        return PointRows(rows, tuple(self._links))

    def _link_table(self, links: tuple[str, ...]) -> np.ndarray:
        """(L, 2 + n) ``[known, body id, proximal mask]`` per link; unknown links are
        marked 0 (a point on one is refused)."""
        table = np.zeros((len(links), 2 + len(self.dofs)))
        for i, link in enumerate(links):
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, link)
            if bid < 0:
                continue
            chain = chain_dofs(self.model, bid)
            table[i, 0], table[i, 1] = 1.0, bid
            table[i, 2:] = [1.0 if int(d) in chain else 0.0 for d in self.dofs]
        return readonly(table)

    def _raise_for(self, packed: PointRows, table: np.ndarray) -> None:
        """Raise the error naming the first invalid point of ``packed``."""
        links = packed.links
        for row in packed.rows.tolist():
            a, li = row[POINT_ROW.activation], row[POINT_ROW.link]
            known = 0 <= li < len(links) and li == int(li)
            where = links[int(li)] if known else f"link index {li}"
            if a != a:
                raise ControllerConfigError(f"PPS point activation on {where} is NaN")
            if not a > 0.0:
                continue
            if a > 1.0:
                raise ControllerConfigError(f"PPS point activation {a} on {where} not in [0, 1]")
            if not known:
                raise ControllerConfigError(
                    f"PPS point row names {where}, outside the {len(links)} links given")
            if table[int(li), 0] == 0.0:
                names = [self.model.body(i).name for i in range(1, self.model.nbody)]
                raise UnknownFrameError(where, "link", names)
            if not all(math.isfinite(v) for v in row[:POINT_ROW.activation]):
                raise ControllerConfigError(f"PPS point on {where}: p_root/n_root not finite")
        raise AssertionError("the packer refused points no check names")  # pragma: no cover

    @property
    def points(self) -> tuple[AvoidancePoint, ...]:
        """The points currently shaping the bounds (a > 0), as given or read back from rows."""
        if self._points is None:
            given = self._given
            if isinstance(given, PointRows) or not isinstance(given, Sequence):
                rows = given if isinstance(given, PointRows) else given.point_rows
                pts: list[AvoidancePoint] = [
                    _RowPoint(rows.links[int(r[POINT_ROW.link])],
                              readonly(r[POINT_ROW.p:POINT_ROW.p + 3]),
                              readonly(r[POINT_ROW.n:POINT_ROW.n + 3]),
                              float(r[POINT_ROW.activation]), bool(r[POINT_ROW.tactile]))
                    for r in rows.rows]
            else:
                pts = list(given)
            if self._kept is not None:
                pts = [p for p, keep in zip(pts, self._kept.tolist(), strict=True) if keep]
            self._points = tuple(pts)
        return self._points

    @property
    def n_points(self) -> int:
        """Number of points currently shaping the bounds (a > 0)."""
        return int(self._packed.shape[0])

    # -- bounds ------------------------------------------------------------------------
    def bounds(self, data: mujoco.MjData) -> VelocityBounds:
        """Velocity bounds of the controlled joints under the current points.

        Args:
            data: MuJoCo data with kinematics up to date at the current configuration
                (``xaxis``, ``xanchor``, ``qpos``).

        Returns:
            The reshaped bounds (also :attr:`last_bounds`); the nominal :math:`[V_L, V_U]`
            where no point acts.
        """
        if not self._packed.shape[0]:
            self.last_bounds = self._nominal
            return self._nominal
        out = kernels.bounds(self._packed, self._joints, data.xaxis, data.xanchor, data.qpos)
        out.setflags(write=False)
        self.last_bounds = VelocityBounds(out[0], out[1], self._active)
        return self.last_bounds

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """The reshaped bounds as ``G dq <= h`` over the model's tangent space (mink's form).

        Args:
            configuration: robot configuration (kinematics up to date).
            dt: control period [s]; the bounds on dq are ``dt`` times those on q̇.

        Returns:
            Rows ``+e_j dq <= dt upper_j`` and ``-e_j dq <= -dt lower_j`` for each joint a
            point acts on, shape (2k, nv); empty when no point acts.
        """
        b = self.bounds(configuration.data)
        idx = np.flatnonzero(b.active)
        if idx.size == 0:
            return mink.Constraint()
        P = np.zeros((idx.size, self.model.nv))
        P[np.arange(idx.size), self.dofs[idx]] = 1.0
        return mink.Constraint(G=np.vstack([P, -P]),
                               h=np.concatenate([dt * b.upper[idx], -dt * b.lower[idx]]))
