"""One control step as a quadratic program over the controlled joint velocities.

Building is separate from solving so the problem can be inspected and handed to another
solver (:mod:`pps_bt.control.ipopt_baseline` solves the very same problem with IPOPT).
In the variables :math:`\\dot q \\in \\mathbb{R}^n` [rad/s] of the controlled joints
(the others are frozen for this step), Eq. (3.2) of the thesis with mink's tasks reads

.. math::

    \\min_{\\dot q} \\; \\| W \\dot q - b \\|^2 + \\rho \\|\\dot q\\|^2
    \\quad \\text{s.t.} \\quad l \\le \\dot q \\le u, \\quad G \\dot q \\le h

where :math:`W = T_S\\,[\\text{stacked weighted task Jacobians}]` and :math:`b` the
stacked weighted task errors (mink's residual form, gain 1: the one-step-ahead error
:math:`x_d - (x + T_S J \\dot q)`), the box :math:`[l, u]` collects every single-joint
row of the mink limits (position limits :math:`q_L \\le q + T_S \\dot q \\le q_U`,
velocity limits, the PPS-reshaped bounds) and :math:`(G, h)` the rows that couple joints
(the tolerance bands of Eq. 5.2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import mink
import numba
import numpy as np
import qpsolvers

from pps_bt.control.errors import UnknownSolverError

__all__ = ["BoxQPSolver", "ControlProblem", "QPResult", "build_problem", "limit_box", "solve_qp"]

_ZERO_TOL = 1e-12


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.flags.writeable:
        a = a.copy() if a.base is not None or not a.flags.owndata else a
        a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ControlProblem:
    """The QP of one control period, in joint velocities [rad/s].

    Attributes:
        joint_names: the n controlled joints, in variable order.
        dt: control period :math:`T_S` [s].
        W: (m, n) weighted, period-scaled task Jacobian.
        b: (m,) weighted task error.
        rho: Tikhonov weight :math:`\\rho` (mink damping times :math:`T_S^2`).
        lower: (n,) lower velocity bound [rad/s] (all box limits intersected).
        upper: (n,) upper velocity bound [rad/s].
        G: (k, n) coupled inequality rows (k may be 0).
        h: (k,) their right-hand sides [rad/s].
    """

    joint_names: tuple[str, ...]
    dt: float
    W: np.ndarray = field(repr=False)
    b: np.ndarray = field(repr=False)
    rho: float
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    G: np.ndarray = field(repr=False)
    h: np.ndarray = field(repr=False)

    P: np.ndarray = field(init=False, repr=False)
    """(n, n) Hessian of the objective written as ``½ vᵀPv + qᵀv`` (derived)."""
    q: np.ndarray = field(init=False, repr=False)
    """(n,) linear term of the objective written as ``½ vᵀPv + qᵀv`` (derived)."""

    def __post_init__(self) -> None:
        for name in ("W", "b", "lower", "upper", "G", "h"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        W = self.W
        P = W.T @ W
        P.flat[:: P.shape[0] + 1] += self.rho  # the diagonal
        P *= 2.0
        P.setflags(write=False)
        q = (W.T @ self.b) * -2.0
        q.setflags(write=False)
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "q", q)

    @classmethod
    def trusted(cls, joint_names: tuple[str, ...], dt: float, W: np.ndarray, b: np.ndarray,
                rho: float, lower: np.ndarray, upper: np.ndarray, G: np.ndarray, h: np.ndarray,
                P: np.ndarray, q: np.ndarray) -> ControlProblem:
        """A problem from arrays a builder just computed, without copies or derivation.

        For the controller's compiled builder (:mod:`pps_bt.control.fast_step`), which
        computes ``P`` and ``q`` with the others: every array must be read-only float64
        with the documented shapes, and ``P = 2 (WᵀW + ρ I)``, ``q = -2 Wᵀb`` (tested
        against the validating constructor). Everyone else uses the constructor.
        """
        problem = object.__new__(cls)
        object.__setattr__(problem, "__dict__", {
            "joint_names": joint_names, "dt": dt, "W": W, "b": b, "rho": rho, "lower": lower,
            "upper": upper, "G": G, "h": h, "P": P, "q": q})
        return problem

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

    def without_coupled_rows(self) -> ControlProblem:
        """The same problem without the coupled rows (the bands), keeping the box."""
        return ControlProblem(self.joint_names, self.dt, self.W, self.b, self.rho, self.lower,
                              self.upper, np.zeros((0, self.n)), np.zeros(0))


def build_problem(
    configuration: mink.Configuration,
    tasks: Sequence[mink.Task],
    limits: Sequence[mink.Limit],
    dofs: np.ndarray,
    joint_names: Sequence[str],
    dt: float,
    damping: float,
) -> ControlProblem:
    """Assemble the step's QP from mink tasks and limits, restricted to ``dofs``.

    Args:
        configuration: the current configuration (kinematics up to date).
        tasks: mink tasks (their residual form is used: hand frame task, posture task).
        limits: mink limits over the full tangent space.
        dofs: (n,) tangent indices of the controlled joints; other DoFs are frozen.
        joint_names: the controlled joints' names, same order as ``dofs``.
        dt: control period [s].
        damping: mink's Levenberg-Marquardt damping on ``Δq``.

    Returns:
        The problem in joint velocities [rad/s].
    """
    Ws: list[np.ndarray] = []
    bs: list[np.ndarray] = []
    mu = float(damping)
    for task in tasks:
        residual = task.compute_qp_residual(configuration)
        assert residual is not None  # the tasks used here all have the residual form
        W_t, b_t, mu_t = residual
        Ws.append(W_t[:, dofs])
        bs.append(b_t)
        mu += mu_t
    W = dt * np.vstack(Ws)
    b = np.concatenate(bs)
    n = len(dofs)
    lower = np.full(n, -np.inf)
    upper = np.full(n, np.inf)
    G_rows: list[np.ndarray] = []
    h_rows: list[np.ndarray] = []
    for limit in limits:
        box = limit_box(limit, configuration, dt, dofs)
        if box is not None:
            np.maximum(lower, box[0], out=lower)
            np.minimum(upper, box[1], out=upper)
            continue
        con = limit.compute_qp_inequalities(configuration, dt)
        if con.inactive:
            continue
        assert con.G is not None and con.h is not None
        G = con.G[:, dofs] * dt  # G Δq <= h with Δq = dt v
        h = con.h
        nz = np.abs(G) > _ZERO_TOL
        nnz = nz.sum(axis=1)
        single = np.flatnonzero(nnz == 1)
        if single.size:
            cols = np.argmax(nz[single], axis=1)
            g = G[single, cols]
            val = h[single] / g
            cand = np.full((single.size, n), np.inf)
            cand[np.arange(single.size), cols] = np.where(g > 0, val, np.inf)
            np.minimum(upper, cand.min(axis=0), out=upper)
            cand[:] = -np.inf
            cand[np.arange(single.size), cols] = np.where(g < 0, val, -np.inf)
            np.maximum(lower, cand.max(axis=0), out=lower)
        multi = np.flatnonzero(nnz > 1)
        if multi.size:
            G_rows.append(G[multi])
            h_rows.append(h[multi])
    G_all = np.vstack(G_rows) if G_rows else np.zeros((0, n))
    h_all = np.concatenate(h_rows) if h_rows else np.zeros(0)
    return ControlProblem(tuple(joint_names), float(dt), W, b, mu * dt * dt, lower, upper,
                          G_all, h_all)


def limit_box(
    limit: mink.Limit, configuration: mink.Configuration, dt: float, dofs: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """The velocity box [rad/s] on ``dofs`` of a limit that is a box, or None.

    A shortcut with the semantics of the limit's ``compute_qp_inequalities`` (checked in
    the tests): mink's hinge-joint :class:`~mink.ConfigurationLimit` and
    :class:`~mink.VelocityLimit`, and limits with a ``velocity_box(configuration, dofs)``
    method (the PPS limit). Any other limit goes through its generic rows.
    """
    if hasattr(limit, "velocity_box"):
        box: tuple[np.ndarray, np.ndarray] = limit.velocity_box(configuration, dofs)
        return box
    cached = _BOX_CACHE.get(id(limit))
    if cached is not None and cached[0] is limit and (
            cached[1] is dofs or np.array_equal(cached[1], dofs)):
        _, _, qadr, lo_q, up_q, v = cached
    elif isinstance(limit, mink.ConfigurationLimit) and not len(limit._ball_qposadr):
        model = configuration.model
        qadr = model.jnt_qposadr[model.dof_jntid[dofs]]
        mask = np.zeros(model.nv, dtype=bool)
        mask[limit.indices] = True
        lo_q = np.where(mask[dofs], limit.lower[qadr], -np.inf)
        up_q = np.where(mask[dofs], limit.upper[qadr], np.inf)
        v = None
        _BOX_CACHE[id(limit)] = (limit, dofs, qadr, lo_q, up_q, v)
    elif type(limit) is mink.VelocityLimit:
        full = np.full(configuration.model.nv, np.inf)
        if len(limit.indices):
            full[limit.indices] = limit.limit
        qadr, lo_q, up_q, v = None, None, None, full[dofs]
        _BOX_CACHE[id(limit)] = (limit, dofs, qadr, lo_q, up_q, v)
    else:
        return None
    if v is not None:
        return -v, v.copy()
    assert qadr is not None and lo_q is not None and up_q is not None
    q = configuration.data.qpos[qadr]
    gain = limit.gain  # type: ignore[attr-defined]
    return gain * (lo_q - q) / dt, gain * (up_q - q) / dt


# Per-limit index data of the box shortcut for the last dofs it was asked about; the limit
# is kept in the entry to check identity (a recycled id never matches), the dofs array to
# skip comparing contents when the caller passes the same array every period.
_BOX_CACHE: dict[int, tuple[object, Any, Any, Any, Any, Any]] = {}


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


def check_solver(solver: str) -> str:
    """Return ``solver`` if qpsolvers has it installed, else raise listing those it has."""
    if solver not in qpsolvers.available_solvers:
        raise UnknownSolverError(
            f"QP solver {solver!r} is not available; "
            f"installed: {sorted(qpsolvers.available_solvers)}")
    return solver


def solve_qp(problem: ControlProblem, solver: str = "daqp") -> QPResult:
    """Solve the problem with a QP solver through qpsolvers.

    Never raises on an infeasible or failed solve: returns ``found=False`` with a message.
    """
    if not problem.box_consistent():
        j = int(np.argmax(problem.lower - problem.upper))
        return QPResult(None, False, f"bounds cross on {problem.joint_names[j]}: "
                        f"lower {problem.lower[j]:.4f} > upper {problem.upper[j]:.4f} rad/s")
    # daqp writes into its inputs: hand it copies of the read-only arrays
    G = problem.G.copy() if problem.G.shape[0] else None
    h = problem.h.copy() if problem.G.shape[0] else None
    try:
        # scale the objective to unit trace (same minimiser): solvers' tolerances are absolute
        scale = 2.0 / max(float(np.trace(problem.P)), 1e-12)
        if solver == "daqp":
            x = _solve_daqp(scale * problem.P, scale * problem.q, G, h, problem.lower,
                            problem.upper)
        else:
            x = qpsolvers.solve_qp(scale * problem.P, scale * problem.q, G, h,
                                   lb=problem.lower.copy(), ub=problem.upper.copy(),
                                   solver=solver)
    except Exception as exc:  # solver-side failure is a runtime condition, not a bug here
        return QPResult(None, False, f"{solver} raised {type(exc).__name__}: {exc}")
    if x is None or not np.isfinite(x).all():
        return QPResult(None, False, f"{solver} found no solution (infeasible or failed)")
    if problem.violation(x) > 1e-6:
        return QPResult(None, False, f"{solver} solution violates the constraints by "
                        f"{problem.violation(x):.2e} rad/s")
    return QPResult(np.asarray(x, dtype=float), True)


def _box_inputs_loop(P: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                     H: np.ndarray, f: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                     sense: np.ndarray) -> bool:
    """Fill DAQP's arrays as :func:`solve_qp` builds them (objective scaled to unit
    trace, box rows, sense 0); False when the box crosses (``lower > upper + 1e-9``)."""
    n = q.shape[0]
    ok = True
    for i in range(n):
        if not lower[i] <= upper[i] + 1e-9:
            ok = False
    # the trace summed as NumPy's np.trace does (pairwise: 8 running sums from 8 terms on,
    # up to its 128-term block), so the scale, and the answer, are solve_qp's to the bit
    if n < 8:
        trace = 0.0
        for i in range(n):
            trace += P[i, i]
    else:
        r = np.empty(8)
        for j in range(8):
            r[j] = P[j, j]
        i = 8
        while i + 8 <= n:
            for j in range(8):
                r[j] += P[i + j, i + j]
            i += 8
        trace = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            trace += P[i, i]
            i += 1
    scale = 2.0 / max(trace, 1e-12)
    for i in range(n):
        for j in range(n):
            H[i, j] = scale * P[i, j]
        f[i] = scale * q[i]
        bu[i] = upper[i]
        bl[i] = lower[i]
        sense[i] = 0
    return ok


def _box_violation_loop(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest box violation of ``x`` (0 when inside), as :meth:`ControlProblem.violation`
    without coupled rows; NaN in ``x`` gives NaN."""
    worst = 0.0
    for i in range(x.shape[0]):
        lo, up = lower[i] - x[i], x[i] - upper[i]
        if lo != lo or up != up:
            return math.nan
        worst = max(worst, lo, up)
    return worst


