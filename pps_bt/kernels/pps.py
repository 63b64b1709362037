"""The compiled loops of :class:`pps_bt.pps.PeripersonalSpace` (numba, plain loops).

The NumPy evaluator (the reference, in the tests) needs about 75 array calls per period;
on a small machine each costs 1-2 µs whatever its size, so call overhead, not arithmetic,
sets its floor. Here the same computation runs as three loops compiled once:

1. posing (:func:`_pose_into`): ``p = R p_link + t``, ``n = R n_link`` per taxel, and the
   rotation check of every link pose;
2. every taxel × stimulus pair (:func:`_pairs_into`): the stimulus point nearest the skin
   along the taxel normal, ``q = c - r n``, its height ``z = n·(c - p) - r`` and squared
   distance ``|q - p|²``; the sector test ``|q - p|² <= (sec α (z + h sin²α))² + h² sin²α``
   (the rearranged ``lateral <= tan α (z + h)``); the Parzen activation from the
   receptive field's own table (nearest 0.01 mm grid point; 0 out of range) or, for a
   moving stimulus in a field with a time-to-contact axis, its bilinear 2D table; the
   Eq. 4.2 gain; the maximum per taxel, clipped to 1;
3. Eq. 3.3 per body part (:func:`_aggregate_into`), as
   :func:`pps_bt.pps.aggregation.aggregate`;

and the tactile super-contacts (:func:`_touch_into`). Everything a kernel needs besides
the per-period inputs is packed once into one float vector, the *model*
(:func:`pps_bt.pps.compiled.pack_model` writes it with the header slots below): numba
charges about half a microsecond per array argument, more than the arithmetic of a scene.
Point rows come out in the layout of :data:`pps_bt.kernels.point_rows.POINT_ROW`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types

from pps_bt.kernels.compile import F1, F2, F3, I1, compile_kernel, helper
from pps_bt.kernels.point_rows import POINT_ROW

__all__ = ["aggregate", "evaluate", "evaluate_frames", "evaluate_points", "evaluate_posed",
           "pose", "touch"]

# ------------------------------------------------------------------ model layout
# Header slots of the packed model vector (see pack_model).
_N = 0  # number of taxels
_P = 1  # number of body parts
_THRESHOLD = 2  # Eq. 3.3 threshold
_SEC = 3  # sec α
_H_SIN2 = 4  # h sin²α [m]
_SECTOR_OFF = 5  # (h sin α)² [m²]
_SCALE = 6  # 1D table cells per metre
_OFFSET = 7  # 1D table index of distance 0, plus 1/2 (nearest grid point)
_N_TABLE = 8  # length of the 1D table
_HAS_TTC = 9  # 1 if the field has a time-to-contact axis
_D0 = 10  # distance range start [m]
_D1 = 11  # distance range end [m]
_T0 = 12  # time-to-contact range start [s]
_T1 = 13  # time-to-contact range end [s]
_ND = 14  # 2D table rows (distance)
_NT = 15  # 2D table columns (time)
_AT_TAXELS = 16  # start of the taxel block: 8 numbers per taxel
_AT_TABLE = 17  # start of the 1D table
_AT_TABLE_2D = 18  # start of the 2D table (row-major)
_PLANE_TOL = 19  # receptive_field.SKIN_PLANE_TOL_M [m]
_ORTHO_TOL_SQ = 20  # skin_state.ORTHO_TOL squared
_MIN_NORMAL = 21  # aggregation's smallest weighted normal before the fallback
_HEADER = 22
# (Constants of other modules travel in the model rather than as compiled-in globals:
# numba's on-disk cache is invalidated by changes to this file only.)
# taxel block columns: p_link (3), n_link (3), link index, body-part index
_TAXEL_WIDTH = 8
# stimulus rows: Stimulus.features (20: centre at 12:15, -radius at 17, gain at 19), and
# for fields with a time axis 4 more: velocity [m/s] (3) and 1 if it is known.
_ROW_CENTRE = 12
_ROW_MINUS_RADIUS = 17
_ROW_GAIN = 19
_ROW_VELOCITY = 20
_ROW_MOVING = 23
_ROW_WIDTH_TTC = 24
# parts output columns: P_C (3), n_C (3), a_PPS, summed activation (0: no point)
_PART_WIDTH = 8



# ------------------------------------------------------------------ loops
@helper
def _pose_into(T: np.ndarray, model: np.ndarray, features: np.ndarray) -> float:
    """Write the (N, 9) taxel features ``[p, n, |p|², n·p, 1]`` for link poses ``T``
    (L, 4, 4); return the summed squared error of ``R Rᵀ = I`` over the links."""
    err = 0.0
    for link in range(T.shape[0]):
        for a in range(3):
            for b in range(3):
                dot = 0.0
                for c in range(3):
                    dot += T[link, a, c] * T[link, b, c]
                e = dot - (1.0 if a == b else 0.0)
                err += e * e
    n_taxels = int(model[_N])
    at = int(model[_AT_TAXELS])
    for i in range(n_taxels):
        row = at + _TAXEL_WIDTH * i
        link = int(model[row + 6])
        pp = 0.0
        np_ = 0.0
        for a in range(3):
            p = T[link, a, 3]
            n = 0.0
            for b in range(3):
                p += T[link, a, b] * model[row + b]
                n += T[link, a, b] * model[row + 3 + b]
            features[i, a] = p
            features[i, 3 + a] = n
            pp += p * p
            np_ += n * p
        features[i, 6] = pp
        features[i, 7] = np_
        features[i, 8] = 1.0
    return err


@helper
def _activation_2d(model: np.ndarray, distance: float, ttc: float) -> float:
    """Bilinear 2D (distance [m], time to contact [s]) activation, as
    :meth:`ReceptiveField.activation` with ``ttc_s``; 0 out of the distance range."""
    d0, d1 = model[_D0], model[_D1]
    if not (d0 <= distance <= d1):
        return 0.0
    t0, t1 = model[_T0], model[_T1]
    nd, nt = int(model[_ND]), int(model[_NT])
    t = min(max(ttc, t0), t1)
    u = (distance - d0) / (d1 - d0) * (nd - 1)
    v = (t - t0) / (t1 - t0) * (nt - 1)
    i = min(int(u), nd - 2)
    j = min(int(v), nt - 2)
    fu = u - i
    fv = v - j
    at = int(model[_AT_TABLE_2D])
    t00 = model[at + i * nt + j]
    t10 = model[at + (i + 1) * nt + j]
    t01 = model[at + i * nt + j + 1]
    t11 = model[at + (i + 1) * nt + j + 1]
    value: float = ((1 - fu) * (1 - fv) * t00 + fu * (1 - fv) * t10
                    + (1 - fu) * fv * t01 + fu * fv * t11)
    return value


@helper
def _pairs_into(features: np.ndarray, rows: np.ndarray, model: np.ndarray,
                pair: np.ndarray, taxel: np.ndarray) -> None:
    """Fill ``pair`` (S, N) with the modulated (unclipped) activation of every taxel by
    every stimulus and ``taxel`` (N,) with each taxel's maximum, clipped to 1."""
    n_taxels = features.shape[0]
    sec, h_sin2, sector_off = model[_SEC], model[_H_SIN2], model[_SECTOR_OFF]
    scale, offset, last = model[_SCALE], model[_OFFSET], model[_N_TABLE] - 1.0
    plane_tol = model[_PLANE_TOL]
    at_table = int(model[_AT_TABLE])
    ttc_field = model[_HAS_TTC] > 0.0 and rows.shape[1] >= _ROW_WIDTH_TTC
    for i in range(n_taxels):
        taxel[i] = 0.0
    for k in range(rows.shape[0]):
        cx, cy, cz = rows[k, _ROW_CENTRE], rows[k, _ROW_CENTRE + 1], rows[k, _ROW_CENTRE + 2]
        r = -rows[k, _ROW_MINUS_RADIUS]
        gain = rows[k, _ROW_GAIN]
        moving = ttc_field and rows[k, _ROW_MOVING] != 0.0
        for i in range(n_taxels):
            nx, ny, nz = features[i, 3], features[i, 4], features[i, 5]
            dx, dy, dz = cx - features[i, 0], cy - features[i, 1], cz - features[i, 2]
            z = nx * dx + ny * dy + nz * dz - r  # height of q over the skin [m]
            qx, qy, qz = dx - r * nx, dy - r * ny, dz - r * nz
            dist_sq = qx * qx + qy * qy + qz * qz
            y = sec * (z + h_sin2)
            a = 0.0
            if dist_sq <= y * y + sector_off:
                distance = math.copysign(math.sqrt(dist_sq), z + plane_tol)
                if moving:
                    vx, vy, vz = (rows[k, _ROW_VELOCITY], rows[k, _ROW_VELOCITY + 1],
                                  rows[k, _ROW_VELOCITY + 2])
                    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
                    closing = -(dx * vx + dy * vy + dz * vz) / max(norm, 1e-9)
                    ttc = max(distance, 0.0) / closing if closing > 0 else math.inf
                    a = _activation_2d(model, distance, ttc)
                else:  # the nearest grid point, as ReceptiveField.lookup
                    u = min(max(distance * scale + offset, 0.0), last)
                    a = model[at_table + int(u)]
            a *= gain
            pair[k, i] = a
            if a > taxel[i]:
                taxel[i] = a
    for i in range(n_taxels):
        taxel[i] = min(taxel[i], 1.0)


