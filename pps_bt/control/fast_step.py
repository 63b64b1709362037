"""The band-free control step's QP, assembled in one compiled call (the controller's hot path).

:func:`pps_bt.control.problem.build_problem` (and the controller's
``_assemble_without_bands``) build Eq. (3.2) from mink's tasks and limits: the hand
:class:`mink.FrameTask` residual (an SE(3) log, its right Jacobian and the site
Jacobian, each a separate NumPy or C-extension call), the :class:`mink.PostureTask`
error, the position-limit box and the PPS box. Each of those calls is cheap; their
Python overhead is not: about 40 array calls per period, more than the arithmetic of a
7-DoF problem. :class:`FastProblemBuilder` writes the same numbers in one numba kernel
from the MjData arrays (``qpos``, ``site_xpos``/``site_xmat``, ``xaxis``/``xanchor``):

* the hand site's world-aligned Jacobian from the hinge axes, column ``j`` =
  ``[a_j × (p_site - x_j); a_j]`` for the joints on the hand's chain (what
  ``mj_jacSite`` gives for hinges), rotated into the site frame (mink's
  ``get_frame_jacobian``);
* the frame task error :math:`e = \\log(T_{0b}^{-1} T_{0t})` and Jacobian
  :math:`-J_{\\log}(T_{0t}^{-1} T_{0b})\\, {}_bJ`, ported line by line from mink's
  ``_lie_ops_c`` (``se3_rminus``, ``se3_jlog``, quaternion from rotation matrix);
* the weighted residual ``(cost J, cost (-gain e), lm_damping |cost gain e|²)`` of both
  tasks (the posture Jacobian of hinge joints is its cost times the identity);
* the position-limit box ``gain (q_L - q) / T_S, gain (q_U - q) / T_S`` intersected with
  the PPS bounds, which stay the rule's own (:meth:`PPSLimit.bounds`, passed in);
* the objective in the form DAQP takes, ``P = 2 (WᵀW + ρ I)``, ``q = -2 Wᵀb``.

mink stays the reference: the tests compare every array with ``build_problem`` on seeded
random states (1e-10), and the controller uses mink's generic path whenever the problem
has tolerance bands (coupled rows) or a model this kernel does not cover (a non-hinge
controlled joint, ``nq != nv``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import mujoco
import numba
import numpy as np
from numba import types

from pps_bt.control.control_model import chain_dofs
from pps_bt.control.errors import ControllerConfigError
from pps_bt.control.pps_limit import _bounds_loop
from pps_bt.control.problem import ControlProblem

if TYPE_CHECKING:
    import mink

__all__ = ["FastProblemBuilder", "compose_q", "limit_rows", "pack_points", "pack_rows",
           "supports"]

_EPS = 1e-10  # mink's _lie_ops_c EPS

# params header slots
_NV, _N, _SITE, _DT, _DAMPING, _HAND_GAIN, _HAND_LM, _POST_GAIN, _POST_LM, _LIMIT_GAIN = range(10)
_HEADER = 10
# per-controlled-joint blocks after the header: dof, joint id, on hand chain, qpos adr,
# lower q limit, upper q limit; then the posture cost (nv)
_BLOCKS = 6


@numba.njit(fastmath=False, cache=True)
def _quat_mul(a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float,
              b3: float) -> tuple[float, float, float, float]:
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@numba.njit(fastmath=False, cache=True)
def _quat_rotate(v0: float, v1: float, v2: float, w: float, x: float, y: float, z: float
                 ) -> tuple[float, float, float]:
    tx = 2.0 * (y * v2 - z * v1)
    ty = 2.0 * (z * v0 - x * v2)
    tz = 2.0 * (x * v1 - y * v0)
    return (v0 + w * tx + (y * tz - z * ty),
            v1 + w * ty + (z * tx - x * tz),
            v2 + w * tz + (x * ty - y * tx))


@numba.njit(fastmath=False, cache=True)
def _inverse_multiply(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a⁻¹ ∘ b`` for wxyz_xyz (7,) poses (mink ``_se3_inverse_multiply``)."""
    i0, i1, i2, i3 = a[0], -a[1], -a[2], -a[3]
    t0, t1, t2 = _quat_rotate(-a[4], -a[5], -a[6], i0, i1, i2, i3)
    out[0], out[1], out[2], out[3] = _quat_mul(i0, i1, i2, i3, b[0], b[1], b[2], b[3])
    r0, r1, r2 = _quat_rotate(b[4], b[5], b[6], i0, i1, i2, i3)
    out[4] = r0 + t0
    out[5] = r1 + t1
    out[6] = r2 + t2


