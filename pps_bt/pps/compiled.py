"""The compiled evaluation of :class:`pps_bt.pps.PeripersonalSpace`.

:func:`pack_model` packs a receptive field, a skin layout and a threshold into the one
float vector the loops of :mod:`pps_bt.kernels.pps` read; :class:`CompiledPPS` and
:class:`CompiledTouch` validate the inputs as the NumPy reference does (tested against it
to 1e-12), call those loops and wrap their flat outputs as :class:`SkinState` and
:class:`PPSPoint` values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from pps_bt.kernels import pps as kp
from pps_bt.kernels.point_rows import POINT_ROW
from pps_bt.kernels.pps import (
    _AT_TABLE,
    _AT_TABLE_2D,
    _AT_TAXELS,
    _D0,
    _D1,
    _H_SIN2,
    _HAS_TTC,
    _HEADER,
    _MIN_NORMAL,
    _N,
    _N_TABLE,
    _ND,
    _NT,
    _OFFSET,
    _ORTHO_TOL_SQ,
    _P,
    _PLANE_TOL,
    _SCALE,
    _SEC,
    _SECTOR_OFF,
    _T0,
    _T1,
    _THRESHOLD,
)
from pps_bt.pps.aggregation import MIN_NORMAL
from pps_bt.pps.errors import PPSValueError
from pps_bt.pps.pps_point import PPSPoint, PPSPoints, trusted_point
from pps_bt.pps.receptive_field import SKIN_PLANE_TOL_M, ReceptiveField
from pps_bt.pps.skin_layout import SkinLayout
from pps_bt.pps.skin_state import ORTHO_TOL, SkinState, gather_link_poses, pose_error
from pps_bt.pps.stimulus import Stimulus

__all__ = ["CompiledPPS", "CompiledTouch", "pack_model", "touch_graph"]

_POINT_WIDTH = POINT_ROW.width


def pack_model(rf: ReceptiveField, layout: SkinLayout, threshold: float) -> np.ndarray:
    """The read-only float vector holding everything the kernels read besides the inputs.

    Args:
        rf: the receptive field (geometry and activation tables).
        layout: the skin (link-frame taxels, link and body-part indices).
        threshold: Eq. 3.3 threshold.

    Returns:
        (22 + 8 N + len(table) [+ n_d n_t],) float64: header, taxel block, the 1D table
        and, for a time-to-contact field, the 2D table.
    """
    n = len(layout)
    alpha, h = rf.half_angle_rad, rf.apex_offset_m
    taxels = np.column_stack([layout.p_link, layout.n_link, layout.link_index,
                              layout.part_index]).astype(float)
    table = np.asarray(rf._table_1d, dtype=float)
    table_2d = (np.asarray(rf._table_2d, dtype=float) if rf.has_ttc and rf._table_2d is not None
                else np.zeros((0, 0)))
    header = np.zeros(_HEADER)
    header[_N] = n
    header[_P] = len(layout.parts)
    header[_THRESHOLD] = threshold
    header[_SEC] = 1.0 / math.cos(alpha)
    header[_H_SIN2] = h * math.sin(alpha) ** 2
    header[_SECTOR_OFF] = (h * math.sin(alpha)) ** 2
    header[_SCALE] = rf.table_scale
    header[_OFFSET] = rf.table_offset
    header[_N_TABLE] = table.size
    header[_HAS_TTC] = 1.0 if rf.has_ttc else 0.0
    header[_D0], header[_D1] = rf.distance_range_m
    header[_T0], header[_T1] = rf.ttc_range_s
    header[_ND], header[_NT] = table_2d.shape
    header[_AT_TAXELS] = _HEADER
    header[_AT_TABLE] = _HEADER + taxels.size
    header[_AT_TABLE_2D] = _HEADER + taxels.size + table.size
    header[_PLANE_TOL] = SKIN_PLANE_TOL_M
    header[_ORTHO_TOL_SQ] = ORTHO_TOL**2
    header[_MIN_NORMAL] = MIN_NORMAL
    model = np.concatenate([header, taxels.ravel(), table, table_2d.ravel()])
    model.setflags(write=False)
    return model



def touch_graph(layout: SkinLayout, neighbours: Sequence[Sequence[int]]) -> np.ndarray:
    """The read-only int64 vector the tactile kernel reads: ``[N, part index (N), CSR row
    starts (N + 1), neighbour indices]`` of the adjacency lists ``neighbours``."""
    n = len(layout)
    if len(neighbours) != n:
        raise PPSValueError(
            f"neighbour lists for {len(neighbours)} taxels, the skin has {n}: build them "
            "with neighbour_lists(layout.neighbours(adjacency_m))")
    starts = np.zeros(n + 1, dtype=np.int64)
    starts[1:] = np.cumsum([len(row) for row in neighbours])
    flat = np.array([j for row in neighbours for j in row], dtype=np.int64)
    graph = np.concatenate([[n], np.asarray(layout.part_index, dtype=np.int64), starts, flat])
    graph = graph.astype(np.int64)
    graph.setflags(write=False)
    return graph




# ------------------------------------------------------------------ wrapper
class CompiledPPS:
    """The compiled evaluation for one receptive field, skin and threshold.

    Inputs are validated as in the NumPy path before they reach a kernel: stimuli are
    :class:`Stimulus` values (finite by construction), link poses are stacked, shaped and
    checked finite here; rotations are checked inside the posing loop.

    Args:
        rf: receptive field.
        layout: the skin.
        threshold: Eq. 3.3 threshold.
    """

    def __init__(self, rf: ReceptiveField, layout: SkinLayout, threshold: float) -> None:
        self._layout = layout
        self._links = layout.links
        self._has_ttc = rf.has_ttc
        self._n = len(layout)
        self._n_parts = len(layout.parts)
        self._model = pack_model(rf, layout, threshold)
        self._warm_up()

    def _warm_up(self) -> None:
        """Run every kernel once so the first control period pays no first-call cost."""
        eye = {link: np.eye(4) for link in self._links}
        probe = [Stimulus("warm-up", np.array([0.0, 0.0, 0.1]), 0.05, 0.0, False,
                          v_root=np.array([0.0, 0.0, -1.0]))]
        rows = np.array([s.features for s in probe])
        skin, *_ = self.evaluate(eye, probe, rows)
        frames = np.zeros((len(self._links), 3)), np.tile(np.eye(3).ravel(), (len(self._links), 1))
        self.evaluate_frames(*frames, np.arange(len(self._links), dtype=np.int64), probe, rows)
        self.evaluate_skin(skin, probe, rows)
        self.pose(eye)
        self.aggregate(skin, np.zeros(len(self._layout)))

    def stimulus_rows(self, stimuli: Sequence[Stimulus], rows: np.ndarray) -> np.ndarray:
        """(S, 20) rows for a distance-only field; (S, 24) with velocity and a known flag
        for a time-to-contact field."""
        if not self._has_ttc:
            return rows
        extra = np.zeros((len(stimuli), 4))
        for k, s in enumerate(stimuli):
            if s.v_root is not None:
                extra[k, :3] = s.v_root
                extra[k, 3] = 1.0
        return np.hstack([rows, extra])

    def _link_poses(self, T_root_link: Mapping[str, np.ndarray]) -> np.ndarray:
        T = gather_link_poses(T_root_link, self._links)
        if not math.isfinite(float(T.sum())):  # NaN or inf never reaches a kernel
            raise pose_error(T, self._links)
        return T

    def _skin(self, features: np.ndarray) -> SkinState:
        state = object.__new__(SkinState)
        state.__dict__.update(layout=self._layout, features=features,
                              p_root=features[:, 0:3], n_root=features[:, 3:6])
        return state

    def _unpack(self, out: np.ndarray, n_stimuli: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[PPSPoint, ...]]:
        """Read-only views (features, pair, taxel) of a kernel's flat output, and points."""
        out.setflags(write=False)
        n, p = self._n, self._n_parts
        at_parts = 1 + 10 * n
        at_pair = at_parts + 8 * p
        features = out[1:1 + 9 * n].reshape(n, 9)
        taxel = out[1 + 9 * n:at_parts]
        pair = out[at_pair:].reshape(n_stimuli, n)
        return features, pair, taxel, self._points(out, at_parts)

    def pose(self, T_root_link: Mapping[str, np.ndarray]) -> SkinState:
        """Posed skin (as :func:`pps_bt.pps.pose_skin`)."""
        T = self._link_poses(T_root_link)
        out = kp.pose(T, self._model)
        if not out[0] <= ORTHO_TOL**2:
            raise pose_error(T, self._links)
        out.setflags(write=False)
        return self._skin(out[1:].reshape(self._n, 9))

    def evaluate(self, T_root_link: Mapping[str, np.ndarray], stimuli: Sequence[Stimulus],
                 rows: np.ndarray) -> tuple[SkinState, np.ndarray, np.ndarray,
                                            tuple[PPSPoint, ...]]:
        """Pose, every pair, max per taxel and Eq. 3.3 in one kernel call.

        Args:
            T_root_link: link poses (see :meth:`PeripersonalSpace.evaluate`).
            stimuli: the stimuli.
            rows: their (S, 20) stacked :attr:`Stimulus.features`.

        Returns:
            ``(skin, pair (S, N) unclipped, taxel (N,) clipped, points)``; arrays read-only.
        """
        T = self._link_poses(T_root_link)
        out = kp.evaluate(T, self.stimulus_rows(stimuli, rows), self._model)
        if not out[0] <= ORTHO_TOL**2:
            raise pose_error(T, self._links)
        features, pair, taxel, points = self._unpack(out, len(stimuli))
        return self._skin(features), pair, taxel, points

    def evaluate_frames(self, xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray,
                        stimuli: Sequence[Stimulus], rows: np.ndarray
                        ) -> tuple[SkinState, tuple[PPSPoint, ...]]:
        """:meth:`evaluate` for link frames as rows of ``xpos`` (·, 3) and ``xmat`` (·, 9)
        (``link_rows``: the row of each of ``layout.links``, int64): ``(skin, points)``.

        Raises:
            LinkPoseError: a frame of a skin link is not finite or not a rotation.
        """
        out = kp.evaluate_frames(xpos, xmat, link_rows, self.stimulus_rows(stimuli, rows),
                               self._model)
        if not out[0] <= ORTHO_TOL**2:
            T = np.zeros((len(link_rows), 4, 4))
            T[:, :3, :3] = np.asarray(xmat)[link_rows].reshape(-1, 3, 3)
            T[:, :3, 3] = np.asarray(xpos)[link_rows]
            T[:, 3, 3] = 1.0
            raise pose_error(T, self._links)
        out.setflags(write=False)
        n = self._n
        return self._skin(out[1:1 + 9 * n].reshape(n, 9)), self._points(out, 1 + 10 * n)

    def evaluate_points(self, xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray,
                        stimuli: Sequence[Stimulus], rows: np.ndarray, pressures: np.ndarray,
                        graph: np.ndarray, params: np.ndarray
                        ) -> tuple[SkinState, PPSPoints] | None:
        """:meth:`evaluate_frames` and the tactile super-contacts of the skin it posed, in
        one kernel call, as packed :class:`PPSPoints` of the kept body parts.

        Args:
            pressures: (2, m) taxel index and pressure (in units of the full scale).
            graph: the skin adjacency (:func:`touch_graph`).
            params: ``[full scale, touch threshold, min normal, keep flag per body part]``.

        Returns:
            ``(skin, points)``; None when a pressure is not finite or negative (the caller
            raises the reference's error).

        Raises:
            LinkPoseError: a frame of a skin link is not finite or not a rotation.
        """
        out = kp.evaluate_points(xpos, xmat, link_rows, self.stimulus_rows(stimuli, rows),
                               self._model, pressures, graph, params)
        if not out[0] <= ORTHO_TOL**2:
            self._raise_frames(xpos, xmat, link_rows)
        head = 1 + 10 * self._n + 8 * self._n_parts + len(stimuli) * self._n
        status, k = out[head:head + 2].tolist()
        if status:
            return None
        out.setflags(write=False)
        n = self._n
        points = out[head + 2:head + 2 + _POINT_WIDTH * int(k)].reshape(int(k), _POINT_WIDTH)
        return (self._skin(out[1:1 + 9 * n].reshape(n, 9)),
                PPSPoints(points, self._layout.parts, self._layout.part_links))

    def _raise_frames(self, xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray) -> None:
        T = np.zeros((len(link_rows), 4, 4))
        T[:, :3, :3] = np.asarray(xmat)[link_rows].reshape(-1, 3, 3)
        T[:, :3, 3] = np.asarray(xpos)[link_rows]
        T[:, 3, 3] = 1.0
        raise pose_error(T, self._links)

    def evaluate_skin(self, skin: SkinState, stimuli: Sequence[Stimulus], rows: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, tuple[PPSPoint, ...]]:
        """:meth:`evaluate` for a posed skin: ``(pair, taxel, points)``."""
        features = np.ascontiguousarray(skin.features)
        out = kp.evaluate_posed(features, self.stimulus_rows(stimuli, rows), self._model)
        _, pair, taxel, points = self._unpack(out, len(stimuli))
        return pair, taxel, points

    def aggregate(self, skin: SkinState, activation: np.ndarray) -> tuple[PPSPoint, ...]:
        """Eq. 3.3 (as :func:`pps_bt.pps.aggregate`, visual points)."""
        a = np.ascontiguousarray(activation, dtype=float)
        parts = kp.aggregate(np.ascontiguousarray(skin.features), a, self._model)
        parts.setflags(write=False)
        return self._points(parts, 0)

    def _points(self, flat: np.ndarray, at: int) -> tuple[PPSPoint, ...]:
        """Points of the parts whose summed activation is > 0, from the (P, 8) part rows
        stored in the read-only 1D array ``flat`` from index ``at``; p_root and n_root are
        read-only views of it."""
        layout = self._layout
        rows = flat[at:at + 8 * self._n_parts].tolist()
        out = []
        for k in range(self._n_parts):
            if rows[8 * k + 7] <= 0.0:
                continue
            side, part = layout.parts[k]
            start = at + 8 * k
            out.append(trusted_point(side, part, layout.part_links[k], flat[start:start + 3],
                                     flat[start + 3:start + 6], rows[8 * k + 6], False))
        return tuple(out)


