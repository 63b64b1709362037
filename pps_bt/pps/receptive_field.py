"""The visual receptive field (RF) of one skin taxel: geometry, histogram, Parzen activation.

Thesis §3.2.3 (after Roncone et al. 2015, 2016; defaults of robotology/peripersonal-space).
In the taxel frame (z along the outward skin normal) the RF is a spherical sector of
half-angle 50° whose apex lies 0.0587 m behind the taxel, so it is 7 cm wide (radius) at
the skin; it reaches 0.45 m out and 0.05 m behind the skin. A stimulus (a sphere of centre
``p`` and radius ``r`` in the taxel frame) is moved by ``r`` towards the skin along z, and
its distance is the signed norm of that point (negative behind the skin).

What the RF *knows* is a histogram over that distance: 20 bins of 2.5 cm over
[-0.05, 0.45] m, each with a count of positive events (the stimulus went on to touch the
taxel) and negative ones. The activation is their ratio ``pos / (pos + neg)`` smoothed by
a Parzen window: one Gaussian per bin, centred at the bin's start, of standard deviation
one bin width, summed and divided by the sum's maximum over the range so the peak is 1.
It reads as the probability that the stimulus will touch this taxel.

The default is the hand-designed uniform ("perfect") histogram of the thesis; a learned
one can be saved and loaded (:meth:`ReceptiveField.save`, :meth:`ReceptiveField.load`)
or grown from events (:meth:`ReceptiveField.with_samples`). A field may carry a second
input, the time to contact [s] (DESIGN.md §3: "an optional second input dimension"): the
histogram is then (distance bins, time bins) and the Parzen window a product of Gaussians.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pps_bt.arrays import readonly as _readonly
from pps_bt.pps.errors import HistogramFileError, ReceptiveFieldError

__all__ = [
    "UNIFORM_POSITIVE",
    "UNIFORM_NEGATIVE",
    "FILE_FORMAT",
    "ReceptiveField",
]

# The "perfect" histogram of the thesis (robotology/peripersonal-space defaults, DESIGN.md §3):
# positive counts per 2.5 cm bin from -5 cm to +45 cm, 100 negative counts in every bin.
UNIFORM_POSITIVE: tuple[float, ...] = (
    480, 555, 480, 160, 80, 60, 50, 40, 35, 25, 15, 10, 6, 3, 1, 0, 0, 0, 0, 0,
)
UNIFORM_NEGATIVE: tuple[float, ...] = (100,) * 20

FILE_FORMAT = "pps-bt-receptive-field"
_FILE_VERSION = 1
# Resolution of the activation tables of the fast path (exact Parzen sums are evaluated
# on them once, at construction). The 1D table holds the value at every 0.01 mm grid
# point from the range start (nearest lookup, error below 1e-4), with a 0 cell on either
# side. Grid points, not cell edges, sit at round distances, so a stimulus at a round
# distance (on a taxel, at 0.1 m, behind the skin by a round radius) reads its own grid
# value whatever the rounding of its computed distance: both backends agree there.
_TABLE_STEP_1D_M = 1e-5
# The signed distance flips sign across the skin plane (z = 0): a point less than this far
# behind it [m] counts as in front, so a stimulus constructed in a taxel's skin plane (the
# neighbours of a stimulus on a flat palm) is not signed by rounding noise (~1e-16 m).
SKIN_PLANE_TOL_M = 1e-9
_TABLE_POINTS_2D = (501, 301)




def _gaussians(x: np.ndarray, starts: np.ndarray, sigma: float) -> np.ndarray:
    """(..., n_bins) unnormalised Gaussians of ``x`` around each bin start."""
    return np.asarray(np.exp(-0.5 * ((x[..., None] - starts) / sigma) ** 2))


@dataclass(frozen=True, eq=False)
class ReceptiveField:
    """The visual receptive field shared by the taxels (geometry + histogram).

    Attributes:
        positive: positive event counts, shape ``(n_d,)`` or ``(n_d, n_t)`` with a
            time-to-contact dimension; finite, non-negative.
        negative: negative event counts, same shape as ``positive``.
        distance_range_m: (start, end) of the histogram and of the RF along the
            stimulus distance [m]; the default -0.05 .. 0.45 m.
        half_angle_rad: half-angle of the spherical sector [rad] (50°).
        apex_offset_m: how far behind the taxel the sector's apex lies [m] (0.0587 m).
        ttc_range_s: (start, end) of the time-to-contact bins [s]; only read when the
            histogram is 2D. Times beyond the end count as the end (no threat soon).
    """

    positive: np.ndarray
    negative: np.ndarray
    distance_range_m: tuple[float, float] = (-0.05, 0.45)
    half_angle_rad: float = math.radians(50.0)
    apex_offset_m: float = 0.0587
    ttc_range_s: tuple[float, float] = (0.0, 3.0)
    _table_1d: np.ndarray = field(init=False, repr=False)
    _table_scale: float = field(init=False, repr=False)
    _table_offset: float = field(init=False, repr=False)
    _table_t_s: np.ndarray | None = field(init=False, repr=False)
    _table_2d: np.ndarray | None = field(init=False, repr=False)
    _norm_1d: float = field(init=False, repr=False)
    _norm_2d: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pos = np.array(self.positive, dtype=float)
        neg = np.array(self.negative, dtype=float)
        if pos.ndim not in (1, 2) or pos.shape != neg.shape or pos.shape[0] < 2:
            raise ReceptiveFieldError(
                f"histogram counts must be two arrays of the same shape (n_d,) or (n_d, n_t) "
                f"with n_d >= 2; got positive {pos.shape} and negative {neg.shape}"
            )
        if pos.ndim == 2 and pos.shape[1] < 2:
            raise ReceptiveFieldError(
                f"a time-to-contact histogram needs at least 2 time bins, got {pos.shape[1]}"
            )
        for name, counts in (("positive", pos), ("negative", neg)):
            if not np.isfinite(counts).all() or (counts < 0).any():
                raise ReceptiveFieldError(
                    f"{name} counts must be finite and >= 0; got {counts.tolist()}"
                )
        if pos.sum() <= 0:
            raise ReceptiveFieldError(
                "the histogram has no positive count, so its activation is 0 everywhere; "
                "use ReceptiveField.uniform() or add positive events"
            )
        d0, d1 = (float(v) for v in self.distance_range_m)
        if not (math.isfinite(d0) and math.isfinite(d1) and d0 < d1):
            raise ReceptiveFieldError(
                f"distance_range_m must be finite with start < end, got {self.distance_range_m}"
            )
        t0, t1 = (float(v) for v in self.ttc_range_s)
        if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
            raise ReceptiveFieldError(
                f"ttc_range_s must be finite with 0 <= start < end [s], got {self.ttc_range_s}"
            )
        if not 0.0 < float(self.half_angle_rad) < math.pi / 2:
            raise ReceptiveFieldError(
                f"half_angle_rad must lie in (0, pi/2), got {self.half_angle_rad}"
            )
        if not (math.isfinite(self.apex_offset_m) and self.apex_offset_m >= 0.0):
            raise ReceptiveFieldError(
                f"apex_offset_m must be finite and >= 0, got {self.apex_offset_m}"
            )
        set_ = object.__setattr__
        set_(self, "positive", _readonly(pos))
        set_(self, "negative", _readonly(neg))
        set_(self, "distance_range_m", (d0, d1))
        set_(self, "ttc_range_s", (t0, t1))
        set_(self, "half_angle_rad", float(self.half_angle_rad))
        set_(self, "apex_offset_m", float(self.apex_offset_m))
        # Tables of the exact Parzen sums, for fast lookup: the value at each grid point
        # d0 + k step (k = 0 .. n_cells), read for distances within half a step of it, and
        # a zero cell on either side for distances out of range. Table index of distance d:
        # int(d / step + offset) with offset = pad + 1/2 - d0 / step (rounding to nearest).
        n_cells = int(round((d1 - d0) / _TABLE_STEP_1D_M))
        step = (d1 - d0) / n_cells
        pad = 1
        grid = np.linspace(d0, d1, n_cells + 1)
        raw = self._parzen_sum_1d(grid)
        set_(self, "_norm_1d", float(raw.max()))
        table = np.zeros(pad + n_cells + 2)
        table[pad:pad + n_cells + 1] = raw / self._norm_1d
        set_(self, "_table_1d", _readonly(table))
        set_(self, "_table_scale", 1.0 / step)
        set_(self, "_table_offset", pad + 0.5 - d0 / step)
        if self.has_ttc:
            grid_d2 = np.linspace(d0, d1, _TABLE_POINTS_2D[0])
            grid_t = np.linspace(t0, t1, _TABLE_POINTS_2D[1])
            raw_2d = self._parzen_sum_2d(grid_d2[:, None], grid_t[None, :])
            set_(self, "_norm_2d", float(raw_2d.max()))
            set_(self, "_table_t_s", _readonly(grid_t))
            set_(self, "_table_2d", _readonly(raw_2d / self._norm_2d))
        else:
            set_(self, "_norm_2d", 1.0)
            set_(self, "_table_t_s", None)
            set_(self, "_table_2d", None)

    # ------------------------------------------------------------------ constructors
    @classmethod
    @functools.cache
    def uniform(cls) -> ReceptiveField:
        """The hand-designed uniform field of thesis §3.2.3 (the default of the package).

        Built once (its tables take a few milliseconds) and shared: fields are immutable.
        """
        return cls(np.array(UNIFORM_POSITIVE), np.array(UNIFORM_NEGATIVE))

    # ------------------------------------------------------------------ geometry
    @property
    def n_bins(self) -> int:
        """Number of distance bins (20 by default)."""
        return int(self.positive.shape[0])

    @property
    def bin_width_m(self) -> float:
        """Width of one distance bin [m] (0.025 m by default); the Parzen sigma."""
        d0, d1 = self.distance_range_m
        return (d1 - d0) / self.n_bins

    @property
    def bin_starts_m(self) -> np.ndarray:
        """(n_d,) start of each distance bin [m]: the Parzen Gaussians' centres."""
        return self.distance_range_m[0] + self.bin_width_m * np.arange(self.n_bins)

    @property
    def has_ttc(self) -> bool:
        """Whether the histogram has a time-to-contact dimension."""
        return self.positive.ndim == 2

    @property
    def n_ttc_bins(self) -> int:
        """Number of time-to-contact bins (0 for a distance-only field)."""
        return int(self.positive.shape[1]) if self.has_ttc else 0

    @property
    def ttc_bin_width_s(self) -> float:
        """Width of one time-to-contact bin [s] (the Parzen sigma along time)."""
        if not self.has_ttc:
            raise ReceptiveFieldError("this receptive field has no time-to-contact dimension")
        t0, t1 = self.ttc_range_s
        return (t1 - t0) / self.n_ttc_bins

    @property
    def ttc_bin_starts_s(self) -> np.ndarray:
        """(n_t,) start of each time-to-contact bin [s]."""
        return self.ttc_range_s[0] + self.ttc_bin_width_s * np.arange(self.n_ttc_bins)

    @property
    def skin_radius_m(self) -> float:
        """Radius of the sector where it crosses the skin plane (z = 0) [m]: 0.07 m."""
        return self.apex_offset_m * math.tan(self.half_angle_rad)

    def signed_distance(
        self, z_m: np.ndarray, lateral_sq_m2: np.ndarray, radius_m: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """Signed RF distance of stimuli, ``+inf`` where they lie outside the sector.

        Args:
            z_m: (...) coordinate of each stimulus centre along the taxel normal [m].
            lateral_sq_m2: (...) squared distance of the centre from the normal axis [m²].
            radius_m: stimulus radius [m], broadcast against ``z_m``; it is subtracted
                from z (the sphere's point nearest the skin along the normal).

        Returns:
            (...) signed norm of the shifted point in the taxel frame [m] (negative behind
            the skin by more than ``SKIN_PLANE_TOL_M``, 1 nm); ``inf`` outside the sector
            or the distance range, where the activation is 0.
        """
        z = np.asarray(z_m, dtype=float) - radius_m
        lateral_sq = np.maximum(np.asarray(lateral_sq_m2, dtype=float), 0.0)
        distance = np.copysign(np.sqrt(lateral_sq + z * z), z + SKIN_PLANE_TOL_M)
        reach = (z + self.apex_offset_m) * math.tan(self.half_angle_rad)
        d0, d1 = self.distance_range_m
        inside = ((reach >= 0.0) & (lateral_sq <= reach * reach)
                  & (distance >= d0) & (distance <= d1))
        return np.where(inside, distance, np.inf)

    def sector_distance(self, p_taxel: np.ndarray, radius_m: np.ndarray | float = 0.0
                        ) -> np.ndarray:
        """:meth:`signed_distance` of stimulus centres given in the taxel frame.

        Args:
            p_taxel: (..., 3) stimulus centres in the taxel frame (z = normal) [m].
            radius_m: stimulus radius [m], broadcast against ``p_taxel[..., 0]``.
        """
        p = np.asarray(p_taxel, dtype=float)
        return self.signed_distance(p[..., 2], p[..., 0] ** 2 + p[..., 1] ** 2, radius_m)

    # ------------------------------------------------------------------ activation
    def _weights(self, marginal: bool) -> np.ndarray:
        pos, neg = self.positive, self.negative
        if marginal and self.has_ttc:
            pos, neg = pos.sum(axis=1), neg.sum(axis=1)
        total = pos + neg
        return np.asarray(np.divide(pos, total, out=np.zeros_like(total), where=total > 0))

    def _parzen_sum_1d(self, d: np.ndarray) -> np.ndarray:
        g = _gaussians(np.asarray(d, dtype=float), self.bin_starts_m, self.bin_width_m)
        return np.asarray(g @ self._weights(marginal=True))

    def _parzen_sum_2d(self, d: np.ndarray, t: np.ndarray) -> np.ndarray:
        d, t = np.broadcast_arrays(np.asarray(d, dtype=float), np.asarray(t, dtype=float))
        gd = _gaussians(d, self.bin_starts_m, self.bin_width_m)
        gt = _gaussians(t, self.ttc_bin_starts_s, self.ttc_bin_width_s)
        return np.asarray(np.einsum("...i,ij,...j->...", gd, self._weights(marginal=False), gt))

    def parzen(self, distance_m: np.ndarray | float, ttc_s: np.ndarray | float | None = None
               ) -> np.ndarray:
        """Exact Parzen-window activation in [0, 1] (sums every Gaussian; the reference).

        Args:
            distance_m: (...) signed RF distance [m]; 0 outside ``distance_range_m``.
            ttc_s: (...) time to contact [s] for a 2D field, clipped to ``ttc_range_s``;
                ``None`` uses the distance marginal of the histogram.
        """
        d = np.asarray(distance_m, dtype=float)
        d0, d1 = self.distance_range_m
        inside = (d >= d0) & (d <= d1)
        safe_d = np.where(inside, d, d0)
        if ttc_s is None:
            value = self._parzen_sum_1d(safe_d) / self._norm_1d
        else:
            t = self._check_ttc(ttc_s)
            value = self._parzen_sum_2d(safe_d, t) / self._norm_2d
        return np.where(inside, value, 0.0)

    def activation(self, distance_m: np.ndarray | float, ttc_s: np.ndarray | float | None = None
                   ) -> np.ndarray:
        """Activation in [0, 1] looked up in tables of :meth:`parzen` (the fast path).

        The distance table has a 0.01 mm step (nearest grid point: within 1e-4 of
        :meth:`parzen`; the range ends are read half a step, 5 µm, beyond
        ``distance_range_m``); the 2D one 1 mm × ``ttc_range_s / 300``, bilinear.

        Args:
            distance_m: (...) signed RF distance [m]; ``inf``, NaN or anything outside
                ``distance_range_m`` gives 0.
            ttc_s: (...) time to contact [s] (2D fields only), clipped to
                ``ttc_range_s``; ``None`` uses the distance marginal.
        """
        d = np.asarray(distance_m, dtype=float)
        if ttc_s is None:
            u = d * self._table_scale + self._table_offset
            return self.lookup(np.where(np.isfinite(u), u, 0.0))
        t = self._check_ttc(ttc_s)
        assert self._table_2d is not None and self._table_t_s is not None
        d0, d1 = self.distance_range_m
        t0, t1 = self.ttc_range_s
        nd, nt = self._table_2d.shape
        inside = (d >= d0) & (d <= d1)
        u = (np.where(inside, d, d0) - d0) / (d1 - d0) * (nd - 1)
        v = (np.clip(t, t0, t1) - t0) / (t1 - t0) * (nt - 1)
        i = np.minimum(u.astype(int), nd - 2)
        j = np.minimum(v.astype(int), nt - 2)
        fu, fv = u - i, v - j
        tab = self._table_2d
        value = ((1 - fu) * (1 - fv) * tab[i, j] + fu * (1 - fv) * tab[i + 1, j]
                 + (1 - fu) * fv * tab[i, j + 1] + fu * fv * tab[i + 1, j + 1])
        return np.where(inside, value, 0.0)

    @property
    def table_scale(self) -> float:
        """Table cells per metre of distance: ``u = distance * table_scale + table_offset``."""
        return self._table_scale

    @property
    def table_offset(self) -> float:
        """Table index of distance 0 (see :attr:`table_scale`)."""
        return self._table_offset

    def lookup(self, u: np.ndarray) -> np.ndarray:
        """Activation at table positions ``u = distance * table_scale + table_offset``.

        ``u`` must be finite; positions before the range or past its end read 0. This is
        the inner step of the evaluator: one clip and one gather. ``u`` is clipped in
        place.
        """
        np.maximum(u, 0.0, out=u)
        np.minimum(u, self._table_1d.shape[0] - 1, out=u)
        return self._table_1d[u.astype(np.intp)]

    def _check_ttc(self, ttc_s: np.ndarray | float) -> np.ndarray:
        if not self.has_ttc:
            raise ReceptiveFieldError(
                "this receptive field has no time-to-contact dimension: pass ttc_s=None, or "
                "build the field from (n_d, n_t) histograms"
            )
        t = np.asarray(ttc_s, dtype=float)
        if np.isnan(t).any():
            raise ReceptiveFieldError("time to contact is NaN; pass +inf for a receding stimulus")
        return np.asarray(np.clip(t, *self.ttc_range_s))

    def crossing_distance(self, level: float = 0.2, gain: float = 1.0) -> float:
        """Farthest RF distance [m] at which ``gain * parzen(d)`` still reaches ``level``.

        For the uniform field and level 0.2 this is where avoidance starts: 0.192 m for a
        gain of 1 (θ = 0), 0.111 m for 0.5 (θ = -0.5) and 0.236 m for 2 (θ = +1), the
        distances of thesis Fig. 3.3 (there read from the RF apex to the centre of a
        3.5 cm hand: add :attr:`apex_offset_m` and the radius). Found on a 0.1 mm grid,
        then refined by bisection to 1e-7 m; ``nan`` when the level is never reached.
        """
        d0, d1 = self.distance_range_m
        grid = np.linspace(d0, d1, int(round((d1 - d0) / 1e-4)) + 1)
        above = np.flatnonzero(gain * self.parzen(grid) >= level)
        if above.size == 0:
            return math.nan
        k = int(above[-1])
        if k == grid.size - 1:
            return d1
        lo, hi = float(grid[k]), float(grid[k + 1])
        while hi - lo > 1e-7:
            mid = 0.5 * (lo + hi)
            if gain * float(self.parzen(mid)) >= level:
                lo = mid
            else:
                hi = mid
        return lo

    # ------------------------------------------------------------------ learning
    def with_samples(
        self,
        distance_m: Sequence[float] | np.ndarray,
        touched: Sequence[bool] | np.ndarray,
        ttc_s: Sequence[float] | np.ndarray | None = None,
    ) -> ReceptiveField:
        """A copy with events added to the histogram (how a field is learned).

        Args:
            distance_m: (k,) RF distances at which stimuli were seen [m]; values outside
                ``distance_range_m`` are ignored.
            touched: (k,) whether each stimulus went on to touch the taxel (positive event).
            ttc_s: (k,) time to contact of each event [s], required for a 2D field.
        """
        d = np.asarray(distance_m, dtype=float).ravel()
        hit = np.asarray(touched, dtype=bool).ravel()
        if d.shape != hit.shape or np.isnan(d).any():
            raise ReceptiveFieldError(
                f"distance_m and touched must be the same length without NaN, got {d.shape} "
                f"and {hit.shape}"
            )
        d0, d1 = self.distance_range_m
        keep = (d >= d0) & (d <= d1)
        i = np.minimum(((d[keep] - d0) / self.bin_width_m).astype(int), self.n_bins - 1)
        pos, neg = self.positive.copy(), self.negative.copy()
        if self.has_ttc:
            if ttc_s is None:
                raise ReceptiveFieldError("a 2D receptive field needs ttc_s for every sample")
            t = np.clip(np.asarray(ttc_s, dtype=float).ravel(), *self.ttc_range_s)
            if t.shape != d.shape:
                raise ReceptiveFieldError(f"ttc_s has shape {t.shape}, expected {d.shape}")
            j = np.minimum(((t[keep] - self.ttc_range_s[0]) / self.ttc_bin_width_s).astype(int),
                           self.n_ttc_bins - 1)
            np.add.at(pos, (i[hit[keep]], j[hit[keep]]), 1.0)
            np.add.at(neg, (i[~hit[keep]], j[~hit[keep]]), 1.0)
        else:
            if ttc_s is not None:
                raise ReceptiveFieldError(
                    "this receptive field has no time-to-contact dimension: pass ttc_s=None"
                )
            np.add.at(pos, i[hit[keep]], 1.0)
            np.add.at(neg, i[~hit[keep]], 1.0)
        return ReceptiveField(pos, neg, self.distance_range_m, self.half_angle_rad,
                              self.apex_offset_m, self.ttc_range_s)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """The field as plain JSON-able data (the body of :meth:`save`)."""
        return {
            "format": FILE_FORMAT,
            "version": _FILE_VERSION,
            "distance_range_m": list(self.distance_range_m),
            "half_angle_rad": self.half_angle_rad,
            "apex_offset_m": self.apex_offset_m,
            "ttc_range_s": list(self.ttc_range_s) if self.has_ttc else None,
            "positive": self.positive.tolist(),
            "negative": self.negative.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Any) -> ReceptiveField:
        """Inverse of :meth:`to_dict`; raises :class:`HistogramFileError` on bad data."""
        if not isinstance(data, dict):
            raise HistogramFileError(f"expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FILE_FORMAT:
            raise HistogramFileError(
                f"'format' is {data.get('format')!r}, expected {FILE_FORMAT!r}: "
                "write the file with ReceptiveField.save"
            )
        if data.get("version") != _FILE_VERSION:
            raise HistogramFileError(
                f"unsupported version {data.get('version')!r}; this pps-bt reads version "
                f"{_FILE_VERSION}"
            )
        missing = [k for k in ("distance_range_m", "half_angle_rad", "apex_offset_m",
                               "positive", "negative") if k not in data]
        if missing:
            raise HistogramFileError(f"receptive-field data lacks {missing}")
        try:
            kwargs: dict[str, Any] = {
                "positive": np.array(data["positive"], dtype=float),
                "negative": np.array(data["negative"], dtype=float),
                "distance_range_m": tuple(float(v) for v in data["distance_range_m"]),
                "half_angle_rad": float(data["half_angle_rad"]),
                "apex_offset_m": float(data["apex_offset_m"]),
            }
            if data.get("ttc_range_s") is not None:
                kwargs["ttc_range_s"] = tuple(float(v) for v in data["ttc_range_s"])
        except (TypeError, ValueError) as exc:
            raise HistogramFileError(f"receptive-field data has a malformed value: {exc}") from exc
        if len(kwargs["distance_range_m"]) != 2 or len(kwargs.get("ttc_range_s", (0, 1))) != 2:
            raise HistogramFileError("distance_range_m and ttc_range_s must be [start, end] pairs")
        if kwargs["positive"].ndim == 2 and data.get("ttc_range_s") is None:
            raise HistogramFileError("a 2D histogram needs 'ttc_range_s' [s]")
        try:
            return cls(**kwargs)
        except HistogramFileError:
            raise
        except ReceptiveFieldError as exc:
            raise HistogramFileError(str(exc)) from exc

    def save(self, path: str | Path) -> Path:
        """Write the field as JSON to ``path``; returns the path."""
        out = Path(path)
        out.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return out

    @classmethod
    def load(cls, path: str | Path) -> ReceptiveField:
        """Read a field written by :meth:`save`.

        Raises:
            HistogramFileError: the file is missing, not JSON, or not a valid field.
        """
        src = Path(path)
        try:
            text = src.read_text()
        except OSError as exc:
            raise HistogramFileError(f"cannot read receptive-field file {src}: {exc}") from exc
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise HistogramFileError(f"{src} is not JSON ({exc}); write it with ReceptiveField.save"
                                     ) from exc
        try:
            return cls.from_dict(data)
        except HistogramFileError as exc:
            raise HistogramFileError(f"{src}: {exc}") from exc

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ReceptiveField):
            return NotImplemented
        return (self.positive.shape == other.positive.shape
                and bool(np.array_equal(self.positive, other.positive))
                and bool(np.array_equal(self.negative, other.negative))
                and self.distance_range_m == other.distance_range_m
                and self.half_angle_rad == other.half_angle_rad
                and self.apex_offset_m == other.apex_offset_m
                and (not self.has_ttc or self.ttc_range_s == other.ttc_range_s))

    __hash__ = object.__hash__
