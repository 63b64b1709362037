"""The slow, plain references the compiled control step is tested against.

* :func:`mink_problem`: the step's QP assembled from mink's own tasks and limits
  (``FrameTask``, ``PostureTask``, ``ConfigurationLimit``, ``VelocityLimit``, the
  ``PPSLimit`` and ``ToleranceBandLimit`` through their ``compute_qp_inequalities``): every
  single-joint row folded into the box, the others kept as coupled rows.
* :func:`reference_bounds`: the PPS bounds rule written out with one ``mj_jac`` per point.
* :func:`qpsolvers_solve`: the problem handed to qpsolvers (any solver it has).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mink
import mujoco
import numpy as np
import qpsolvers

from pps_bt.control import ControlProblem, PPSLimit, ReactiveController, TargetSample
from pps_bt.control.control_model import chain_dofs
from pps_bt.control.pps_limit import AvoidancePoint, VelocityBounds
from pps_bt.kernels.control import ZERO_REPULSION

_ZERO_TOL = 1e-12


def full_configuration(c: ReactiveController, q: Mapping[str, float]) -> np.ndarray:
    """``q`` on top of the model's zero configuration, as the controller reads a reset."""
    full = c.model.qpos0.copy()
    for name, value in q.items():
        if name in [c.model.joint(i).name for i in range(c.model.njnt)]:
            full[c.model.joint(name).qposadr[0]] = value
    return full


def build_problem(configuration: mink.Configuration, tasks: Sequence[mink.Task],
                  limits: Sequence[mink.Limit], dofs: np.ndarray, joint_names: Sequence[str],
                  dt: float, damping: float) -> ControlProblem:
    """mink's tasks and limits as a :class:`ControlProblem` on ``dofs`` (others frozen)."""
    Ws, bs, mu = [], [], float(damping)
    for task in tasks:
        W_t, b_t, mu_t = task.compute_qp_residual(configuration)
        Ws.append(W_t[:, dofs])
        bs.append(b_t)
        mu += mu_t
    W = dt * np.vstack(Ws)
    b = np.concatenate(bs)
    n = len(dofs)
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    G_rows, h_rows = [], []
    for limit in limits:
        con = limit.compute_qp_inequalities(configuration, dt)
        if con.inactive:
            continue
        G = con.G[:, dofs] * dt  # G Δq <= h with Δq = dt v
        h = con.h
        nz = np.abs(G) > _ZERO_TOL
        for i in np.flatnonzero(nz.sum(axis=1) == 1):
            j = int(np.argmax(nz[i]))
            value = h[i] / G[i, j]
            if G[i, j] > 0:
                upper[j] = min(upper[j], value)
            else:
                lower[j] = max(lower[j], value)
        multi = np.flatnonzero(nz.sum(axis=1) > 1)
        if multi.size:
            G_rows.append(G[multi])
            h_rows.append(h[multi])
    G_all = np.vstack(G_rows) if G_rows else np.zeros((0, n))
    h_all = np.concatenate(h_rows) if h_rows else np.zeros(0)
    return ControlProblem(tuple(joint_names), dt, W, b, mu * dt * dt, lower, upper, G_all, h_all)


def mink_problem(c: ReactiveController, target: TargetSample,
                 posture: Mapping[str, float]) -> ControlProblem:
    """The controller's last built period, assembled by mink at ``c.configuration``."""
    cfg = c.config
    R = target.R_root_hand
    hand = mink.FrameTask(c.hand_site, "site", cfg.position_cost,
                          cfg.orientation_cost if R is not None else 0.0, gain=cfg.task_gain)
    R_hand = c.hand_pose()[:3, :3] if R is None else R
    hand.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R_hand),
                                                           target.p_root_hand))
    post = mink.PostureTask(c.model, cost=cfg.posture_cost)
    post.set_target(full_configuration(c, posture))
    limits = [mink.ConfigurationLimit(c.model, gain=cfg.position_limit_gain),
              mink.VelocityLimit(c.model, {n: cfg.max_joint_speed for n in c.joint_names}),
              c.pps_limit, c.band_limit]
    return build_problem(c.configuration, [hand, post], limits, c.dofs, c.joint_names, cfg.dt,
                         cfg.damping)