class CompiledTouch:
    """The compiled tactile super-contacts for one skin and adjacency (see
    :func:`pps_bt.pps.tactile.super_contacts`, the reference it agrees with to rounding).

    Args:
        layout: the skin.
        neighbours: adjacency lists, taxel -> neighbour indices
            (:func:`pps_bt.pps.tactile.neighbour_lists`).
        min_normal: shortest weighted normal sum that is normalised; a group whose sum
            is not longer takes its most pressed taxel's normal
            (:data:`pps_bt.pps.tactile.MIN_NORMAL_SUM`).
    """

    def __init__(self, layout: SkinLayout, neighbours: Sequence[Sequence[int]],
                 min_normal: float) -> None:
        self._layout = layout
        self._min_normal = float(min_normal)
        self._graph = touch_graph(layout, neighbours)
        self._n = len(layout)
        self.super_contacts(np.zeros((self._n, 9)), np.zeros(self._n), 0.0)  # warm up

    @property
    def graph(self) -> np.ndarray:
        """The adjacency the kernel reads (:func:`touch_graph`), read-only int64."""
        return self._graph

    def super_contacts(self, features: np.ndarray, pressure: np.ndarray, threshold: float
                       ) -> tuple[PPSPoint, ...]:
        """Tactile points of the pressed taxels.

        Args:
            features: (N, 9) posed skin features (:attr:`SkinState.features`).
            pressure: (N,) normalised pressure in [0, 1].
            threshold: a taxel is pressed above it.
        """
        out = kp.touch(_kernel_arg(features), _kernel_arg(pressure), self._graph, float(threshold),
                     self._min_normal)
        out.setflags(write=False)
        layout = self._layout
        head = out[:1 + 8 * int(out[0])].tolist()
        points = []
        for r in range(int(head[0])):
            row = 1 + 8 * r
            k = int(head[row + 7])
            side, part = layout.parts[k]
            points.append(trusted_point(side, part, layout.part_links[k], out[row:row + 3],
                                        out[row + 3:row + 6], head[row + 6], True))
        return tuple(points)


def _kernel_arg(a: np.ndarray) -> np.ndarray:
    """``a`` as a read-only C-contiguous float64 view, no copy when it already is one (the
    kernels' argument type)."""
    arr = np.ascontiguousarray(a, dtype=float)
    if arr.flags.writeable:
        arr = arr.view()
        arr.setflags(write=False)
    return arr
