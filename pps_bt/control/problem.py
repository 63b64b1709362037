"""One control step as a quadratic program over the controlled joint velocities.

Building is separate from solving so the problem can be inspected and handed to another
solver (:mod:`pps_bt.control.ipopt_baseline` solves the very same problem with IPOPT).
In the variables :math:`\\dot q \\in \\mathbb{R}^n` [rad/s] of the controlled joints
(the others are frozen for this step), Eq. (3.2) of the thesis with mink's tasks reads

.. math::

    \\min_{\\dot q} \\; \\| W \\dot q - b \\|^2 + \\rho \\|\\dot q\\|^2
    \\quad \\text{s.t.} \\quad l \\le \\dot q \\le u, \\quad G \\dot q \\le h

where :math:`W = T_S\\,[\\text{stacked weighted task Jacobians}]` and :math:`b` the
stacked weighted task errors (mink's residual form of a frame task for the hand and a
posture task), the box :math:`[l, u]` the position limits
:math:`q_L \\le q + T_S \\dot q \\le q_U` (with mink's gain) intersected with the
PPS-reshaped velocity bounds, and :math:`(G, h)` the rows that couple joints (the
tolerance bands of Eq. 5.2).

:class:`QPBuilder` assembles it in one compiled call (:func:`pps_bt.kernels.control.qp`;
the tests pin it to mink's ``FrameTask``, ``PostureTask`` and ``ConfigurationLimit`` to
1e-10) and :class:`DaqpSolver` solves it with DAQP on preallocated arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from pps_bt.arrays import readonly
from pps_bt.control.control_model import chain_dofs
from pps_bt.control.errors import ControllerConfigError
from pps_bt.kernels import control as kernels

__all__ = ["ControlProblem", "DaqpSolver", "QPBuilder", "QPResult"]


class ControlProblem:
    """The QP of one control period, in joint velocities [rad/s] (immutable).

    The objective is also held in the form solvers take, ``½ vᵀPv + qᵀv`` with
    ``P = 2 (WᵀW + ρ I)`` and ``q = -2 Wᵀb``. Everything but the coupled rows lives in one
    read-only buffer laid out as ``[rho, W (m n, row-major), b (m), lower (n), upper (n),
    P (n n, row-major), q (n)]`` (what the compiled builder writes in one call); the
    attributes are views of it.

    Args:
        joint_names: the n controlled joints, in variable order.
        dt: control period :math:`T_S` [s].
        W: (m, n) weighted, period-scaled task Jacobian.
        b: (m,) weighted task error.
        rho: Tikhonov weight :math:`\\rho` (mink damping times :math:`T_S^2`).
        lower: (n,) lower velocity bound [rad/s] (all box limits intersected).
        upper: (n,) upper velocity bound [rad/s].
        G: (k, n) coupled inequality rows (default: none).
        h: (k,) their right-hand sides [rad/s].

    Raises:
        ControllerConfigError: arrays of inconsistent shapes.
    """

    __slots__ = ("G", "P", "W", "_buffer", "b", "dt", "h", "joint_names", "lower", "q", "rho",
                 "upper")

    joint_names: tuple[str, ...]
    dt: float
    rho: float
    """Tikhonov weight :math:`\\rho` (mink damping times :math:`T_S^2`)."""
    W: np.ndarray
    """(m, n) weighted, period-scaled task Jacobian."""
    b: np.ndarray
    """(m,) weighted task error."""
    lower: np.ndarray
    """(n,) lower velocity bound [rad/s]."""
    upper: np.ndarray
    """(n,) upper velocity bound [rad/s]."""
    P: np.ndarray
    """(n, n) Hessian of the objective ``½ vᵀPv + qᵀv``."""
    q: np.ndarray
    """(n,) linear term of the objective ``½ vᵀPv + qᵀv``."""
    G: np.ndarray
    """(k, n) coupled inequality rows (k may be 0)."""
    h: np.ndarray
    """(k,) their right-hand sides [rad/s]."""
    _buffer: np.ndarray

    def __init__(self, joint_names: Sequence[str], dt: float, W: np.ndarray, b: np.ndarray,
                 rho: float, lower: np.ndarray, upper: np.ndarray,
                 G: np.ndarray | None = None, h: np.ndarray | None = None) -> None:
        W = np.asarray(W, dtype=float)
        n = len(joint_names)
        if W.ndim != 2 or W.shape[1] != n:
            raise ControllerConfigError(f"W must be (m, {n}), got {W.shape}")
        b = np.asarray(b, dtype=float)
        P = 2.0 * (W.T @ W + rho * np.eye(n))
        q = -2.0 * (W.T @ b)
        parts = [np.array([float(rho)]), W.ravel(), b.ravel(),
                 np.asarray(lower, dtype=float).ravel(), np.asarray(upper, dtype=float).ravel(),
                 P.ravel(), q]
        if b.shape != (W.shape[0],) or parts[3].shape != (n,) or parts[4].shape != (n,):
            raise ControllerConfigError(
                f"b must be ({W.shape[0]},), lower and upper ({n},); got {b.shape}, "
                f"{np.shape(lower)}, {np.shape(upper)}")
        self._set(tuple(joint_names), dt, np.concatenate(parts), W.shape[0], G, h)

    @classmethod
    def from_buffer(cls, joint_names: tuple[str, ...], dt: float, buffer: np.ndarray, m: int,
                    G: np.ndarray | None = None, h: np.ndarray | None = None) -> ControlProblem:
        """The problem whose buffer (see the class docstring) is ``buffer``, taken as it is
        when it is read-only float64 (a builder's output), else copied.

        Raises:
            ControllerConfigError: ``buffer`` is not of the length ``m`` rows and
                ``len(joint_names)`` variables give.
        """
        problem = cls.__new__(cls)
        problem._set(joint_names, dt, buffer, m, G, h)
        return problem

    def _set(self, joint_names: tuple[str, ...], dt: float, buffer: np.ndarray, m: int,
             G: np.ndarray | None, h: np.ndarray | None) -> None:
        n = len(joint_names)
        buffer = readonly(buffer)
        if buffer.shape != (1 + m * n + m + 3 * n + n * n,):
            raise ControllerConfigError(
                f"a problem buffer of {m} rows and {n} variables has "
                f"{1 + m * n + m + 3 * n + n * n} numbers, got shape {buffer.shape}")
        G = _NO_ROWS.get(n) if G is None else readonly(G)
        if G is None:
            G = _NO_ROWS[n] = readonly(np.zeros((0, n)))
        h = _NO_H if h is None else readonly(h)
        if G.ndim != 2 or G.shape[1] != n or h.shape != (G.shape[0],):
            raise ControllerConfigError(
                f"G must be (k, {n}) and h (k,), got {G.shape} and {h.shape}")
        at = 1 + m * (n + 1)
        put = object.__setattr__
        put(self, "joint_names", joint_names)
        put(self, "dt", float(dt))
        put(self, "_buffer", buffer)
        put(self, "rho", float(buffer[0]))
        put(self, "W", buffer[1:1 + m * n].reshape(m, n))
        put(self, "b", buffer[1 + m * n:at])
        put(self, "lower", buffer[at:at + n])
        put(self, "upper", buffer[at + n:at + 2 * n])
        put(self, "P", buffer[at + 2 * n:at + 2 * n + n * n].reshape(n, n))
        put(self, "q", buffer[at + 2 * n + n * n:])
        put(self, "G", G)
        put(self, "h", h)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"ControlProblem is immutable (cannot set {name!r})")

    def __repr__(self) -> str:
        return (f"ControlProblem(joint_names={self.joint_names}, dt={self.dt}, "
                f"rows={self.W.shape[0]}, coupled_rows={self.G.shape[0]})")

    @property
    def n(self) -> int:
        """Number of variables (controlled joints)."""
        return len(self.joint_names)

    def objective(self, v: np.ndarray) -> float:
        """Value of ``‖W v − b‖² + ρ‖v‖²`` at ``v`` [rad/s], shape (n,)."""
        r = self.W @ v - self.b
        return float(r @ r + self.rho * (v @ v))

    def box_consistent(self, tol: float = 1e-9) -> bool:
        """True when every joint's ``lower <= upper`` (else no velocity can be feasible)."""
        return bool((self.lower <= self.upper + tol).all())

    def violation(self, v: np.ndarray) -> float:
        """Largest constraint violation of ``v`` [rad/s] (0 when feasible)."""
        worst = max(0.0, float((self.lower - v).max()), float((v - self.upper).max()))
        if self.G.shape[0]:
            worst = max(worst, float((self.G @ v - self.h).max()))
        return worst

    def with_rows(self, G: np.ndarray, h: np.ndarray) -> ControlProblem:
        """The same problem with the coupled rows ``G v <= h`` (replacing any it had)."""
        return ControlProblem.from_buffer(self.joint_names, self.dt, self._buffer,
                                          self.W.shape[0], G, h)

    def with_tasks(self, W: np.ndarray, b: np.ndarray) -> ControlProblem:
        """The same problem with more objective rows ``‖W v − b‖²`` (e.g. the soft point
        tasks of :func:`~pps_bt.control.multi_target.point_task_rows`), box and coupled
        rows kept.

        Args:
            W: (m2, n) weighted, period-scaled task Jacobian rows.
            b: (m2,) their weighted errors.
        """
        return ControlProblem(self.joint_names, self.dt, np.vstack([self.W, W]),
                              np.concatenate([self.b, np.asarray(b, dtype=float)]), self.rho,
                              self.lower, self.upper,
                              self.G if self.G.shape[0] else None,
                              self.h if self.G.shape[0] else None)

    def without_coupled_rows(self) -> ControlProblem:
        """The same problem without the coupled rows (the bands), keeping the box."""
        return ControlProblem.from_buffer(self.joint_names, self.dt, self._buffer, self.W.shape[0])


_NO_ROWS: dict[int, np.ndarray] = {}
_NO_H = readonly(np.zeros(0))


@dataclass(frozen=True)
class QPResult:
    """Outcome of one solve.

    Attributes:
        velocity: (n,) solution [rad/s], or None when the solver found none.
        found: True when a finite solution meeting the constraints (to 1e-6) came back.
        message: why not, when not found.
    """

    velocity: np.ndarray | None
    found: bool
    message: str = ""


class QPBuilder:
    """The step's QP (hand frame task, posture task, position limits, PPS box) in one call.

    The tasks are mink's residual forms: the hand task is a ``mink.FrameTask`` on the site
    ``hand_site`` with costs ``(position_cost,)*3 + (orientation_cost,)*3`` [1/m, 1/rad]
    and gain ``task_gain``; the posture task a ``mink.PostureTask`` with ``posture_cost``
    per DoF and gain 1; the position limits a ``mink.ConfigurationLimit`` with
    ``limit_gain``; ``damping`` is mink's Levenberg-Marquardt damping on the step.

    Args:
        model: the kinematic model (``nq == nv``; the controlled joints are hinges).
        joint_names: the controlled joints, in variable order.
        hand_site: the site the hand task acts on.
        dt: control period [s].
        task_gain: share of the hand error one step removes, in (0, 1].
        position_cost: hand position cost [1/m].
        orientation_cost: hand orientation cost [1/rad] (per target it may be 0).
        posture_cost: posture cost per DoF [1/rad].
        limit_gain: share of the distance to a joint limit one step may cover, in (0, 1].
        damping: Levenberg-Marquardt damping.

    Raises:
        ControllerConfigError: a model the compiled kernel does not cover.
    """

    def __init__(self, model: mujoco.MjModel, joint_names: Sequence[str], hand_site: str,
                 dt: float, task_gain: float, position_cost: float, orientation_cost: float,
                 posture_cost: float, limit_gain: float, damping: float) -> None:
        dofs = np.array([model.joint(n).dofadr[0] for n in joint_names], dtype=int)
        jnt = np.asarray(model.dof_jntid[dofs], dtype=int)
        hinge_or_slide = np.isin(model.jnt_type, (mujoco.mjtJoint.mjJNT_HINGE,
                                                  mujoco.mjtJoint.mjJNT_SLIDE))
        if not (model.nq == model.nv and hinge_or_slide.all()
                and (model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_HINGE).all()):
            raise ControllerConfigError(
                "the control step needs nq == nv, hinge or slide joints and hinge controlled "
                "joints")
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, hand_site)
        if site < 0:
            raise ControllerConfigError(f"the model has no site {hand_site!r}")
        chain = chain_dofs(model, int(model.site_bodyid[site]))
        qadr = model.jnt_qposadr[jnt]
        limited = model.jnt_limited[jnt].astype(bool)
        lo_q = np.where(limited, model.jnt_range[jnt, 0], -np.inf)
        up_q = np.where(limited, model.jnt_range[jnt, 1], np.inf)
        header = np.zeros(kernels.QP_HEADER)
        header[:kernels.QP_HEADER] = (model.nv, len(dofs), site, dt, damping, task_gain, 1.0,
                                      limit_gain)
        self._params = readonly(np.concatenate([
            header, dofs.astype(float), jnt.astype(float),
            [1.0 if int(d) in chain else 0.0 for d in dofs], qadr.astype(float), lo_q, up_q,
            np.full(model.nv, float(posture_cost))]))
        self.joint_names = tuple(joint_names)
        self.dt = float(dt)
        self.position_cost = float(position_cost)
        self.orientation_cost = float(orientation_cost)
        self._m = 6 + model.nv
        self._cost = {True: readonly([position_cost] * 3 + [orientation_cost] * 3),
                      False: readonly([position_cost] * 3 + [0.0] * 3)}

    def build(self, data: mujoco.MjData, target: np.ndarray, with_orientation: bool,
              posture: np.ndarray, pps_lower: np.ndarray, pps_upper: np.ndarray
              ) -> ControlProblem:
        """This period's problem at the kinematics of ``data``.

        Args:
            data: the controller's data, kinematics up to date.
            target: (7,) hand target ``wxyz_xyz`` (unit quaternion, position [m]), root
                frame.
            with_orientation: False: the orientation cost is 0 (a position-only target).
            posture: (nq,) the posture task's target [rad].
            pps_lower: (n,) PPS lower velocity bounds [rad/s].
            pps_upper: (n,) PPS upper velocity bounds [rad/s].
        """
        out = kernels.qp(data.qpos, data.site_xpos, data.site_xmat, data.xaxis, data.xanchor,
                         target, self._cost[with_orientation], posture, pps_lower, pps_upper,
                         self._params)
        out.setflags(write=False)
        return ControlProblem.from_buffer(self.joint_names, self.dt, out, self._m)


