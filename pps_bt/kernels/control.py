"""The compiled loops of the control step: the QP of one period and the PPS velocity bounds.

:class:`pps_bt.control.problem.QPBuilder` and :class:`pps_bt.control.pps_limit.PPSLimit`
wrap these; the tests pin them to mink's tasks and limits and to a plain NumPy version of
the bounds rule (1e-10). They read MuJoCo's arrays directly (``qpos``,
``site_xpos``/``site_xmat``, ``xaxis``/``xanchor``) and assume hinge joints.

* :func:`qp`: the hand frame task (error :math:`\\log(T_{0b}^{-1} T_{0t})`, Jacobian
  :math:`-J_{\\log}(T_{0t}^{-1} T_{0b})\\, {}_bJ` with the site Jacobian from the hinge
  axes, ported from mink's ``_lie_ops_c``), the posture task, the position-limit box
  intersected with the PPS bounds and the objective in DAQP's form
  ``P = 2 (WᵀW + ρ I)``, ``q = -2 Wᵀb``;
* :func:`pack_points`: point rows (:data:`~pps_bt.kernels.point_rows.POINT_ROW`)
  checked and turned into the rule's rows ``[P × n, n, -V_C K drive, ℓ², proximal mask]``;
* :func:`bounds`: Eq. (3.4)/(4.4) on those rows (see :mod:`pps_bt.control.pps_limit`);
* :func:`configuration`: the step's joint configuration (the servo reference or the
  measurement, the held joints);
* :func:`daqp_inputs`, :func:`box_violation`: DAQP's arrays filled from a problem and the
  check of its answer (:class:`pps_bt.control.problem.DaqpSolver`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pps_bt.kernels.compile import B2, F1, F2, W1, W2, compile_kernel, helper
from pps_bt.kernels.point_rows import POINT_ROW

__all__ = ["QP_HEADER", "ZERO_REPULSION", "bounds", "box_violation", "configuration",
           "daqp_inputs", "pack_points", "qp"]

_EPS = 1e-10  # mink's _lie_ops_c EPS

ZERO_REPULSION = 1e-12
"""|s_j| [rad/s] at or below which a point leaves joint j's bounds alone (a zero lever arm:
the sign of a rounding-level s_j would otherwise decide which half of the range closes)."""

# params of qp(): header slots, then per controlled joint (n each): dof, joint id, on the
# hand's chain (0/1), qpos address, lower q limit, upper q limit; then the posture cost (nv)
_NV, _N, _SITE, _DT, _DAMPING, _HAND_GAIN, _POST_GAIN, _LIMIT_GAIN = range(8)
QP_HEADER = 8
"""Length of the header of :func:`qp`'s ``params``."""

_P, _NRM, _A, _TAC, _LINK = (POINT_ROW.p, POINT_ROW.n, POINT_ROW.activation, POINT_ROW.tactile,
                             POINT_ROW.link)


@helper
def _quat_mul(a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float,
              b3: float) -> tuple[float, float, float, float]:
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@helper
def _quat_rotate(v0: float, v1: float, v2: float, w: float, x: float, y: float, z: float
                 ) -> tuple[float, float, float]:
    tx = 2.0 * (y * v2 - z * v1)
    ty = 2.0 * (z * v0 - x * v2)
    tz = 2.0 * (x * v1 - y * v0)
    return (v0 + w * tx + (y * tz - z * ty),
            v1 + w * ty + (z * tx - x * tz),
            v2 + w * tz + (x * ty - y * tx))