@helper
def _aggregate_into(features: np.ndarray, activation: np.ndarray, model: np.ndarray,
                    parts: np.ndarray) -> None:
    """Eq. 3.3 per body part into ``parts`` (P, 8): ``[P_C, n_C, a_PPS, Σa]`` over the
    taxels above the threshold; ``Σa = 0`` where a part has none."""
    n_parts = int(model[_P])
    threshold = model[_THRESHOLD]
    at = int(model[_AT_TAXELS])
    best = np.full(n_parts, -1)
    for k in range(n_parts):
        for c in range(_PART_WIDTH):
            parts[k, c] = 0.0
    for i in range(activation.shape[0]):
        a = activation[i]
        if not a > threshold:
            continue
        k = int(model[at + _TAXEL_WIDTH * i + 7])
        for c in range(6):
            parts[k, c] += a * features[i, c]
        parts[k, 7] += a
        if a > parts[k, 6]:  # first taxel of the highest activation, as argmax
            parts[k, 6] = a
            best[k] = i
    for k in range(n_parts):
        total = parts[k, 7]
        if total <= 0.0:
            continue
        for c in range(3):
            parts[k, c] /= total
        nx, ny, nz = parts[k, 3], parts[k, 4], parts[k, 5]
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm > model[_MIN_NORMAL]:
            for c in range(3):
                parts[k, 3 + c] /= norm
        else:
            for c in range(3):
                parts[k, 3 + c] = features[best[k], 3 + c]


