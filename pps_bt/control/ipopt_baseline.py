"""The thesis' way of solving the step: Eq. (3.2) as a nonlinear program for IPOPT.

The reference the QP path is measured against. It takes a built
:class:`~pps_bt.control.problem.ControlProblem` (the same states, the same bounds) and
solves

.. math::

    \\min_{\\dot q} \\| W \\dot q - b \\|^2 + \\rho \\|\\dot q\\|^2
    \\quad\\text{s.t.}\\quad l \\le \\dot q \\le u, \\quad G \\dot q \\le h

with casadi's bundled IPOPT (interior point, exact Hessian), as the iCub's
``react-control`` module does every 20 ms. One casadi function is built per problem shape
(n variables, m residual rows, k coupled rows) and reused with the problem data as
parameters, so the per-step cost is the solve, not the symbolic build. The objective is
divided by :math:`\\operatorname{tr}(W^\\top W)` (same minimiser): unscaled, its curvature
is ~1e-4 and IPOPT's tolerance would leave ~1e-3 rad/s of slack in the redundant
directions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pps_bt.control.problem import ControlProblem, QPResult

__all__ = ["IpoptStepSolver", "IpoptOptions"]


@dataclass(frozen=True)
class IpoptOptions:
    """IPOPT settings.

    Attributes:
        tol: IPOPT's convergence tolerance (``tol``); 1e-9 so its answer can be compared
            with the QP's to 1e-3 rad/s.
        max_iter: iteration cap.
    """

    tol: float = 1e-9
    max_iter: int = 200


class IpoptStepSolver:
    """Solves :class:`ControlProblem` instances with IPOPT through casadi.

    Args:
        options: IPOPT settings.
    """

    def __init__(self, options: IpoptOptions | None = None) -> None:
        self.options = options if options is not None else IpoptOptions()
        self._solvers: dict[tuple[int, int, int], Any] = {}

    def _solver(self, n: int, m: int, k: int) -> Any:
        key = (n, m, k)
        if key not in self._solvers:
            import casadi as ca

            v = ca.SX.sym("v", n)
            W = ca.SX.sym("W", m, n)
            b = ca.SX.sym("b", m)
            rho = ca.SX.sym("rho")
            scale = ca.SX.sym("scale")
            G = ca.SX.sym("G", k, n)
            r = ca.mtimes(W, v) - b
            f = scale * (ca.dot(r, r) + rho * ca.dot(v, v))
            nlp = {"x": v, "p": ca.vertcat(ca.vec(W), b, rho, scale, ca.vec(G)), "f": f,
                   "g": ca.mtimes(G, v) if k else ca.SX(0, 1)}
            opts: dict[str, Any] = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                    "ipopt.tol": self.options.tol, "ipopt.max_iter": self.options.max_iter}
            self._solvers[key] = ca.nlpsol(f"react_step_{n}_{m}_{k}", "ipopt", nlp, opts)
        return self._solvers[key]

    def solve(self, problem: ControlProblem, v0: np.ndarray | None = None) -> QPResult:
        """Solve the problem; never raises on infeasibility (``found=False`` instead).

        Args:
            problem: the step's problem.
            v0: (n,) initial guess [rad/s]; the box centre when None.
        """
        n, m, k = problem.n, problem.W.shape[0], problem.G.shape[0]
        if not problem.box_consistent():
            return QPResult(None, False, "bounds cross: no velocity meets them")
        solver = self._solver(n, m, k)
        lo, up = problem.lower, problem.upper
        if v0 is None:
            v0 = np.clip(np.zeros(n), lo, up)
        scale = 1.0 / max(float(np.einsum("ij,ij->", problem.W, problem.W)), 1e-12)
        p = np.concatenate([problem.W.ravel(order="F"), problem.b, [problem.rho], [scale],
                            problem.G.ravel(order="F")])
        kwargs: dict[str, Any] = {"x0": v0, "p": p, "lbx": lo, "ubx": up}
        if k:
            kwargs.update(lbg=-np.inf, ubg=problem.h)
        sol = solver(**kwargs)
        stats = solver.stats()
        x = np.asarray(sol["x"], dtype=float).ravel()
        if not stats.get("success", False) or not np.isfinite(x).all():
            return QPResult(None, False, f"IPOPT: {stats.get('return_status', 'failed')}")
        if problem.violation(x) > 1e-6:
            return QPResult(None, False, f"IPOPT solution violates constraints by "
                            f"{problem.violation(x):.2e} rad/s")
        return QPResult(x, True)