@numba.njit(fastmath=False, cache=True)
def _mat_to_quat(R: np.ndarray, out: np.ndarray) -> None:
    """Unit quaternion wxyz of a row-major (9,) rotation (mink ``mat33_to_quat``)."""
    tr = R[0] + R[4] + R[8]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w, x, y, z = 0.25 * s, (R[7] - R[5]) / s, (R[2] - R[6]) / s, (R[3] - R[1]) / s
    elif R[0] > R[4] and R[0] > R[8]:
        s = math.sqrt(1.0 + R[0] - R[4] - R[8]) * 2.0
        w, x, y, z = (R[7] - R[5]) / s, 0.25 * s, (R[1] + R[3]) / s, (R[2] + R[6]) / s
    elif R[4] > R[8]:
        s = math.sqrt(1.0 + R[4] - R[0] - R[8]) * 2.0
        w, x, y, z = (R[2] - R[6]) / s, (R[1] + R[3]) / s, 0.25 * s, (R[5] + R[7]) / s
    else:
        s = math.sqrt(1.0 + R[8] - R[0] - R[4]) * 2.0
        w, x, y, z = (R[3] - R[1]) / s, (R[2] + R[6]) / s, (R[5] + R[7]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n > 0.0:
        inv = 1.0 / n
        w, x, y, z = w * inv, x * inv, y * inv, z * inv
    out[0], out[1], out[2], out[3] = w, x, y, z


@numba.njit(fastmath=False, cache=True)
def _skew(v0: float, v1: float, v2: float, out: np.ndarray) -> None:
    out[0], out[1], out[2] = 0.0, -v2, v1
    out[3], out[4], out[5] = v2, 0.0, -v0
    out[6], out[7], out[8] = -v1, v0, 0.0


@numba.njit(fastmath=False, cache=True)
def _mat_mul(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> None:
    """``C = A B`` for row-major (9,) matrices."""
    for i in range(3):
        for j in range(3):
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j]


@numba.njit(fastmath=False, cache=True)
def _se3_log(T: np.ndarray, out: np.ndarray) -> None:
    """Tangent ``[v; ω]`` (6,) of a wxyz_xyz pose (mink ``_se3_log``)."""
    q0, q1, q2, q3 = T[0], T[1], T[2], T[3]
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    norm = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    v0, v1, v2 = q1, q2, q3
    if norm > 0.0:
        inv = 1.0 / norm
        v0, v1, v2 = v0 * inv, v1 * inv, v2 * inv
    if norm < _EPS:
        w0 = w1 = w2 = 0.0
    else:
        angle = 2.0 * math.atan2(norm, q0)
        w0, w1, w2 = angle * v0, angle * v1, angle * v2
    theta = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    t2 = theta * theta
    skw = np.empty(9)
    skw2 = np.empty(9)
    _skew(w0, w1, w2, skw)
    _mat_mul(skw, skw, skw2)
    if t2 < _EPS:
        coeff = 1.0 / 12.0
        vinv = np.empty(9)
        for i in range(9):
            vinv[i] = -0.5 * skw[i] + skw2[i] / 12.0
    else:
        half = 0.5 * theta
        coeff = (1.0 - 0.5 * theta * math.cos(half) / math.sin(half)) / t2
        vinv = np.empty(9)
        for i in range(9):
            vinv[i] = -0.5 * skw[i] + coeff * skw2[i]
    vinv[0] += 1.0
    vinv[4] += 1.0
    vinv[8] += 1.0
    for i in range(3):
        out[i] = vinv[3 * i] * T[4] + vinv[3 * i + 1] * T[5] + vinv[3 * i + 2] * T[6]
    out[3], out[4], out[5] = w0, w1, w2


@numba.njit(fastmath=False, cache=True)
def _ljacinv(w: np.ndarray, out: np.ndarray) -> None:
    """SO(3) left Jacobian inverse (9,) of ω (3,) (mink ``so3_ljacinv``)."""
    inner = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    theta = math.sqrt(inner)
    t2 = theta * theta
    if theta < _EPS:
        beta = (1.0 / 12.0) * (1.0 + t2 / 60.0 * (1.0 + t2 / 42.0 * (1.0 + t2 / 40.0)))
    else:
        beta = (1.0 / t2) * (1.0 - (theta * math.sin(theta) / (2.0 * (1.0 - math.cos(theta)))))
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = beta * (w[i] * w[j] - (inner if i == j else 0.0))
    a0, a1, a2 = -0.5 * w[0], -0.5 * w[1], -0.5 * w[2]
    out[1] += -a2
    out[2] += a1
    out[3] += a2
    out[5] += -a0
    out[6] += -a1
    out[7] += a0
    out[0] += 1.0
    out[4] += 1.0
    out[8] += 1.0


@numba.njit(fastmath=False, cache=True)
def _get_q(c: np.ndarray, Q: np.ndarray) -> None:
    """The Q block (9,) of the SE(3) Jacobian of ``c = [v; ω]`` (mink ``_getQ``)."""
    w0, w1, w2 = c[3], c[4], c[5]
    theta = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    t2 = theta * theta
    A = 0.5
    if t2 < _EPS:
        B = (1.0 / 6.0) + (1.0 / 120.0) * t2
        C = -(1.0 / 24.0) + (1.0 / 720.0) * t2
        D = -(1.0 / 60.0)
    else:
        t4 = t2 * t2
        st = math.sin(theta)
        ct = math.cos(theta)
        B = (theta - st) / (t2 * theta)
        C = (1.0 - 0.5 * t2 - ct) / t4
        D = (2.0 * theta - 3.0 * st + theta * ct) / (2.0 * t4 * theta)
    V = np.empty(9)
    W = np.empty(9)
    _skew(c[0], c[1], c[2], V)
    _skew(w0, w1, w2, W)
    VW = np.empty(9)
    WV = np.empty(9)
    WVW = np.empty(9)
    VWW = np.empty(9)
    VWW_T = np.empty(9)
    WVWW = np.empty(9)
    WWVW = np.empty(9)
    _mat_mul(V, W, VW)
    for i in range(3):
        for j in range(3):
            WV[3 * i + j] = VW[3 * j + i]
    _mat_mul(WV, W, WVW)
    _mat_mul(VW, W, VWW)
    for i in range(3):
        for j in range(3):
            VWW_T[3 * i + j] = VWW[3 * j + i]
    _mat_mul(WVW, W, WVWW)
    _mat_mul(W, WVW, WWVW)
    for i in range(9):
        Q[i] = (A * V[i] + B * (WV[i] + VW[i] + WVW[i])
                - C * (VWW[i] - VWW_T[i] - 3.0 * WVW[i]) + D * (WVWW[i] + WWVW[i]))


@numba.njit(fastmath=False, cache=True)
def _se3_jlog(T: np.ndarray, out: np.ndarray) -> None:
    """Right Jacobian inverse of the log (6, 6) of a wxyz_xyz pose (mink ``_se3_jlog``)."""
    tangent = np.empty(6)
    _se3_log(T, tangent)
    neg = -tangent
    for i in range(6):
        for j in range(6):
            out[i, j] = 0.0
    theta_sq = neg[3] * neg[3] + neg[4] * neg[4] + neg[5] * neg[5]
    if theta_sq < _EPS:
        for i in range(6):
            out[i, i] = 1.0
        return
    Q = np.empty(9)
    _get_q(neg, Q)
    lji = np.empty(9)
    _ljacinv(neg[3:], lji)
    for i in range(3):
        for j in range(3):
            out[i, j] = lji[3 * i + j]
            out[i + 3, j + 3] = lji[3 * i + j]
    QJ = np.empty(9)
    JQJ = np.empty(9)
    _mat_mul(Q, lji, QJ)
    _mat_mul(lji, QJ, JQJ)
    for i in range(3):
        for j in range(3):
            out[i, j + 3] = -JQJ[3 * i + j]


def _qp_kernel(qpos: np.ndarray, site_xpos: np.ndarray, site_xmat: np.ndarray,
               xaxis: np.ndarray, xanchor: np.ndarray, target: np.ndarray,
               hand_cost: np.ndarray, posture_target: np.ndarray, pps_lower: np.ndarray,
               pps_upper: np.ndarray, params: np.ndarray) -> np.ndarray:
    """The band-free QP of one period (see the module docstring) as one flat array.

    Returns:
        ``[rho, W (m n, row-major), b (m), lower (n), upper (n), P (n n), q (n)]`` with
        ``m = 6 + nv`` rows: the hand task's 6, then the posture task's nv.
    """
    nv, n, site = int(params[_NV]), int(params[_N]), int(params[_SITE])
    dt, damping = params[_DT], params[_DAMPING]
    m = 6 + nv
    out = np.empty(1 + m * n + m + 2 * n + n * n + n)
    W = out[1:1 + m * n].reshape((m, n))
    b = out[1 + m * n:1 + m * n + m]
    at = 1 + m * n + m
    lower = out[at:at + n]
    upper = out[at + n:at + 2 * n]
    P = out[at + 2 * n:at + 2 * n + n * n].reshape((n, n))
    qv = out[at + 2 * n + n * n:]
    dof = params[_HEADER:_HEADER + n]
    jnt = params[_HEADER + n:_HEADER + 2 * n]
    chain = params[_HEADER + 2 * n:_HEADER + 3 * n]
    qadr = params[_HEADER + 3 * n:_HEADER + 4 * n]
    lo_q = params[_HEADER + 4 * n:_HEADER + 5 * n]
    up_q = params[_HEADER + 5 * n:_HEADER + 6 * n]
    posture_cost = params[_HEADER + _BLOCKS * n:_HEADER + _BLOCKS * n + nv]
    R = site_xmat[site]
    # frame pose (mink xmat_xpos_to_wxyz_xyz) and the task error log(F⁻¹ T)
    frame = np.empty(7)
    _mat_to_quat(R, frame)
    frame[4], frame[5], frame[6] = site_xpos[site, 0], site_xpos[site, 1], site_xpos[site, 2]
    tmp = np.empty(7)
    _inverse_multiply(frame, target, tmp)
    error = np.empty(6)
    _se3_log(tmp, error)
    _inverse_multiply(target, frame, tmp)
    jlog = np.empty((6, 6))
    _se3_jlog(tmp, jlog)
    # site Jacobian (world-aligned, as mj_jacSite) rotated into the site frame
    jac = np.zeros((6, n))
    px, py, pz = site_xpos[site, 0], site_xpos[site, 1], site_xpos[site, 2]
    for j in range(n):
        if chain[j] == 0.0:
            continue
        k = int(jnt[j])
        ax, ay, az = xaxis[k, 0], xaxis[k, 1], xaxis[k, 2]
        dx, dy, dz = px - xanchor[k, 0], py - xanchor[k, 1], pz - xanchor[k, 2]
        lx, ly, lz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
        for r in range(3):  # Rᵀ v: R is row-major R_world_site
            jac[r, j] = R[r] * lx + R[3 + r] * ly + R[6 + r] * lz
            jac[3 + r, j] = R[r] * ax + R[3 + r] * ay + R[6 + r] * az
    gain = params[_HAND_GAIN]
    sq_h = 0.0
    for r in range(6):
        c = hand_cost[r]
        for j in range(n):
            s = 0.0
            for k in range(6):
                s += -jlog[r, k] * jac[k, j]
            W[r, j] = (c * s) * dt
        b[r] = c * (-gain * error[r])
        sq_h += b[r] * b[r]
    gain_p = params[_POST_GAIN]
    sq_p = 0.0
    for d in range(nv):
        c = posture_cost[d]
        b[6 + d] = c * (-gain_p * (qpos[d] - posture_target[d]))
        sq_p += b[6 + d] * b[6 + d]
        for j in range(n):
            W[6 + d, j] = 0.0
    for j in range(n):
        d = int(dof[j])
        W[6 + d, j] = posture_cost[d] * dt
    mu = damping + params[_HAND_LM] * sq_h + params[_POST_LM] * sq_p
    rho = mu * dt * dt
    out[0] = rho
    limit_gain = params[_LIMIT_GAIN]
    for j in range(n):
        q = qpos[int(qadr[j])]
        lower[j] = max(limit_gain * (lo_q[j] - q) / dt, pps_lower[j])
        upper[j] = min(limit_gain * (up_q[j] - q) / dt, pps_upper[j])
    for i in range(n):
        s = 0.0
        for r in range(m):
            s += W[r, i] * b[r]
        qv[i] = s * -2.0
        for j in range(i, n):
            s = 0.0
            for r in range(m):
                s += W[r, i] * W[r, j]
            if i == j:
                s += rho
            P[i, j] = 2.0 * s
            P[j, i] = 2.0 * s
    return out


_RO1 = types.Array(types.float64, 1, "C", readonly=True)
_RO2 = types.Array(types.float64, 2, "C", readonly=True)


def _compile() -> Any:
    """``_qp_kernel`` compiled once for its argument types (read-only types accept
    writeable arrays too), cached on disk when numba can (else compiled in memory: a few
    seconds at start-up, nothing else changes)."""
    sig = [(_RO1, _RO2, _RO2, _RO2, _RO2, _RO1, _RO1, _RO1, _RO1, _RO1, _RO1)]
    try:
        return numba.njit(sig, cache=True, fastmath=False)(_qp_kernel)
    except Exception:  # noqa: BLE001 - an unusable cache: the same compile without it
        return numba.njit(sig, cache=False, fastmath=False)(_qp_kernel)


_qp_compiled = _compile()


def _compose_q_loop(held: np.ndarray, qadr: np.ndarray, measured: np.ndarray,
                    reference: np.ndarray, max_lag: float, qpos: np.ndarray,
                    out: np.ndarray) -> int:
    """The step's configuration into ``out`` (nq,): ``held`` with the controlled joints
    (``qadr``) at ``reference`` when it is within ``max_lag`` [rad] of ``measured``
    everywhere (``reference`` empty: none yet), else at ``measured``.

    Returns:
        -1 if ``measured`` is not finite, 0 if ``out`` equals ``qpos`` (the kinematics
        of the data are already those of the step), else 1.
    """
    n = measured.shape[0]
    for i in range(n):
        if not math.isfinite(measured[i]):
            return -1
    use_ref = reference.shape[0] == n
    if use_ref:
        for i in range(n):
            if not abs(reference[i] - measured[i]) <= max_lag:
                use_ref = False
                break
    for i in range(held.shape[0]):
        out[i] = held[i]
    for i in range(n):
        out[qadr[i]] = reference[i] if use_ref else measured[i]
    for i in range(out.shape[0]):
        if out[i] != qpos[i]:
            return 1
    return 0


def _compile_compose() -> Any:
    i1 = types.Array(types.int64, 1, "C", readonly=True)
    sig = [(_RO1, i1, _RO1, _RO1, types.float64, _RO1, types.Array(types.float64, 1, "C"))]
    try:
        return numba.njit(sig, cache=True, fastmath=False)(_compose_q_loop)
    except Exception:  # noqa: BLE001 - an unusable cache: the same compile without it
        return numba.njit(sig, cache=False, fastmath=False)(_compose_q_loop)


compose_q = _compile_compose()
"""Compiled :func:`_compose_q_loop` (one call instead of a dozen array operations)."""


def _pack_points_loop(rows: np.ndarray, prox: np.ndarray, params: np.ndarray) -> np.ndarray:
    """The array part of :meth:`PPSLimit.set_points` in one loop (for
    :meth:`PPSLimit.set_points_fast`).

    Args:
        rows: (k, 8) ``[p_root (3), n_root (3), activation, tactile (0/1)]`` of the points
            with a > 0, already checked in (0, 1].
        prox: (k, n) proximal masks (bool).
        params: ``[V_C, K_visual, K_tactile, normalised (0/1), activation floor a_0,
            lever floor ℓ² (0 for the published rule)]``.

    Returns:
        (k + 1, 8 + n): the limit's packed rows ``[P × n, n, -V_C K drive, ℓ², prox]`` and
        a last row holding the active mask (``any`` of the proximal masks) in its last n
        columns and, in column 0, ``sum(P) + sum(n)`` (not finite: a bad vector).
    """
    k, n = rows.shape[0], prox.shape[1]
    out = np.zeros((k + 1, 8 + n))
    total = 0.0
    v_c, k_vis, k_tac, normalised, a0, floor = (params[0], params[1], params[2], params[3],
                                                 params[4], params[5])
    for i in range(k):
        px, py, pz = rows[i, 0], rows[i, 1], rows[i, 2]
        nx, ny, nz = rows[i, 3], rows[i, 4], rows[i, 5]
        total += px + py + pz + nx + ny + nz
        out[i, 0] = py * nz - pz * ny
        out[i, 1] = pz * nx - px * nz
        out[i, 2] = px * ny - py * nx
        out[i, 3], out[i, 4], out[i, 5] = nx, ny, nz
        tactile = rows[i, 7] != 0.0
        drive = rows[i, 6]
        if normalised != 0.0 and not tactile:
            drive = (drive - a0) / (1.0 - a0)  # < 0 below a0: an approach cap
        out[i, 6] = (-v_c * (k_tac if tactile else k_vis)) * drive
        out[i, 7] = floor
        for j in range(n):
            if prox[i, j]:
                out[i, 8 + j] = 1.0
                out[k, 8 + j] = 1.0
    out[k, 0] = total
    return out


def _compile_pack() -> Any:
    sig = [(_RO2, types.Array(types.boolean, 2, "C", readonly=True), _RO1)]
    try:
        return numba.njit(sig, cache=True, fastmath=False)(_pack_points_loop)
    except Exception:  # noqa: BLE001 - an unusable cache: the same compile without it
        return numba.njit(sig, cache=False, fastmath=False)(_pack_points_loop)


pack_points = _compile_pack()
"""Compiled :func:`_pack_points_loop`."""


@numba.njit(fastmath=False, cache=True)
def _pack_rows_into(rows: np.ndarray, links: np.ndarray, params: np.ndarray,
                    out: np.ndarray, flags: np.ndarray) -> None:
    """:func:`_pack_points_loop` for points given as packed rows, with the checks of
    :meth:`PPSLimit.set_points`, into ``out`` (zeros, (k + 3, 8 + n)) and ``flags``
    ((k + 1, n) bool).

    Args:
        rows: (k, 9) ``[p_root (3), n_root (3), activation, tactile (0/1), link index]``.
        links: (L, 2 + n) per link of the rows' link table ``[known (0/1), body id,
            proximal mask (n, 0/1)]``.
        params: as :func:`_pack_points_loop`.
        out: receives the packed rows of the points with a > 0 (in order, the first k'
            rows) and in row k ``[sum(P) + sum(n), status, k']`` then the active mask in
            the last n columns. ``status`` is 0, or 1 when :meth:`PPSLimit.set_points`
            would raise on these points (a NaN or > 1 activation, an unknown link, a link
            index out of the table): the caller then lets it raise. A non-finite sum
            means a bad vector. Rows k + 1, k + 2 are left for the bounds.
        flags: receives the proximal masks of the kept points (first k' rows, the rest
            False) and the active mask (row k).
    """
    k, n = rows.shape[0], links.shape[1] - 2
    total = 0.0
    v_c, k_vis, k_tac, normalised, a0, floor = (params[0], params[1], params[2], params[3],
                                                 params[4], params[5])
    for i in range(k + 1):
        for j in range(n):
            flags[i, j] = False
    kept = 0
    for i in range(k):
        a = rows[i, 6]
        if not a > 0.0:
            if a != a:
                out[k, 1] = 1.0
                return
            continue
        link = rows[i, 8]
        if a > 1.0 or not (0.0 <= link < links.shape[0]) or links[int(link), 0] == 0.0:
            out[k, 1] = 1.0
            return
        li = int(link)
        px, py, pz = rows[i, 0], rows[i, 1], rows[i, 2]
        nx, ny, nz = rows[i, 3], rows[i, 4], rows[i, 5]
        total += px + py + pz + nx + ny + nz
        r = kept
        out[r, 0] = py * nz - pz * ny
        out[r, 1] = pz * nx - px * nz
        out[r, 2] = px * ny - py * nx
        out[r, 3], out[r, 4], out[r, 5] = nx, ny, nz
        tactile = rows[i, 7] != 0.0
        drive = a
        if normalised != 0.0 and not tactile:
            drive = (drive - a0) / (1.0 - a0)  # < 0: an approach cap (as set_points)
        out[r, 6] = (-v_c * (k_tac if tactile else k_vis)) * drive
        out[r, 7] = floor
        for j in range(n):
            if links[li, 2 + j] != 0.0:
                out[r, 8 + j] = 1.0
                out[k, 8 + j] = 1.0
                flags[r, j] = True
                flags[k, j] = True
        kept += 1
    out[k, 0] = total
    out[k, 2] = kept


def _pack_rows_loop(rows: np.ndarray, links: np.ndarray, params: np.ndarray,
                    flags: np.ndarray) -> np.ndarray:
    """:func:`_pack_rows_into` on a fresh (k + 3, 8 + n) array, returned."""
    out = np.zeros((rows.shape[0] + 3, 8 + links.shape[1] - 2))
    _pack_rows_into(rows, links, params, out, flags)
    return out


# the bounds rule itself (pps_limit._bounds_loop), compiled to be called from a kernel
_bounds_rule = numba.njit(fastmath=False, cache=True)(_bounds_loop)


def _limit_rows_loop(rows: np.ndarray, links: np.ndarray, const: np.ndarray,
                     xaxis: np.ndarray, xanchor: np.ndarray, qpos: np.ndarray,
                     flags: np.ndarray) -> np.ndarray:
    """:func:`_pack_rows_loop`, then the bounds of the kept points (the rule of
    :func:`pps_bt.control.pps_limit._bounds_loop`, called as it is) into rows k + 1
    (lower) and k + 2 (upper), first n columns, when the points are valid and some count.

    Args:
        const: ``[params (6) of _pack_points_loop, joints (7 n) of _bounds_loop,
            row-major]``.
        xaxis, xanchor, qpos: the data's joint axes, anchors and positions.
    """
    k, n = rows.shape[0], links.shape[1] - 2
    out = np.zeros((k + 3, 8 + n))
    _pack_rows_into(rows, links, const[:6], out, flags)
    kept = int(out[k, 2])
    if out[k, 1] != 0.0 or not math.isfinite(out[k, 0]) or kept == 0:
        return out
    b = _bounds_rule(out[:kept], const[6:].reshape((7, n)), xaxis, xanchor, qpos)
    for j in range(n):
        out[k + 1, j] = b[0, j]
        out[k + 2, j] = b[1, j]
    return out


def _compile_pack_rows() -> tuple[Any, Any]:
    bool2 = types.Array(types.boolean, 2, "C")
    rw2 = types.Array(types.float64, 2, "C")
    rw1 = types.Array(types.float64, 1, "C")
    sigs = ([(_RO2, _RO2, _RO1, bool2)], [(_RO2, _RO2, _RO1, rw2, rw2, rw1, bool2)])
    try:
        return (numba.njit(sigs[0], cache=True, fastmath=False)(_pack_rows_loop),
                numba.njit(sigs[1], cache=True, fastmath=False)(_limit_rows_loop))
    except Exception:  # noqa: BLE001 - an unusable cache: the same compile without it
        return (numba.njit(sigs[0], cache=False, fastmath=False)(_pack_rows_loop),
                numba.njit(sigs[1], cache=False, fastmath=False)(_limit_rows_loop))


pack_rows, limit_rows = _compile_pack_rows()
"""Compiled :func:`_pack_rows_loop` and :func:`_limit_rows_loop`."""


def supports(model: mujoco.MjModel, dofs: np.ndarray) -> bool:
    """True when the kernel covers this model: ``nq == nv``, every joint a hinge or a
    slide (posture error ``q - q_target``) and every controlled joint a hinge."""
    types_ = model.jnt_type
    simple = bool(np.isin(types_, (mujoco.mjtJoint.mjJNT_HINGE,
                                   mujoco.mjtJoint.mjJNT_SLIDE)).all())
    hinges = bool((types_[model.dof_jntid[dofs]] == mujoco.mjtJoint.mjJNT_HINGE).all())
    return model.nq == model.nv and simple and hinges


class FastProblemBuilder:
    """The controller's band-free :class:`ControlProblem` in one compiled call.

    Holds the fixed part of the problem (joint indices, limits, costs of the posture
    task) packed once; every period reads the hand task's current cost (its orientation
    cost changes when a target has no orientation), the targets and the PPS bounds.

    Args:
        configuration: the controller's mink configuration (its model and data).
        hand_task: the hand frame task (a site frame).
        posture_task: the posture task (cost fixed at construction).
        position_limit: mink's configuration limit (its gain and joint ranges).
        dofs: (n,) tangent indices of the controlled joints.
        joint_names: their names, same order.
        dt: control period [s].
        damping: mink's Levenberg-Marquardt damping on the step.

    Raises:
        ControllerConfigError: the model is not one the kernel covers (see
            :func:`supports`) or the hand task is not on a site.
    """

    def __init__(self, configuration: mink.Configuration, hand_task: mink.FrameTask,
                 posture_task: mink.PostureTask, position_limit: mink.ConfigurationLimit,
                 dofs: np.ndarray, joint_names: tuple[str, ...], dt: float,
                 damping: float) -> None:
        model = configuration.model
        if not supports(model, dofs):
            raise ControllerConfigError(
                "the compiled step needs nq == nv, hinge or slide joints and hinge controlled "
                "joints; use the mink path (ControllerConfig(fast_step=False))")
        if hand_task.frame_type != "site":
            raise ControllerConfigError(
                f"the compiled step reads a site frame, the hand task is a {hand_task.frame_type}")
        self.configuration = configuration
        self.hand_task = hand_task
        self.posture_task = posture_task
        self.joint_names = tuple(joint_names)
        self.dt = float(dt)
        n = len(dofs)
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, hand_task.frame_name)
        chain = chain_dofs(model, int(model.site_bodyid[site]))
        jnt = model.dof_jntid[dofs]
        qadr = model.jnt_qposadr[jnt]
        limited = np.zeros(model.nv, dtype=bool)
        limited[position_limit.indices] = True
        lo_q = np.where(limited[dofs], position_limit.lower[qadr], -np.inf)
        up_q = np.where(limited[dofs], position_limit.upper[qadr], np.inf)
        header = np.zeros(_HEADER)
        header[_NV], header[_N], header[_SITE] = model.nv, n, site
        header[_DT], header[_DAMPING] = dt, damping
        header[_HAND_GAIN], header[_HAND_LM] = hand_task.gain, hand_task.lm_damping
        header[_POST_GAIN], header[_POST_LM] = posture_task.gain, posture_task.lm_damping
        header[_LIMIT_GAIN] = position_limit.gain
        params = np.concatenate([
            header, np.asarray(dofs, dtype=float), jnt.astype(float),
            np.array([1.0 if int(d) in chain else 0.0 for d in dofs]), qadr.astype(float),
            lo_q, up_q, np.asarray(posture_task.cost, dtype=float)])
        params.setflags(write=False)
        self._params = params
        self._n, self._m = n, m = n, 6 + model.nv
        at = 1 + m * n + m  # the kernel's output layout
        self._slices = (slice(1, 1 + m * n), slice(1 + m * n, at), slice(at, at + n),
                        slice(at + n, at + 2 * n), slice(at + 2 * n, at + 2 * n + n * n),
                        slice(at + 2 * n + n * n, at + 3 * n + n * n))
        # MjData's arrays, fetched once (each attribute access builds a new view)
        data = configuration.data
        self._data_arrays = (data.qpos, data.site_xpos, data.site_xmat, data.xaxis,
                             data.xanchor)
        self._empty_G = np.zeros((0, n))
        self._empty_G.setflags(write=False)
        self._empty_h = np.zeros(0)
        self._empty_h.setflags(write=False)

    def build(self, target: np.ndarray, pps_lower: np.ndarray, pps_upper: np.ndarray
              ) -> ControlProblem:
        """This period's problem at the configuration's current state.

        Args:
            target: (7,) hand target ``wxyz_xyz`` (unit quaternion, position [m]), root
                frame; float64, C-contiguous, writeable.
            pps_lower: (n,) PPS lower velocity bounds [rad/s] (read-only float64).
            pps_upper: (n,) PPS upper velocity bounds [rad/s] (read-only float64).

        Returns:
            The same problem as the controller's mink assembly without bands.
        """
        out = _qp_compiled(*self._data_arrays, target, self.hand_task.cost,
                           self.posture_task.target_q, pps_lower, pps_upper, self._params)
        out.setflags(write=False)
        W, b, lower, upper, P, q = self._slices
        return ControlProblem.trusted(
            self.joint_names, self.dt, out[W].reshape(self._m, self._n), out[b],
            float(out[0]), out[lower], out[upper], self._empty_G, self._empty_h,
            out[P].reshape(self._n, self._n), out[q])