# ------------------------------------------------------------------ entry points
# Each entry point returns one flat float64 buffer (one allocation, one array handed
# back to Python: returning several arrays costs ~1 µs each). Its layout, for N taxels,
# P parts and S stimuli: [rotation error, features (N*9), taxel (N), parts (P*8),
# pair (S*N)]; the pieces a kernel does not compute are absent from the end or unused.
@helper
def _out_size(n: int, p: int, s: int) -> int:
    return 1 + 9 * n + n + _PART_WIDTH * p + s * n


@helper
def _evaluate_into(features: np.ndarray, rows: np.ndarray, model: np.ndarray,
                   out: np.ndarray) -> None:
    n, p, s = features.shape[0], int(model[_P]), rows.shape[0]
    at_parts = 1 + 10 * n
    at_pair = at_parts + _PART_WIDTH * p
    taxel = out[1 + 9 * n:at_parts]
    _pairs_into(features, rows, model, out[at_pair:at_pair + s * n].reshape((s, n)), taxel)
    _aggregate_into(features, taxel, model, out[at_parts:at_pair].reshape((p, _PART_WIDTH)))


def _pose_kernel(T: np.ndarray, model: np.ndarray) -> np.ndarray:
    n = int(model[_N])
    out = np.zeros(1 + 9 * n)
    out[0] = _pose_into(T, model, out[1:].reshape((n, 9)))
    return out


def _evaluate_kernel(T: np.ndarray, rows: np.ndarray, model: np.ndarray) -> np.ndarray:
    n, p = int(model[_N]), int(model[_P])
    out = np.zeros(_out_size(n, p, rows.shape[0]))
    features = out[1:1 + 9 * n].reshape((n, 9))
    out[0] = _pose_into(T, model, features)
    if out[0] <= model[_ORTHO_TOL_SQ]:  # NaN: also not; the caller raises
        _evaluate_into(features, rows, model, out)
    return out


@helper
def _frames(xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray
            ) -> tuple[np.ndarray, float]:
    """(L, 4, 4) link poses from rows of ``xpos`` (·, 3) and ``xmat`` (·, 9, row-major),
    ``link_rows[l]`` the row of link ``l``, and the sum of every entry read (not finite
    when a frame is not)."""
    n_links = link_rows.shape[0]
    T = np.zeros((n_links, 4, 4))
    total = 0.0
    for link in range(n_links):
        r = link_rows[link]
        for a in range(3):
            T[link, a, 3] = xpos[r, a]
            total += xpos[r, a]
            for b in range(3):
                T[link, a, b] = xmat[r, 3 * a + b]
                total += xmat[r, 3 * a + b]
        T[link, 3, 3] = 1.0
    return T, total