def _lever(limit: PPSLimit, data: mujoco.MjData, point: AvoidancePoint) -> np.ndarray:
    """:math:`J_C^T n_C` of one point [m/rad] over the controlled joints."""
    jac = np.zeros((3, limit.model.nv))
    mujoco.mj_jac(limit.model, data, jac, None, np.asarray(point.p_root, dtype=float),
                  limit.model.body(point.link).id)
    return np.asarray(point.n_root, dtype=float) @ jac[:, limit.dofs]


def repulsion(limit: PPSLimit, data: mujoco.MjData, point: AvoidancePoint) -> np.ndarray:
    """:math:`s = -J_C^T n_C V_C K a` of one point [rad/s] (divided by
    :math:`\\max(\\|J_C^T n_C\\|^2, \\ell^2)` under the normalised rule)."""
    gain = limit.tactile_gain if point.tactile else limit.visual_gain
    lever = _lever(limit, data, point)
    a = float(point.activation)
    if limit.rule == "normalised" and not point.tactile:
        a = (a - limit.activation_floor) / (1.0 - limit.activation_floor)
    scale = -limit.avoidance_speed * gain * a
    if limit.rule == "normalised":
        scale /= max(float(lever @ lever), limit.lever_floor ** 2)
    return lever * scale


def reference_bounds(limit: PPSLimit, data: mujoco.MjData,
                     range_gain: float | None = None, dt: float | None = None) -> VelocityBounds:
    """The bounds rule of :mod:`pps_bt.control.pps_limit`, point by point."""
    n = len(limit.dofs)
    lower, upper = limit.v_lower.copy(), limit.v_upper.copy()
    active = np.zeros(n, dtype=bool)
    for point in limit.points:
        s = repulsion(limit, data, point)
        lever = _lever(limit, data, point)
        chain = chain_dofs(limit.model, point.link)
        for j in range(n):
            if int(limit.dofs[j]) not in chain:
                continue
            active[j] = True
            if abs(s[j]) <= ZERO_REPULSION:
                continue
            if lever[j] > 0.0:  # moving joint j up brings the point closer
                upper[j] = min(upper[j], max(limit.v_lower[j], s[j]))
            else:
                lower[j] = max(lower[j], min(limit.v_upper[j], s[j]))
    crossed = lower > upper
    mid = 0.5 * (lower + upper)
    lower, upper = np.where(crossed, mid, lower), np.where(crossed, mid, upper)
    if range_gain is not None and dt is not None:
        jnt = limit.model.dof_jntid[limit.dofs]
        q = data.qpos[limit.model.jnt_qposadr[jnt]]
        lo_q, up_q = limit.model.jnt_range[jnt, 0], limit.model.jnt_range[jnt, 1]
        lower = np.maximum(np.minimum(lower, range_gain * (up_q - q) / dt), limit.v_lower)
        upper = np.minimum(np.maximum(upper, range_gain * (lo_q - q) / dt), limit.v_upper)
    return VelocityBounds(lower, upper, active)


def qpsolvers_solve(problem: ControlProblem, solver: str = "daqp") -> np.ndarray | None:
    """The problem's minimiser from qpsolvers (objective scaled to unit trace), or None."""
    scale = 2.0 / max(float(np.trace(problem.P)), 1e-12)
    G = problem.G.copy() if problem.G.shape[0] else None
    h = problem.h.copy() if problem.G.shape[0] else None
    x = qpsolvers.solve_qp(scale * problem.P, scale * problem.q, G, h,
                           lb=problem.lower.copy(), ub=problem.upper.copy(), solver=solver)
    return None if x is None else np.asarray(x, dtype=float)
