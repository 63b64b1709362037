"""The peripersonal space of the iCub's arms: every taxel against every stimulus at once.

Each period the evaluator poses the 58 taxels from the link poses, measures every stimulus
in every taxel's receptive field, modulates by valence (Eq. 4.2), keeps for each taxel its
most activating stimulus, and aggregates the taxels of each body part into a
:class:`PPSPoint` (Eq. 3.3). Everything over taxel × stimulus pairs is a handful of array
operations: each stimulus's squared RF distance and height over each taxel are linear in
per-taxel features (:class:`SkinState`) with per-stimulus coefficients
(:attr:`Stimulus.features`), so one matrix product yields them (see
:meth:`PeripersonalSpace._pairs`); the Parzen window is a precomputed table.

That NumPy path is the reference (``backend="numpy"``). The default backend,
``"numba"``, runs the same computation as compiled loops (:mod:`pps_bt.pps.compiled`): on a
small machine the NumPy path's ~75 array calls cost more in call overhead than in
arithmetic. The two agree to rounding (tested to 1e-12).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pps_bt.kernels.point_rows import POINT_ROW
from pps_bt.pps.aggregation import aggregate
from pps_bt.pps.errors import PPSValueError, StimulusError
from pps_bt.pps.pps_point import PPSPoint, PPSPoints
from pps_bt.pps.receptive_field import SKIN_PLANE_TOL_M, ReceptiveField
from pps_bt.pps.skin_layout import SkinLayout
from pps_bt.pps.skin_state import SkinState, pose_skin
from pps_bt.pps.stimulus import Stimulus
from pps_bt.pps.tactile import (
    DEFAULT_ADJACENCY_M,
    MIN_NORMAL_SUM,
    neighbour_lists,
    pressure_vector,
    super_contacts,
)
from pps_bt.robot import BodyPart, Side

if TYPE_CHECKING:
    from pps_bt.pps.compiled import CompiledPPS, CompiledTouch

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "PPSState", "PeripersonalSpace"]

BACKENDS = ("numba", "numpy")
DEFAULT_BACKEND = "numba"


@dataclass(frozen=True, eq=False)
class PPSState:
    """What the visual PPS sees at one instant.

    Attributes:
        skin: the posed taxels (positions, normals, robot root frame).
        taxel_activation: (N,) modulated activation of each taxel in [0, 1] (N = 58): that
            of its most activating stimulus.
        pair_activation: (S, N) modulated activation of each taxel by each stimulus,
            before clipping to 1 (stimulus-major, as computed).
        stimulus_names: names of the stimuli evaluated, in the order given.
        points: one :class:`PPSPoint` per body part with a taxel above the threshold.
    """

    skin: SkinState
    taxel_activation: np.ndarray
    pair_activation: np.ndarray = field(repr=False)
    stimulus_names: tuple[str, ...]
    points: tuple[PPSPoint, ...]

    @functools.cached_property
    def taxel_stimulus(self) -> np.ndarray:
        """(N,) index into ``stimulus_names`` of each taxel's most activating stimulus, -1
        where no stimulus activates it."""
        if self.pair_activation.shape[0] == 0:
            best = np.full(self.taxel_activation.shape, -1)
        else:
            best = self.pair_activation.argmax(axis=0)
            best[self.taxel_activation <= 0.0] = -1
        best.setflags(write=False)
        return best

    def point(self, side: Side, part: BodyPart) -> PPSPoint | None:
        """The aggregated point of one body part, ``None`` if it is below threshold."""
        for p in self.points:
            if p.side == side and p.part == part:
                return p
        return None

    def activation_of(self, side: Side, part: BodyPart) -> float:
        """Highest taxel activation of one body part (0 if nothing is near) [0, 1]."""
        mask = self.skin.layout.part_index == self.skin.layout.part(side, part)
        return float(self.taxel_activation[mask].max())


def _stimulus_rows(stimuli: Sequence[Stimulus]) -> np.ndarray:
    """(S, 20) stacked :attr:`Stimulus.features` rows (read-only)."""
    try:
        raw = b"".join([s._feature_bytes for s in stimuli])
    except AttributeError:
        bad = next(s for s in stimuli if not isinstance(s, Stimulus))
        raise StimulusError(
            f"stimuli must be pps_bt.pps.Stimulus values, got {type(bad).__name__}; build them "
            "with Stimulus(...) or stimuli_from_opc(opc)"
        ) from None
    return np.frombuffer(raw, dtype=np.float64).reshape(len(stimuli), 20)


class PeripersonalSpace:
    """Visual and tactile PPS of both arms.

    Args:
        rf: receptive field shared by every taxel; :meth:`ReceptiveField.uniform` if
            ``None``.
        threshold: a taxel counts towards its body part's point above this activation
            (0.2 in the thesis).
        layout: the skin; :meth:`SkinLayout.default` (58 taxels) if ``None``.
        touch_threshold: a taxel is pressed above this normalised pressure.
        touch_full_scale: pressure that counts as tactile activation 1 (pressures are
            divided by it, then clipped to 1); 1.0 for pressures already in [0, 1].
        touch_adjacency_m: taxels of one body part at most this far apart [m] merge into
            one super-contact.
        backend: ``"numba"`` (default): compiled loops, compiled (or loaded from the
            on-disk cache) here, at construction, so no period pays JIT time;
            ``"numpy"``: the vectorised reference. Both give the same results.
    """

    def __init__(
        self,
        rf: ReceptiveField | None = None,
        threshold: float = 0.2,
        layout: SkinLayout | None = None,
        touch_threshold: float = 0.01,
        touch_full_scale: float = 1.0,
        touch_adjacency_m: float = DEFAULT_ADJACENCY_M,
        backend: str = DEFAULT_BACKEND,
    ) -> None:
        if backend not in BACKENDS:
            raise PPSValueError(
                f"backend = {backend!r} is not one of {list(BACKENDS)}; use 'numba' (compiled, "
                "the default) or 'numpy' (the reference)"
            )
        for name, value in (("threshold", threshold), ("touch_threshold", touch_threshold)):
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise PPSValueError(f"{name} = {value} must lie in [0, 1)")
        if not (math.isfinite(touch_adjacency_m) and touch_adjacency_m >= 0.0):
            raise PPSValueError(
                f"touch_adjacency_m = {touch_adjacency_m} must be a distance >= 0 [m]"
            )
        if not (math.isfinite(touch_full_scale) and touch_full_scale > 0):
            raise PPSValueError(
                f"touch_full_scale must be a positive pressure, got {touch_full_scale}"
            )
        if rf is not None and not isinstance(rf, ReceptiveField):
            raise PPSValueError(f"rf must be a ReceptiveField, got {type(rf).__name__}")
        self._rf: ReceptiveField = rf if rf is not None else ReceptiveField.uniform()
        self._threshold = float(threshold)
        self._layout: SkinLayout = layout or SkinLayout.default()
        self._touch_threshold = float(touch_threshold)
        self._touch_full_scale = float(touch_full_scale)
        self._touch_adjacency_m = float(touch_adjacency_m)
        self._neighbours = neighbour_lists(self.layout.neighbours(self.touch_adjacency_m))
        # Linear map from a stimulus's 19 coefficients (Stimulus.features[:19]) to the
        # (3, 9) coefficients of [squared distance, height, sector term], in table units.
        scale = self.rf.table_scale
        sec = 1.0 / math.cos(self.rf.half_angle_rad)
        sin = math.sin(self.rf.half_angle_rad)
        h = self.rf.apex_offset_m
        coeff = np.zeros((19, 3, 9))
        coeff[0:9, 0, :] = np.eye(9) * scale**2
        coeff[9:18, 1, :] = np.eye(9) * scale
        coeff[9:18, 2, :] = np.eye(9) * scale * sec
        coeff[18, 2, 8] = scale * sec * h * sin**2
        # the height row carries + SKIN_PLANE_TOL_M: it only signs the distance, and a
        # point less than 1 nm behind the skin counts as in front (see receptive_field)
        coeff[18, 1, 8] = scale * SKIN_PLANE_TOL_M
        self._coeff_map = coeff.reshape(19, 27)
        self._sector_offset = (scale * h * sin) ** 2
        self._table_offset = self.rf.table_offset
        self._lookup = self.rf.lookup
        self._has_ttc = self.rf.has_ttc
        self._backend = backend
        self._compiled: CompiledPPS | None = None
        self._compiled_touch: CompiledTouch | None = None
        self._frame_rows: np.ndarray | None = None  # last read-only link_rows checked
        self._taxel_index = {name: i for i, name in enumerate(self.layout.names)}
        self._keep_params: dict[Side | None, np.ndarray] = {}
        self._no_pressures = np.zeros((2, 0))
        self._no_pressures.setflags(write=False)
        if backend == "numba":
            try:
                from pps_bt.pps.compiled import CompiledPPS, CompiledTouch
            except ImportError as exc:
                raise PPSValueError(
                    f"backend 'numba' needs the numba package ({exc}); pip install "
                    "'numba>=0.60,<1' or pass backend='numpy'"
                ) from exc
            self._compiled = CompiledPPS(self.rf, self.layout, self.threshold)
            self._compiled_touch = CompiledTouch(self.layout, self._neighbours, MIN_NORMAL_SUM)
            links = len(self.layout.links)  # first call of the packed entry, at start-up
            frames = np.zeros((links, 3)), np.tile(np.eye(3).ravel(), (links, 1))
            self._compiled.evaluate_points(
                *frames, np.arange(links, dtype=np.int64), (), np.zeros((0, 20)),
                np.array([[0.0], [1.0]]), self._compiled_touch.graph, self._keep(None))

    # ------------------------------------------------------------------ configuration
    @property
    def rf(self) -> ReceptiveField:
        """The receptive field every taxel uses."""
        return self._rf

    @property
    def backend(self) -> str:
        """``"numba"`` (compiled loops) or ``"numpy"`` (the vectorised reference)."""
        return self._backend

    @property
    def threshold(self) -> float:
        """Activation a taxel must exceed to count towards its body part's point."""
        return self._threshold

    @property
    def layout(self) -> SkinLayout:
        """The skin (58 taxels by default)."""
        return self._layout

    @property
    def touch_threshold(self) -> float:
        """Normalised pressure above which a taxel is pressed."""
        return self._touch_threshold

    @property
    def touch_full_scale(self) -> float:
        """Pressure that counts as tactile activation 1."""
        return self._touch_full_scale

    @property
    def touch_adjacency_m(self) -> float:
        """Distance [m] within which pressed taxels of one part merge."""
        return self._touch_adjacency_m

    # ------------------------------------------------------------------ visual
    def pose(self, T_root_link: Mapping[str, np.ndarray]) -> SkinState:
        """Taxels in the root frame for these link poses (see :func:`pose_skin`)."""
        if self._compiled is not None:
            return self._compiled.pose(T_root_link)
        return pose_skin(T_root_link, self.layout)

    def pair_activations(self, skin: SkinState, stimuli: Sequence[Stimulus]) -> np.ndarray:
        """(N, S) modulated activation of every taxel by every stimulus, in [0, 1]."""
        if not stimuli:
            return np.zeros((len(self.layout), 0))
        rows = _stimulus_rows(stimuli)
        if self._compiled is not None:
            pair = self._compiled.evaluate_skin(skin, stimuli, rows)[0]
        else:
            pair = self._pairs(skin, stimuli, rows)
        return np.asarray(np.minimum(pair, 1.0).T)

    def _pairs(self, skin: SkinState, stimuli: Sequence[Stimulus], rows: np.ndarray) -> np.ndarray:
        """(S, N) modulated activations (stimulus-major), not yet clipped to 1.

        With c the stimulus centre, r its radius and (p, n) a taxel, the RF measures the
        point ``q = c - r n``: its height over the skin ``zr = n·(c - p) - r`` and its
        squared distance ``|q - p|² = |c - p|² - 2 r n·(c - p) + r²`` are both linear in
        the taxel features ``[p, n, |p|², n·p, 1]`` (:class:`SkinState`) with
        coefficients fixed by the stimulus (:attr:`Stimulus.features`). The sector test
        ``|q - p|² - zr² <= tan²α (zr + h)²`` rearranges to
        ``|q - p|² <= (sec α (zr + h sin²α))² + h² sin²α``, whose inner term is linear
        too. So one (3S, 9) @ (9, N) product gives, in table units, the squared distance,
        the height and that term for every pair; a few element-wise operations and one
        table gather finish the job.
        """
        res = (rows[:, :19] @ self._coeff_map).reshape(-1, 9) @ skin.features.T
        ds, zs, y = res[0::3], res[1::3], res[2::3]
        np.maximum(ds, 0.0, out=ds)
        u = np.sqrt(ds)
        np.copysign(u, zs, out=u)
        u += self._table_offset
        y *= y
        y += self._sector_offset
        inside = ds <= y
        u *= inside
        a = self._lookup(u)
        if self._has_ttc:
            self._ttc_activations(a, skin, stimuli, ds, zs, inside)
        a *= rows[:, 19:20]
        return a

    def _ttc_activations(self, a: np.ndarray, skin: SkinState, stimuli: Sequence[Stimulus],
                         ds: np.ndarray, zs: np.ndarray, inside: np.ndarray) -> None:
        """Overwrite, in ``a`` (S, N), the rows of moving stimuli by the 2D (distance, time
        to contact) activation; the time is the signed distance over the closing speed."""
        moving = [k for k, s in enumerate(stimuli) if s.v_root is not None]
        if not moving:
            return
        v = np.array([stimuli[k].v_root for k in moving])
        c = np.array([stimuli[k].p_root for k in moving])
        rel = c[:, None, :] - skin.p_root[None, :, :]
        # rate at which each centre approaches each taxel [m/s] (> 0 when closing in)
        closing = -np.einsum("snk,sk->sn", rel, v) / np.maximum(np.linalg.norm(rel, axis=2), 1e-9)
        dist = np.copysign(np.sqrt(ds[moving]), zs[moving]) / self.rf.table_scale
        with np.errstate(divide="ignore", invalid="ignore"):
            ttc = np.where(closing > 0, np.maximum(dist, 0.0) / closing, np.inf)
        a[moving] = np.where(inside[moving], self.rf.activation(dist, ttc), 0.0)

    def evaluate(self, T_root_link: Mapping[str, np.ndarray], stimuli: Sequence[Stimulus]
                 ) -> PPSState:
        """Visual PPS for one period.

        Args:
            T_root_link: link name -> (4, 4) pose in the robot root frame [m] for every
                link that carries taxels (``r_hand``, ``r_forearm``, ``l_hand``,
                ``l_forearm``); e.g. :func:`pps_bt.pps.link_poses` or the sim's bodies.
            stimuli: what the robot sees (humans' body parts, objects).

        Returns:
            Per-taxel activations (each taxel takes its most activating stimulus) and the
            aggregated point of each body part above ``threshold``.
        """
        if self._compiled is not None:
            rows = _stimulus_rows(stimuli)
            skin, a, taxel_a, points = self._compiled.evaluate(T_root_link, stimuli, rows)
            return PPSState(skin, taxel_a, a, tuple(s.name for s in stimuli), points)
        skin = self.pose(T_root_link)
        return self.evaluate_skin(skin, stimuli)

    def evaluate_frames(self, xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray,
                        stimuli: Sequence[Stimulus]) -> tuple[SkinState, tuple[PPSPoint, ...]]:
        """:meth:`evaluate`'s skin and points for link frames given as packed arrays.

        The entry point of a control loop that already holds the kinematics as arrays
        (MuJoCo's ``MjData.xpos`` / ``MjData.xmat``): no (4, 4) pose per link, no dict,
        and none of :class:`PPSState`'s per-taxel arrays. With the numba backend the
        frames are gathered, the taxels posed, every pair evaluated and Eq. 3.3 applied in
        one compiled call. The skin and points are those of :meth:`evaluate` on the same
        poses (tested to 1e-12).

        Args:
            xpos: (B, 3) link positions in the root frame [m] (rows of any body table).
            xmat: (B, 9) row-major link rotations (root frame ← link frame).
            link_rows: (L,) int row in ``xpos`` / ``xmat`` of each of ``layout.links``.
            stimuli: what the robot sees.

        Returns:
            ``(skin, points)``: the posed taxels (reusable for
            :meth:`tactile_points_skin`) and one :class:`PPSPoint` per body part above
            ``threshold``.

        Raises:
            LinkPoseError: a skin link's frame is not finite or not a rotation.
            PPSValueError: ``link_rows`` does not give one row per skin link.
        """
        rows_idx = self._checked_link_rows(link_rows)
        if self._compiled is not None:
            return self._compiled.evaluate_frames(xpos, xmat, rows_idx, stimuli,
                                                  _stimulus_rows(stimuli))
        x, R = np.asarray(xpos, dtype=float), np.asarray(xmat, dtype=float)
        T = np.zeros((len(rows_idx), 4, 4))
        T[:, :3, :3] = R[rows_idx].reshape(-1, 3, 3)
        T[:, :3, 3] = x[rows_idx]
        T[:, 3, 3] = 1.0
        state = self.evaluate(dict(zip(self.layout.links, T, strict=True)), stimuli)
        return state.skin, state.points

    def evaluate_frames_points(self, xpos: np.ndarray, xmat: np.ndarray, link_rows: np.ndarray,
                               stimuli: Sequence[Stimulus],
                               pressures: Mapping[str, float] | None = None,
                               side: Side | None = None) -> tuple[SkinState, PPSPoints]:
        """:meth:`evaluate_frames` and :meth:`tactile_points_skin` of one period in one
        call, the points packed (a control loop's entry: no Python object per point).

        With the numba backend, posing, every taxel × stimulus pair, Eq. 3.3, the
        pressure vector and the super-contacts run in one compiled call; the points come
        back as :class:`PPSPoints`, whose rows the controller's limit reads directly.
        The points are those of ``evaluate_frames`` (visual, by body part) followed by
        those of ``tactile_points_skin`` on the same skin, of ``side``'s arm only when a
        side is given (tested equal to 1e-12, and the same errors).

        Args:
            xpos: (B, 3) link positions in the root frame [m] (``MjData.xpos``).
            xmat: (B, 9) row-major link rotations (``MjData.xmat``).
            link_rows: (L,) int64 row of each of ``layout.links``.
            stimuli: what the robot sees.
            pressures: taxel name -> pressure in units of ``touch_full_scale`` (absent
                taxels read 0); None or empty: no touch.
            side: keep only this arm's points (``"right"`` / ``"left"``); None: both.

        Returns:
            ``(skin, points)``.

        Raises:
            LinkPoseError: a skin link's frame is not finite or not a rotation.
            PPSValueError: ``link_rows`` does not give one row per skin link, a bad side,
                or a NaN / negative pressure.
            TaxelNameError: a pressure names an unknown taxel.
        """
        keep = self._keep_params.get(side)
        if keep is None:
            keep = self._keep(side)
        rows_idx = self._checked_link_rows(link_rows)
        if self._compiled is not None and self._compiled_touch is not None:
            if pressures:
                m = len(pressures)
                try:  # [taxel indices, pressures]: a bad name or value raises here
                    packed = np.fromiter(itertools.chain(
                        map(self._taxel_index.__getitem__, pressures), pressures.values()),
                        float, 2 * m).reshape(2, m)
                except (KeyError, TypeError, ValueError):
                    packed = None
            else:
                packed = self._no_pressures
            if packed is not None:
                result = self._compiled.evaluate_points(
                    xpos, xmat, rows_idx, stimuli, _stimulus_rows(stimuli), packed,
                    self._compiled_touch.graph, keep)
                if result is not None:
                    return result
            # pressures the compiled call does not take (a bad name or value, or one only
            # float() reads): the plain entries, which raise their errors
        skin, visual = self.evaluate_frames(xpos, xmat, rows_idx, stimuli)
        points = list(visual)
        if pressures:
            points += self.tactile_points_skin(skin, pressures)
        if side is not None:
            points = [p for p in points if p.side == side]
        return skin, self._pack(points)

    def _keep(self, side: Side | None) -> np.ndarray:
        """The compiled call's params for ``side`` (cached): touch constants and a keep
        flag per body part."""
        if side not in (None, "right", "left"):
            raise PPSValueError(f"side = {side!r} must be 'right', 'left' or None (both arms)")
        flags = [1.0 if side is None or s == side else 0.0 for s, _ in self.layout.parts]
        params = np.array([self.touch_full_scale, self.touch_threshold, MIN_NORMAL_SUM,
                           *flags])
        params.setflags(write=False)
        self._keep_params[side] = params
        return params

    def _pack(self, points: Sequence[PPSPoint]) -> PPSPoints:
        """:class:`PPSPoints` of ``points`` (of this layout's body parts)."""
        parts = self.layout.parts
        rows = np.array([[*p.p_root, *p.n_root, p.activation, 1.0 if p.tactile else 0.0,
                          parts.index((p.side, p.part))] for p in points],
                        dtype=float).reshape(len(points), POINT_ROW.width)
        rows.setflags(write=False)
        return PPSPoints(rows, parts, self.layout.part_links)

    def _checked_link_rows(self, link_rows: np.ndarray) -> np.ndarray:
        """``link_rows`` checked (one int64 row per skin link); a read-only array is
        checked once and trusted afterwards (a control loop passes the same array)."""
        if link_rows is self._frame_rows:
            return link_rows
        rows_idx = np.asarray(link_rows)
        if rows_idx.shape != (len(self.layout.links),) or rows_idx.dtype != np.int64:
            raise PPSValueError(
                f"link_rows must be an int64 array with one row per skin link "
                f"{list(self.layout.links)}, got {rows_idx.dtype} of shape "
                f"{rows_idx.shape}")
        if not rows_idx.flags.writeable:
            self._frame_rows = rows_idx  # read-only: cannot change once checked
        return rows_idx

    def evaluate_skin(self, skin: SkinState, stimuli: Sequence[Stimulus]) -> PPSState:
        """:meth:`evaluate` for an already posed skin."""
        if not stimuli:
            zeros = np.zeros(len(self.layout))
            zeros.setflags(write=False)
            return PPSState(skin, zeros, np.zeros((0, len(self.layout))), (), ())
        rows = _stimulus_rows(stimuli)
        names = tuple(s.name for s in stimuli)
        if self._compiled is not None:
            a, taxel_a, points = self._compiled.evaluate_skin(skin, stimuli, rows)
            return PPSState(skin, taxel_a, a, names, points)
        a = self._pairs(skin, stimuli, rows)
        taxel_a = a.max(axis=0)
        np.minimum(taxel_a, 1.0, out=taxel_a)
        taxel_a.setflags(write=False)
        a.setflags(write=False)
        return PPSState(skin, taxel_a, a, names, aggregate(skin, taxel_a, self.threshold))

    # ------------------------------------------------------------------ touch
    def tactile_points(self, T_root_link: Mapping[str, np.ndarray],
                       pressures: Mapping[str, float]) -> tuple[PPSPoint, ...]:
        """Tactile super-contacts (``tactile=True``) from skin pressures.

        Args:
            T_root_link: link poses as for :meth:`evaluate`.
            pressures: taxel name (``"r_forearm_skin_7"``, ``"l_palm_2"``, ...) ->
                pressure in units of ``touch_full_scale``; absent taxels read 0.
        """
        return self.tactile_points_skin(self.pose(T_root_link), pressures)

    def tactile_points_skin(self, skin: SkinState, pressures: Mapping[str, float]
                            ) -> tuple[PPSPoint, ...]:
        """:meth:`tactile_points` for an already posed skin (e.g. ``PPSState.skin`` of this
        period's :meth:`evaluate`, which saves posing the taxels twice).

        The numba backend merges the pressed taxels in one compiled call
        (:class:`pps_bt.pps.compiled.CompiledTouch`); the numpy backend runs the reference
        :func:`pps_bt.pps.tactile.super_contacts`. Both give the same points (to rounding).
        """
        pressure = pressure_vector(skin, pressures, self.touch_full_scale)
        if self._compiled_touch is not None:
            return self._compiled_touch.super_contacts(skin.features, pressure,
                                                       self.touch_threshold)
        return super_contacts(skin, pressure, self._neighbours, self.touch_threshold)