def _evaluate_frames_kernel(xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray,
                            rows: np.ndarray, model: np.ndarray) -> np.ndarray:
    """:func:`_evaluate_kernel` for link frames given as rows of ``xpos`` (·, 3) and
    ``xmat`` (·, 9, row-major rotations), e.g. ``MjData.xpos`` / ``MjData.xmat``:
    ``link_rows[l]`` is the row of link ``l``. The (L, 4, 4) poses are assembled here,
    as the caller of :func:`_evaluate_kernel` would; a non-finite frame sets the
    rotation error (first output slot) to NaN, so the caller raises as for a bad pose."""
    T, total = _frames(xpos, xmat, link_rows)
    n, p = int(model[_N]), int(model[_P])
    out = np.zeros(_out_size(n, p, rows.shape[0]))
    if not math.isfinite(total):
        out[0] = math.nan
        return out
    features = out[1:1 + 9 * n].reshape((n, 9))
    out[0] = _pose_into(T, model, features)
    if out[0] <= model[_ORTHO_TOL_SQ]:
        _evaluate_into(features, rows, model, out)
    return out


def _evaluate_posed_kernel(features: np.ndarray, rows: np.ndarray, model: np.ndarray
                           ) -> np.ndarray:
    out = np.zeros(_out_size(features.shape[0], int(model[_P]), rows.shape[0]))
    _evaluate_into(features, rows, model, out)
    return out


def _aggregate_kernel(features: np.ndarray, activation: np.ndarray, model: np.ndarray
                      ) -> np.ndarray:
    parts = np.empty(int(model[_P]) * _PART_WIDTH)
    _aggregate_into(features, activation, model, parts.reshape((int(model[_P]), _PART_WIDTH)))
    return parts


# ------------------------------------------------------------------ touch
# The adjacency graph of the skin for the tactile kernel, one int64 vector:
# [N, part index (N), CSR row starts (N + 1), neighbour indices (...)].
@helper
def _touch_into(features: np.ndarray, pressure: np.ndarray, graph: np.ndarray,
                threshold: float, min_normal: float, out: np.ndarray) -> None:
    """Super-contacts into ``out``: ``out[0]`` = number of groups G, then G rows of 8
    ``[p (3), n (3), activation, body-part index]`` ordered by body part and then by the
    group's first taxel, as :func:`pps_bt.pps.tactile.super_contacts`.

    A group is a connected set of pressed taxels (pressure > threshold) of the graph;
    its point is the pressure-weighted mean position, the normalised weighted normal
    (the normal of its most pressed taxel if that sum is not longer than
    ``min_normal``) and the
    highest pressure. Sums run over members in taxel order, starting at 0, as the
    reference does, so the two agree to rounding.
    """
    n = int(graph[0])
    at_part, at_ptr = 1, 1 + n
    at_idx = at_ptr + n + 1
    label = np.full(n, -1, dtype=np.int64)
    stack = np.empty(n, dtype=np.int64)
    n_groups = 0
    for seed in range(n):
        if not pressure[seed] > threshold or label[seed] >= 0:
            continue
        label[seed] = n_groups
        stack[0] = seed
        top = 1
        while top > 0:
            top -= 1
            i = stack[top]
            for e in range(graph[at_ptr + i], graph[at_ptr + i + 1]):
                j = graph[at_idx + e]
                if pressure[j] > threshold and label[j] < 0:
                    label[j] = n_groups
                    stack[top] = j
                    top += 1
        n_groups += 1
    acc = np.zeros((n_groups, 6))
    total = np.zeros(n_groups)
    best = np.full(n_groups, -1.0)
    best_i = np.zeros(n_groups, dtype=np.int64)
    first = np.full(n_groups, -1, dtype=np.int64)
    for i in range(n):
        g = label[i]
        if g < 0:
            continue
        w = pressure[i]
        if first[g] < 0:
            first[g] = i
        for c in range(6):
            acc[g, c] += w * features[i, c]
        total[g] += w
        if w > best[g]:  # the first taxel of the highest pressure, as max(key=...)
            best[g] = w
            best_i[g] = i
    # stable order by body part (groups are already in order of their first taxel)
    order = np.arange(n_groups)
    for a in range(1, n_groups):
        g = order[a]
        key = graph[at_part + first[g]]
        b = a - 1
        while b >= 0 and graph[at_part + first[order[b]]] > key:
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = g
    out[0] = n_groups
    for r in range(n_groups):
        g = order[r]
        row = 1 + 8 * r
        for c in range(3):
            out[row + c] = acc[g, c] / total[g]
        norm = math.sqrt(0.0 + acc[g, 3] * acc[g, 3] + acc[g, 4] * acc[g, 4]
                         + acc[g, 5] * acc[g, 5])
        for c in range(3):
            if norm > min_normal:
                out[row + 3 + c] = acc[g, 3 + c] / norm
            else:
                out[row + 3 + c] = features[best_i[g], 3 + c]
        out[row + 6] = best[g]
        out[row + 7] = graph[at_part + first[g]]