def _compile_box_helpers() -> tuple[Any, Any]:
    """The two helpers compiled (cached on disk when numba can)."""
    r1 = numba.types.Array(numba.types.float64, 1, "C", readonly=True)
    r2 = numba.types.Array(numba.types.float64, 2, "C", readonly=True)
    w1 = numba.types.Array(numba.types.float64, 1, "C")
    w2 = numba.types.Array(numba.types.float64, 2, "C")
    i1 = numba.types.Array(numba.types.intc, 1, "C")
    inputs = [(r2, r1, r1, r1, w2, w1, w1, w1, i1)]  # read-only types take writeable too
    viol = [(r1, r1, r1)]
    try:
        return (numba.njit(inputs, cache=True)(_box_inputs_loop),
                numba.njit(viol, cache=True)(_box_violation_loop))
    except Exception:  # noqa: BLE001 - an unusable cache: the same compile without it
        return (numba.njit(inputs, cache=False)(_box_inputs_loop),
                numba.njit(viol, cache=False)(_box_violation_loop))


_box_inputs, _box_violation = _compile_box_helpers()


class BoxQPSolver:
    """:func:`solve_qp` with DAQP for problems without coupled rows, on preallocated arrays.

    The controller's hot path: the same checks and the same DAQP call as ``solve_qp``
    (unit-trace scaling, box rows only, sense 0), so the same answer bit for bit (tested),
    with the arrays DAQP writes into allocated once and refilled every call instead of
    built, and without qpsolvers' dispatch.

    Args:
        n: number of variables (at most 128: the trace is summed as NumPy sums one block).
    """

    def __init__(self, n: int) -> None:
        if not 0 < n <= 128:
            raise ValueError(f"BoxQPSolver takes 1 to 128 variables, got {n}: use solve_qp")
        import daqp  # installed with qpsolvers' daqp extra; check_solver vets it

        self._solve = daqp.solve
        self.n = int(n)
        self._H = np.empty((n, n))
        self._f = np.empty(n)
        self._bu = np.empty(n)
        self._bl = np.empty(n)
        self._A = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.intc)

    def solve(self, problem: ControlProblem) -> QPResult:
        """Solve ``problem`` (no coupled rows, ``n`` variables); never raises on an
        infeasible or failed solve (``found=False`` with a message, as ``solve_qp``).

        Raises:
            ValueError: the problem has coupled rows or another size (use ``solve_qp``).
        """
        lower, upper = problem.lower, problem.upper
        if problem.G.shape[0] or lower.shape[0] != self.n:
            raise ValueError(f"BoxQPSolver({self.n}) takes {self.n} variables and no coupled "
                             f"rows, got {lower.shape[0]} and {problem.G.shape[0]}: use solve_qp")
        H, f, bu, bl, sense = self._H, self._f, self._bu, self._bl, self._sense
        if not _box_inputs(problem.P, problem.q, lower, upper, H, f, bu, bl, sense):
            return solve_qp(problem, "daqp")  # crossed bounds: the reference's message
        try:
            x, _, exitflag, _ = self._solve(H, f, self._A, bu, bl, sense)
        except Exception as exc:  # solver-side failure is a runtime condition, not a bug
            return QPResult(None, False, f"daqp raised {type(exc).__name__}: {exc}")
        if exitflag <= 0:
            return QPResult(None, False, "daqp found no solution (infeasible or failed)")
        x = np.asarray(x, dtype=float)
        worst = _box_violation(x, lower, upper)
        if not worst <= 1e-6:  # NaN too
            return QPResult(None, False, "daqp found no solution (infeasible or failed)"
                            if not np.isfinite(x).all() else
                            f"daqp solution violates the constraints by {worst:.2e} rad/s")
        return QPResult(x, True)


def _solve_daqp(P: np.ndarray, q: np.ndarray, G: np.ndarray | None, h: np.ndarray | None,
                lb: np.ndarray, ub: np.ndarray) -> np.ndarray | None:
    """DAQP called directly with the arrays qpsolvers would hand it (box rows first, then
    ``G x <= h`` with lower -1e30, sense 0), without qpsolvers' per-call bookkeeping: the
    same solve, bit for bit (tested against ``qpsolvers.solve_qp(..., solver="daqp")``).

    Returns:
        The minimiser, or None when DAQP reports no solution (exit flag <= 0).
    """
    import daqp  # installed with qpsolvers' daqp extra; check_solver has vetted it

    n = q.size
    m = 0 if G is None else G.shape[0]
    bupper = np.empty(n + m)
    blower = np.full(n + m, -1e30)
    bupper[:n] = ub
    blower[:n] = lb
    if m:
        assert G is not None and h is not None
        bupper[n:] = h
        A = G
    else:
        A = np.zeros((0, n))
    sense = np.zeros(n + m, dtype=np.intc)
    x, _, exitflag, _ = daqp.solve(P, q, A, bupper, blower, sense)
    return np.asarray(x, dtype=float) if exitflag > 0 else None