class DaqpSolver:
    """DAQP on preallocated arrays for problems of ``n`` variables.

    The objective is scaled to unit trace first (the same minimiser; the solver's
    tolerances are absolute), box rows come first, then the coupled rows ``G v <= h``.
    Never raises on an infeasible or failed solve: it returns ``found=False`` with a
    message, and a solution is only ``found`` when it meets every constraint to 1e-6.

    Args:
        n: number of variables.
    """

    def __init__(self, n: int) -> None:
        import daqp

        self._solve = daqp.solve
        self.n = int(n)
        self._H = np.empty((n, n))
        self._f = np.empty(n)
        self._A = np.zeros((0, n))
        self._bu = np.empty(n)
        self._bl = np.empty(n)
        self._sense = np.zeros(n, dtype=np.intc)  # 0: an inequality row (DAQP's sense)

    def solve(self, problem: ControlProblem) -> QPResult:
        """Solve ``problem`` (of :attr:`n` variables)."""
        if problem.n != self.n:
            raise ControllerConfigError(
                f"DaqpSolver({self.n}) was given a problem of {problem.n} variables")
        k = problem.G.shape[0]
        if k:
            A = problem.G.copy()
            bu, bl = np.empty(self.n + k), np.empty(self.n + k)
            bu[self.n:], bl[self.n:] = problem.h, -1e30
            sense = np.zeros(self.n + k, dtype=np.intc)
        else:
            A, bu, bl, sense = self._A, self._bu, self._bl, self._sense
        crossing = kernels.daqp_inputs(problem.P, problem.q, problem.lower, problem.upper,
                                       self._H, self._f, bu, bl)
        if not crossing <= 1e-9:
            j = int(np.argmax(problem.lower - problem.upper))
            return QPResult(None, False, f"bounds cross on {problem.joint_names[j]}: "
                            f"lower {problem.lower[j]:.4f} > upper {problem.upper[j]:.4f} rad/s")
        try:
            x, _, exitflag, _ = self._solve(self._H, self._f, A, bu, bl, sense)
        except Exception as exc:  # solver-side failure is a runtime condition, not a bug
            return QPResult(None, False, f"daqp raised {type(exc).__name__}: {exc}")
        if exitflag <= 0:
            return QPResult(None, False, "daqp found no solution (infeasible or failed)")
        x = np.asarray(x, dtype=float)
        worst = kernels.box_violation(x, problem.lower, problem.upper)
        if k and worst == worst:
            worst = max(worst, float((problem.G @ x - problem.h).max()))
        if not worst <= 1e-6:  # NaN too
            return QPResult(None, False, "daqp found no solution (infeasible or failed)"
                            if worst != worst else
                            f"daqp solution violates the constraints by {worst:.2e} rad/s")
        x.setflags(write=False)
        return QPResult(x, True)