def _touch_kernel(features: np.ndarray, pressure: np.ndarray, graph: np.ndarray,
                  threshold: float, min_normal: float) -> np.ndarray:
    out = np.zeros(1 + 8 * features.shape[0])
    _touch_into(features, pressure, graph, threshold, min_normal, out)
    return out


# ------------------------------------------------------------------ visual + touch, packed
# Header of the params vector of _evaluate_points_kernel, then one keep flag per body part.
_PT_FULL_SCALE, _PT_THRESHOLD, _PT_MIN_NORMAL = 0, 1, 2
_PT_HEADER = 3
_POINT_WIDTH = POINT_ROW.width


def _evaluate_points_kernel(xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray,
                            rows: np.ndarray, model: np.ndarray, pressures: np.ndarray,
                            graph: np.ndarray, params: np.ndarray) -> np.ndarray:
    """:func:`_evaluate_frames_kernel`, then the tactile super-contacts of the skin it
    posed (:func:`_touch_into`), both packed as point rows of the body parts kept.

    Args:
        pressures: (2, m) taxel index and pressure (units of the full scale) of the
            named taxels (m = 0: no touch this period).
        graph: the skin's adjacency (:func:`touch_graph`).
        params: ``[full scale, touch threshold, min normal, keep (P, 0/1)]``.

    Returns:
        ``[rotation error, features (N*9), taxel (N), parts (P*8), pair (S*N), status,
        k, rows (k*9)]`` with room for P + N rows: the visual points (body-part order),
        then the super-contacts (by body part, then first taxel), of the kept parts.
        ``status`` is 0, or 1 when a pressure is not finite or negative (nothing after it
        is computed: the caller raises).
    """
    n, p = int(model[_N]), int(model[_P])
    head = _out_size(n, p, rows.shape[0])
    out = np.zeros(head + 2 + _POINT_WIDTH * (p + n))
    T, total = _frames(xpos, xmat, link_rows)
    if not math.isfinite(total):
        out[0] = math.nan
        return out
    features = out[1:1 + 9 * n].reshape((n, 9))
    out[0] = _pose_into(T, model, features)
    if not out[0] <= model[_ORTHO_TOL_SQ]:
        return out
    _evaluate_into(features, rows, model, out)
    at_parts = 1 + 10 * n
    k = 0
    at = head + 2
    for part in range(p):
        src = at_parts + _PART_WIDTH * part
        if out[src + 7] <= 0.0 or params[_PT_HEADER + part] == 0.0:
            continue
        dst = at + _POINT_WIDTH * k
        for c in range(7):
            out[dst + c] = out[src + c]
        out[dst + 7] = 0.0
        out[dst + 8] = part
        k += 1
    m = pressures.shape[1]
    if m > 0:
        scale = params[_PT_FULL_SCALE]
        pressure = np.zeros(n)
        for e in range(m):
            v = pressures[1, e]
            if not (math.isfinite(v) and v >= 0.0):
                out[head] = 1.0
                return out
            pressure[int(pressures[0, e])] = v / scale
        for i in range(n):
            pressure[i] = min(pressure[i], 1.0)
        touch = np.zeros(1 + 8 * n)
        _touch_into(features, pressure, graph, params[_PT_THRESHOLD], params[_PT_MIN_NORMAL],
                    touch)
        for g in range(int(touch[0])):
            src = 1 + 8 * g
            part = int(touch[src + 7])
            if params[_PT_HEADER + part] == 0.0:
                continue
            dst = at + _POINT_WIDTH * k
            for c in range(7):
                out[dst + c] = touch[src + c]
            out[dst + 7] = 1.0
            out[dst + 8] = part
            k += 1
    out[head + 1] = k
    return out



pose = compile_kernel(_pose_kernel, [(F3, F1)])
evaluate = compile_kernel(_evaluate_kernel, [(F3, F2, F1)])
evaluate_frames = compile_kernel(_evaluate_frames_kernel, [(F2, F2, I1, F2, F1)])
evaluate_posed = compile_kernel(_evaluate_posed_kernel, [(F2, F2, F1)])
aggregate = compile_kernel(_aggregate_kernel, [(F2, F1, F1)])
touch = compile_kernel(_touch_kernel, [(F2, F1, I1, types.float64, types.float64)])
evaluate_points = compile_kernel(_evaluate_points_kernel, [(F2, F2, I1, F2, F1, F2, I1, F1)])