@helper
def _inverse_multiply(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a⁻¹ ∘ b`` for wxyz_xyz (7,) poses (mink ``_se3_inverse_multiply``)."""
    i0, i1, i2, i3 = a[0], -a[1], -a[2], -a[3]
    t0, t1, t2 = _quat_rotate(-a[4], -a[5], -a[6], i0, i1, i2, i3)
    out[0], out[1], out[2], out[3] = _quat_mul(i0, i1, i2, i3, b[0], b[1], b[2], b[3])
    r0, r1, r2 = _quat_rotate(b[4], b[5], b[6], i0, i1, i2, i3)
    out[4] = r0 + t0
    out[5] = r1 + t1
    out[6] = r2 + t2


@helper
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


@helper
def _skew(v0: float, v1: float, v2: float, out: np.ndarray) -> None:
    out[0], out[1], out[2] = 0.0, -v2, v1
    out[3], out[4], out[5] = v2, 0.0, -v0
    out[6], out[7], out[8] = -v1, v0, 0.0


@helper
def _mat_mul(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> None:
    """``C = A B`` for row-major (9,) matrices."""
    for i in range(3):
        for j in range(3):
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j]


@helper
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


@helper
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


@helper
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


@helper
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
    """The band-free QP of one period as one flat array.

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
    h = QP_HEADER
    dof = params[h:h + n]
    jnt = params[h + n:h + 2 * n]
    chain = params[h + 2 * n:h + 3 * n]
    qadr = params[h + 3 * n:h + 4 * n]
    lo_q = params[h + 4 * n:h + 5 * n]
    up_q = params[h + 5 * n:h + 6 * n]
    posture_cost = params[h + 6 * n:h + 6 * n + nv]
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
    for r in range(6):
        c = hand_cost[r]
        for j in range(n):
            s = 0.0
            for k in range(6):
                s += -jlog[r, k] * jac[k, j]
            W[r, j] = (c * s) * dt
        b[r] = c * (-gain * error[r])
    gain_p = params[_POST_GAIN]
    for d in range(nv):
        c = posture_cost[d]
        b[6 + d] = c * (-gain_p * (qpos[d] - posture_target[d]))
        for j in range(n):
            W[6 + d, j] = 0.0
    for j in range(n):
        d = int(dof[j])
        W[6 + d, j] = posture_cost[d] * dt
    rho = damping * dt * dt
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


def _pack_points_loop(rows: np.ndarray, links: np.ndarray, params: np.ndarray,
                      flags: np.ndarray) -> np.ndarray:
    """Point rows checked and packed for :func:`bounds`.

    Args:
        rows: (k, 9) point rows (:data:`~pps_bt.kernels.point_rows.POINT_ROW`).
        links: (L, 2 + n) per link of the rows' link tuple ``[known (0/1), body id,
            proximal mask (n, 0/1)]``.
        params: ``[V_C, K_visual, K_tactile, normalised (0/1), activation floor a_0,
            lever floor ℓ² (0 for the published rule)]``.
        flags: (k + 1, n) bool, receives the proximal masks of the kept points (first k'
            rows) and the active mask (row k).

    Returns:
        (k + 1, 8 + n): the packed rows of the points with a > 0 (in order, the first k'
        rows: ``[P × n (3), n (3), -V_C K drive, ℓ², proximal mask (n)]``) and a last row
        ``[status, k', sum of the vectors]``: status 0, or 1 when a point is invalid (NaN
        or > 1 activation, a link unknown or out of the table; the caller names it); a
        non-finite sum means a non-finite vector.
    """
    k, n = rows.shape[0], links.shape[1] - 2
    out = np.zeros((k + 1, 8 + n))
    v_c, k_vis, k_tac, normalised, a0, floor = (params[0], params[1], params[2], params[3],
                                                 params[4], params[5])
    for i in range(k + 1):
        for j in range(n):
            flags[i, j] = False
    total = 0.0
    kept = 0
    for i in range(k):
        a = rows[i, _A]
        if not a > 0.0:
            if a != a:
                out[k, 0] = 1.0
                return out
            continue
        link = rows[i, _LINK]
        if a > 1.0 or not (0.0 <= link < links.shape[0]) or links[int(link), 0] == 0.0:
            out[k, 0] = 1.0
            return out
        li = int(link)
        px, py, pz = rows[i, _P], rows[i, _P + 1], rows[i, _P + 2]
        nx, ny, nz = rows[i, _NRM], rows[i, _NRM + 1], rows[i, _NRM + 2]
        total += px + py + pz + nx + ny + nz
        r = kept
        out[r, 0] = py * nz - pz * ny
        out[r, 1] = pz * nx - px * nz
        out[r, 2] = px * ny - py * nx
        out[r, 3], out[r, 4], out[r, 5] = nx, ny, nz
        tactile = rows[i, _TAC] != 0.0
        drive = a
        if normalised != 0.0 and not tactile:
            drive = (drive - a0) / (1.0 - a0)  # < 0 below a0: an approach cap
        out[r, 6] = (-v_c * (k_tac if tactile else k_vis)) * drive
        out[r, 7] = floor
        for j in range(n):
            if links[li, 2 + j] != 0.0:
                out[r, 8 + j] = 1.0
                flags[r, j] = True
                flags[k, j] = True
        kept += 1
    out[k, 1] = kept
    out[k, 2] = total
    return out


def _bounds_loop(points: np.ndarray, joints: np.ndarray, xaxis: np.ndarray,
                 xanchor: np.ndarray, qpos: np.ndarray) -> np.ndarray:
    """The bounds rule of :mod:`pps_bt.control.pps_limit` for hinge joints.

    A hinge's Jacobian column on a point is ``a × (P - x)`` (axis ``a``, anchor ``x``),
    so its lever arm along the normal is ``n · (a × (P - x)) = a · (P × n) - (a × x) · n``:
    with ``P × n`` precomputed per point, a handful of multiply-adds per (point, joint).

    Args:
        points: (k, 8 + n) rows of :func:`pack_points`.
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


def _daqp_inputs_loop(P: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      H: np.ndarray, f: np.ndarray, bu: np.ndarray, bl: np.ndarray) -> float:
    """DAQP's objective scaled to unit trace (``H = s P``, ``f = s q``, ``s = 2 / tr P``) and
    box rows (``bl``, ``bu``: the first n entries); returns the largest ``lower - upper``
    (> 1e-9: the box crosses)."""
    n = q.shape[0]
    trace = 0.0
    for i in range(n):
        trace += P[i, i]
    scale = 2.0 / max(trace, 1e-12)
    worst = -math.inf
    for i in range(n):
        for j in range(n):
            H[i, j] = scale * P[i, j]
        f[i] = scale * q[i]
        bu[i] = upper[i]
        bl[i] = lower[i]
        d = lower[i] - upper[i]
        if d != d:
            return math.inf
        worst = max(worst, d)
    return worst


def _box_violation_loop(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest box violation of ``x`` (0 inside; NaN in ``x`` gives NaN)."""
    worst = 0.0
    for i in range(x.shape[0]):
        lo, up = lower[i] - x[i], x[i] - upper[i]
        if lo != lo or up != up:
            return math.nan
        worst = max(worst, lo, up)
    return worst


def _configuration_loop(held: np.ndarray, qadr: np.ndarray, measured: np.ndarray,
                        reference: np.ndarray, max_lag: float, qpos: np.ndarray,
                        out: np.ndarray) -> float:
    """``out`` (nq,) = ``held`` with the controlled joints (qpos addresses ``qadr``) at
    ``reference`` when it is within ``max_lag`` [rad] of ``measured`` everywhere
    (``reference`` empty: none yet), else at ``measured``.

    Returns:
        -1 if ``measured`` is not finite (``out`` untouched), 0 if ``out`` equals ``qpos``
        (the kinematics of the data are the step's already), else 1.
    """
    n = measured.shape[0]
    for i in range(n):
        if not math.isfinite(measured[i]):
            return -1.0
    use_ref = reference.shape[0] == n
    if use_ref:
        for i in range(n):
            if not abs(reference[i] - measured[i]) <= max_lag:
                use_ref = False
                break
    for i in range(held.shape[0]):
        out[i] = held[i]
    for i in range(n):
        out[int(qadr[i])] = reference[i] if use_ref else measured[i]
    for i in range(out.shape[0]):
        if out[i] != qpos[i]:
            return 1.0
    return 0.0


qp = compile_kernel(_qp_kernel, [(F1, F2, F2, F2, F2, F1, F1, F1, F1, F1, F1)])
"""Compiled :func:`_qp_kernel`."""
pack_points = compile_kernel(_pack_points_loop, [(F2, F2, F1, B2)])
"""Compiled :func:`_pack_points_loop`."""
bounds = compile_kernel(_bounds_loop, [(F2, F2, F2, F2, F1)])
"""Compiled :func:`_bounds_loop`."""
daqp_inputs = compile_kernel(_daqp_inputs_loop, [(F2, F1, F1, F1, W2, W1, W1, W1)])
"""Compiled :func:`_daqp_inputs_loop`."""
configuration = compile_kernel(_configuration_loop,
                               [(F1, F1, F1, F1, numba.types.float64, F1, W1)])
"""Compiled :func:`_configuration_loop`."""
box_violation = compile_kernel(_box_violation_loop, [(F1, F1, F1)])
"""Compiled :func:`_box_violation_loop`."""
