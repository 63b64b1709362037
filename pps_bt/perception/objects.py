"""Objects from a depth map and a colour image: in a partner's hand, and on the tables.

Two extractors, both plain components with a typed ``process(...)`` call:

* :class:`InHandExtractor` (thesis §4.2.2): an image box around the projected hand
  keypoint, sized by the hand's depth (``half = f · box_half_m / z``); inside it the pixels
  near the hand's depth (the partner's body lies behind) are split into surfaces at depth
  and colour edges; the surfaces that are not the partner's own hand and forearm and that
  touch the hand make the held object.
* :class:`TableObjectExtractor`: a RANSAC plane per table in view (the tables' footprints
  and heights are plain data, :class:`TableRegion`), the points above it split into
  surfaces the same way, and each surface that rests on the plane is an object.

Both give frozen :class:`ObjectObservation` values: position, size, colour, hue
histogram and point cloud in the robot root frame. Labels are left empty; a recogniser
(:mod:`pps_bt.perception.recognition`) fills them.

Surfaces are the connected components (OpenCV) of a pixel mask in which a pixel is
removed where its right or lower neighbour lies across a depth jump or a colour edge
(distance in the CIE a*b* chroma plane: brightness and shading do not cut a surface,
a change of colour does). Exclusion volumes (:class:`Capsule`, :class:`Box`) keep the
robot's own hands, the partner's body or a fixture such as the basket out.

Centre estimate: a camera sees the near side of an object. Horizontally, along the
viewing direction ``d`` the centre is put half the object's width behind its nearest
visible point (the width is measured across ``d``, where the silhouette gives it whole;
the larger of it and the visible depth is used); across ``d`` it is the middle of the
silhouette. Vertically, a table object spans from the table plane to its highest point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.perception.depth_map import DepthMap

__all__ = [
    "Box",
    "Capsule",
    "HandKeypoint",
    "HUE_BINS",
    "InHandConfig",
    "InHandExtractor",
    "ObjectObservation",
    "Plane",
    "TableConfig",
    "TableObjectExtractor",
    "TableRegion",
    "TableScene",
    "fit_plane_ransac",
    "merge_adjacent",
    "surfaces",
]

HUE_BINS = 36
"""Bins of :attr:`ObjectObservation.hue_histogram` over the CIE a*b* hue angle (10° each)."""

_CHROMA_MIN = 12.0
"""A pixel whose a*b* chroma (OpenCV 8-bit Lab units, ≈ CIE units) is below this is
achromatic (black, grey, white): its hue is not counted."""

_EDGE_CHROMA_MIN = 5.0
"""Hue edges are looked for between pixels of at least this chroma: a surface darkening
into shadow keeps its hue down to low chroma, and a lower bar keeps its shaded fringe
from bridging it to a neighbour of another colour."""


def _vec3(value: npt.ArrayLike, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ConfigurationError(f"{what} must be a finite (3,) vector [m], got {value!r}")
    return readonly(v)


def _positive(value: float, what: str, zero_ok: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not zero_ok):
        raise ConfigurationError(f"{what} must be a finite number > 0, got {value!r}")
    return v


# ---------------------------------------------------------------------------- values
@dataclass(frozen=True, eq=False)
class ObjectObservation:
    """One object seen in one frame.

    Attributes:
        position: (3,) estimated centre of the object's bounding box [m], root frame.
        dimensions: (3,) extents [m] along the horizontal viewing direction, across it,
            and vertically (the visible depth can be short of the true one).
        colour: (3,) median RGB of its pixels in [0, 1].
        hue_histogram: (:data:`HUE_BINS`,) share of its chromatic pixels per a*b* hue
            angle bin (bin k covers [10k, 10k + 10) degrees); sums to 1 (0 if none).
        achromatic: share of its pixels without a reliable hue (black, grey, white).
        points: (N, 3) float32 its points [m], root frame (the grasp planner's cloud).
        box_px: (u0, v0, u1, v1) its pixels' bounding box in the camera image [px].
        label: the recognised class, or None before recognition (``"unknown"`` when the
            recogniser found no match).
        label_confidence: in [0, 1].
        camera: the camera it was seen by.
        time: when [s].
        in_hand_of: ``"partner/right_hand"``-style ``agent/hand`` holding it, or None
            (on a table).
        table: the table it rests on, or None.
    """

    position: np.ndarray
    dimensions: np.ndarray
    colour: np.ndarray
    hue_histogram: np.ndarray = field(repr=False)
    achromatic: float
    points: np.ndarray = field(repr=False)
    box_px: tuple[int, int, int, int]
    camera: str
    time: float
    label: str | None = None
    label_confidence: float = 0.0
    in_hand_of: str | None = None
    table: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, "position"))
        dims = _vec3(self.dimensions, "dimensions")
        if (dims < 0).any():
            raise ConfigurationError(f"dimensions must be >= 0 [m], got {dims}")
        object.__setattr__(self, "dimensions", dims)
        colour = readonly(self.colour)
        if colour.shape != (3,) or not ((colour >= 0) & (colour <= 1)).all():
            raise ConfigurationError(f"colour must be (3,) RGB in [0, 1], got {self.colour!r}")
        object.__setattr__(self, "colour", colour)
        hist = readonly(self.hue_histogram)
        if hist.shape != (HUE_BINS,) or not np.isfinite(hist).all():
            raise ConfigurationError(f"hue_histogram must be ({HUE_BINS},), got {hist.shape}")
        object.__setattr__(self, "hue_histogram", hist)
        points = readonly(self.points, np.float32)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ConfigurationError(f"points must be (N, 3), got {points.shape}")
        object.__setattr__(self, "points", points)
        if not 0.0 <= self.label_confidence <= 1.0:
            raise ConfigurationError(
                f"label_confidence must be in [0, 1], got {self.label_confidence!r}")
        object.__setattr__(self, "box_px", tuple(int(b) for b in self.box_px))
        object.__setattr__(self, "time", float(self.time))


@dataclass(frozen=True)
class Capsule:
    """A volume to keep out: the segment a-b [m] (root frame) swollen by ``radius`` [m];
    a sphere when ``a == b``."""

    a: np.ndarray
    b: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _vec3(self.a, "capsule end a"))
        object.__setattr__(self, "b", _vec3(self.b, "capsule end b"))
        object.__setattr__(self, "radius", _positive(self.radius, "capsule radius"))

    @classmethod
    def sphere(cls, centre: npt.ArrayLike, radius: float) -> Capsule:
        """A sphere of ``radius`` [m] at ``centre`` [m]."""
        return cls(np.asarray(centre, float), np.asarray(centre, float), radius)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance of (N, 3) points to the capsule's surface [m] (< 0 inside)."""
        ab = self.b - self.a
        length2 = float(ab @ ab)
        rel = points - self.a
        t = np.clip(rel @ ab / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
        closest = self.a + t[:, None] * ab
        d: np.ndarray = np.linalg.norm(points - closest, axis=1) - self.radius
        return d


@dataclass(frozen=True)
class Box:
    """An axis-aligned volume to keep out (a fixture: the basket): centre and half
    extents [m], root frame."""

    centre: np.ndarray
    half: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vec3(self.centre, "box centre"))
        half = _vec3(self.half, "box half extents")
        if (half <= 0).any():
            raise ConfigurationError(f"box half extents must be > 0 [m], got {half}")
        object.__setattr__(self, "half", half)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed distance to the box's surface [m] (< 0 inside)."""
        q = np.abs(points - self.centre) - self.half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        d: np.ndarray = outside + inside
        return d


Volume = Capsule | Box


def _bounds(volume: Volume) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lo, hi) of a volume [m]."""
    if isinstance(volume, Capsule):
        return (np.minimum(volume.a, volume.b) - volume.radius,
                np.maximum(volume.a, volume.b) + volume.radius)
    return volume.centre - volume.half, volume.centre + volume.half


def _outside(points: np.ndarray, volumes: Sequence[Volume], margin: float) -> np.ndarray:
    """(N,) whether each of (N, 3) points lies further than ``margin`` [m] from every
    volume. Only the points inside a volume's bounds are measured."""
    keep = np.ones(len(points), dtype=bool)
    if not len(points):
        return keep
    p_lo, p_hi = points.min(axis=0), points.max(axis=0)
    for volume in volumes:
        lo, hi = _bounds(volume)
        lo, hi = lo - margin, hi + margin
        if (lo > p_hi).any() or (hi < p_lo).any():
            continue
        near = np.flatnonzero((points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0])
                              & (points[:, 1] >= lo[1]) & (points[:, 1] <= hi[1])
                              & (points[:, 2] >= lo[2]) & (points[:, 2] <= hi[2]))
        if len(near):
            keep[near[volume.distance(points[near].astype(float)) <= margin]] = False
    return keep


@dataclass(frozen=True)
class HandKeypoint:
    """A partner's hand, as the skeleton gives it.

    Attributes:
        agent: the agent's name (``"partner"``).
        hand: ``"right_hand"`` or ``"left_hand"``.
        p_root: (3,) the hand's centre [m], root frame.
        elbow_root: (3,) the elbow on the same side [m], or None: the forearm between them
            is then known to be the partner's, not the object.
        radius: the hand's radius [m] (the PPS hand sphere of §3.2.2).
    """

    agent: str
    hand: str
    p_root: np.ndarray
    elbow_root: np.ndarray | None = None
    radius: float = 0.035

    def __post_init__(self) -> None:
        if not self.agent or not self.hand:
            raise ConfigurationError(
                f"a hand keypoint needs an agent and a hand name, got {self.agent!r}, "
                f"{self.hand!r}")
        object.__setattr__(self, "p_root", _vec3(self.p_root, f"{self.hand} p_root"))
        if self.elbow_root is not None:
            object.__setattr__(self, "elbow_root", _vec3(self.elbow_root, "elbow_root"))
        object.__setattr__(self, "radius", _positive(self.radius, "hand radius"))

    @property
    def holder(self) -> str:
        """``agent/hand``, what :attr:`ObjectObservation.in_hand_of` says."""
        return f"{self.agent}/{self.hand}"

    def body(self, forearm_radius: float) -> tuple[Capsule, ...]:
        """The partner's own hand and forearm as volumes."""
        hand = Capsule.sphere(self.p_root, self.radius)
        if self.elbow_root is None:
            return (hand,)
        return hand, Capsule(self.elbow_root, self.p_root, forearm_radius)


@dataclass(frozen=True)
class TableRegion:
    """A table top: name, centre (x, y) and half extents (x, y) [m], height ``top_z`` [m]
    (root frame)."""

    name: str
    center: tuple[float, float]
    half: tuple[float, float]
    top_z: float

    def __post_init__(self) -> None:
        c = np.asarray(self.center, float)
        h = np.asarray(self.half, float)
        if c.shape != (2,) or h.shape != (2,) or not (
                np.isfinite(c).all() and np.isfinite(h).all() and (h > 0).all()
                and math.isfinite(self.top_z)):
            raise ConfigurationError(
                f"table {self.name!r}: center and half must be finite (x, y) [m] with "
                f"half > 0, top_z finite; got {self.center}, {self.half}, {self.top_z}")
        object.__setattr__(self, "center", (float(c[0]), float(c[1])))
        object.__setattr__(self, "half", (float(h[0]), float(h[1])))
        object.__setattr__(self, "top_z", float(self.top_z))

    def contains_xy(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(N,) whether (N, 2+) points lie over the top, ``margin`` [m] inside its edges
        (a negative margin reaches beyond them)."""
        return ((np.abs(points[:, 0] - self.center[0]) <= self.half[0] - margin)
                & (np.abs(points[:, 1] - self.center[1]) <= self.half[1] - margin))


@dataclass(frozen=True)
class Plane:
    """A plane ``n · p = offset`` with unit normal ``n`` pointing up (n_z > 0), root frame.

    Attributes:
        normal: (3,) unit normal.
        offset: [m].
        inliers: how many points lay within the RANSAC threshold of it.
        rms_m: RMS distance of the inliers to it [m].
    """

    normal: np.ndarray
    offset: float
    inliers: int
    rms_m: float

    def height(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed height of (N, 3) points above the plane [m]."""
        h: np.ndarray = points @ self.normal - self.offset
        return h

    @property
    def tilt_rad(self) -> float:
        """Angle between the normal and the vertical [rad]."""
        return float(np.arccos(np.clip(self.normal[2], -1.0, 1.0)))


def fit_plane_ransac(points: npt.ArrayLike, threshold_m: float = 0.006,
                     iterations: int = 80, max_tilt_rad: float = 0.26,
                     rng: np.random.Generator | None = None,
                     max_samples: int = 1500) -> Plane | None:
    """The plane most points lie on (RANSAC, then a least-squares refit on its inliers).

    Args:
        points: (N, 3) points [m]; NaN rows are ignored.
        threshold_m: inlier distance [m].
        iterations: RANSAC hypotheses.
        max_tilt_rad: hypotheses whose normal is further than this from the vertical are
            rejected (tables are level; the floor of a camera's view must not win by a
            wall); ``math.pi`` accepts any plane.
        rng: randomness (seeded for reproducible fits); default ``default_rng(0)``.
        max_samples: at most this many points (a random subset) score the hypotheses.

    Returns:
        The plane, or None when fewer than 3 points or no level hypothesis exist.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ConfigurationError(f"fit_plane_ransac needs (N, 3) points, got {p.shape}")
    _positive(threshold_m, "threshold_m")
    if iterations < 1:
        raise ConfigurationError(f"iterations must be >= 1, got {iterations}")
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < 3:
        return None
    rng = np.random.default_rng(0) if rng is None else rng
    sample = p if len(p) <= max_samples else p[rng.choice(len(p), max_samples, replace=False)]
    triples = sample[rng.integers(0, len(sample), size=(iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-9
    if not good.any():
        return None
    normals = normals[good] / norms[good, None]
    normals *= np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
    level = normals[:, 2] >= math.cos(max_tilt_rad)
    if not level.any():
        return None
    normals = normals[level]
    offsets = np.einsum("ij,ij->i", normals, triples[good][level][:, 0])
    scores = (np.abs(sample @ normals.T - offsets) < threshold_m).sum(axis=0)
    best = int(np.argmax(scores))
    n, d = normals[best], offsets[best]
    for _ in range(2):  # refit on the inliers of all points, then once more
        inliers = p[np.abs(p @ n - d) < threshold_m]
        if len(inliers) < 3:
            break
        centre = inliers.mean(axis=0)
        _, _, vt = np.linalg.svd(inliers - centre, full_matrices=False)
        n_new = vt[2] * (1.0 if vt[2, 2] >= 0 else -1.0)
        if n_new[2] < math.cos(max_tilt_rad):
            break
        n, d = n_new, float(n_new @ centre)
    residual = p @ n - d
    inl = np.abs(residual) < threshold_m
    rms = float(np.sqrt(np.mean(residual[inl] ** 2))) if inl.any() else float("nan")
    return Plane(readonly(n), float(d), int(inl.sum()), rms)


# ---------------------------------------------------------------------------- surfaces
def _lab_ab(image: np.ndarray) -> np.ndarray:
    """(H, W, 2) float32 CIE a*, b* of an RGB uint8 image (OpenCV 8-bit Lab, centred)."""
    lab = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2LAB)
    ab: np.ndarray = lab[..., 1:].astype(np.float32) - 128.0
    return ab


def surfaces(mask: np.ndarray, depth_m: np.ndarray, ab: np.ndarray,
             depth_jump_m: float = 0.015, depth_jump_rel: float = 0.03,
             colour_edge: float = 30.0, hue_edge_deg: float = 20.0
             ) -> tuple[int, np.ndarray]:
    """Connected surfaces of the pixels in ``mask``.

    A pixel is cut from the mask where its right or lower neighbour is across a depth
    jump (more than ``max(depth_jump_m, depth_jump_rel · z)`` [m]) or a colour edge: both
    pixels chromatic and their a*b* hue angles more than ``hue_edge_deg`` apart (the hue
    angle stays put as shading darkens a surface, its chroma does not) or their a*b*
    distance above ``colour_edge`` (a saturated colour beside a pale one of a near hue).

    Args:
        mask: (H, W) bool, the candidate pixels.
        depth_m: (H, W) depth [m] (NaN where unknown, never in ``mask``).
        ab: (H, W, 2) a*b* chroma of the pixels.

    Returns:
        The number of labels (label 0 is "none") and the (H, W) int32 label image.
    """
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    labels = np.zeros(mask.shape, dtype=np.int32)
    if not len(rows):
        return 1, labels
    crop = slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)
    n, labels[crop] = _surfaces(mask[crop], depth_m[crop], ab[crop], depth_jump_m,
                                depth_jump_rel, colour_edge, hue_edge_deg)
    return n, labels


def _surfaces(mask: np.ndarray, depth_m: np.ndarray, ab: np.ndarray, depth_jump_m: float,
              depth_jump_rel: float, colour_edge: float, hue_edge_deg: float
              ) -> tuple[int, np.ndarray]:
    keep = mask.copy()
    z = np.where(mask, depth_m, np.nan)
    chroma = np.hypot(ab[..., 0], ab[..., 1])
    chromatic = chroma >= _EDGE_CHROMA_MIN
    hue = np.degrees(np.arctan2(ab[..., 1], ab[..., 0]))
    with np.errstate(invalid="ignore"):
        for axis in (0, 1):
            z0 = z[:-1, :] if axis == 0 else z[:, :-1]
            z1 = z[1:, :] if axis == 0 else z[:, 1:]
            jump = np.abs(z1 - z0) > np.maximum(depth_jump_m, depth_jump_rel * z0)
            a0 = ab[:-1, :] if axis == 0 else ab[:, :-1]
            a1 = ab[1:, :] if axis == 0 else ab[:, 1:]
            c0 = chromatic[:-1, :] if axis == 0 else chromatic[:, :-1]
            c1 = chromatic[1:, :] if axis == 0 else chromatic[:, 1:]
            h0 = hue[:-1, :] if axis == 0 else hue[:, :-1]
            h1 = hue[1:, :] if axis == 0 else hue[:, 1:]
            turn = np.abs((h1 - h0 + 180.0) % 360.0 - 180.0) > hue_edge_deg
            edge = c0 & c1 & (turn | (np.linalg.norm(a1 - a0, axis=-1) > colour_edge))
            cut = jump | edge
            if axis == 0:
                keep[:-1, :] &= ~cut
            else:
                keep[:, :-1] &= ~cut
    n, labels = cv2.connectedComponents(keep.astype(np.uint8), connectivity=4)
    return int(n), labels


def _median_hue(ab: np.ndarray) -> float | None:
    """Circular mean a*b* hue angle [deg] of (N, 2) values' chromatic ones; None if none."""
    chroma = np.hypot(ab[:, 0], ab[:, 1])
    c = ab[chroma >= _CHROMA_MIN]
    if len(c) < max(5, 0.2 * len(ab)):
        return None
    unit = c / np.hypot(c[:, 0], c[:, 1])[:, None]
    m = unit.mean(axis=0)
    return float(np.degrees(np.arctan2(m[1], m[0])))


def merge_adjacent(parts: Sequence[np.ndarray], hues: Sequence[float | None],
                   gap_m: float = 0.012, hue_tol_deg: float = 25.0,
                   stride: int = 2) -> list[list[int]]:
    """Groups of surfaces that are one object: those that come within ``gap_m`` [m] of
    each other in 3D and have the same hue (within ``hue_tol_deg``; achromatic with
    achromatic), transitively; e.g. a bottle's neck and body, cut apart by the depth jump
    at the shoulder, or a duck's head and body.

    Args:
        parts: the surfaces' (N_i, 3) points [m].
        hues: each surface's hue [deg] (:func:`_median_hue`), None if achromatic.
        stride: test every ``stride``-th point only (faster; the gap is far larger than the
            spacing of neighbouring pixels' points).

    Returns:
        Lists of indices into ``parts``, each group once, in order of its first member.
    """
    from scipy.spatial import cKDTree

    n = len(parts)
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    lo = [p.min(axis=0) - gap_m for p in parts]
    hi = [p.max(axis=0) + gap_m for p in parts]
    trees: dict[int, cKDTree] = {}
    for i in range(n):
        for j in range(i + 1, n):
            if (lo[i] > hi[j]).any() or (lo[j] > hi[i]).any():
                continue
            hi_, hj = hues[i], hues[j]
            if (hi_ is None) != (hj is None):
                continue
            if hi_ is not None and hj is not None and abs(
                    (hi_ - hj + 180.0) % 360.0 - 180.0) > hue_tol_deg:
                continue
            if find(i) == find(j):
                continue
            if i not in trees:
                trees[i] = cKDTree(parts[i][::stride])
            d, _ = trees[i].query(parts[j][::stride], k=1, distance_upper_bound=gap_m)
            if np.isfinite(d).any():
                parent[find(j)] = find(i)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def _hue_histogram(ab: np.ndarray) -> tuple[np.ndarray, float]:
    """Hue histogram of (N, 2) a*b* values and the share of achromatic ones."""
    chroma = np.hypot(ab[:, 0], ab[:, 1])
    chromatic = chroma >= _CHROMA_MIN
    hist = np.zeros(HUE_BINS)
    if chromatic.any():
        hue = np.degrees(np.arctan2(ab[chromatic, 1], ab[chromatic, 0])) % 360.0
        hist = np.bincount((hue // (360.0 / HUE_BINS)).astype(int) % HUE_BINS,
                           minlength=HUE_BINS).astype(float)
        hist /= hist.sum()
    return hist, float(1.0 - chromatic.mean()) if len(ab) else 1.0


def _describe(points: np.ndarray, rgb: np.ndarray, ab: np.ndarray, uv: np.ndarray,
              camera_root: np.ndarray, bottom_z: float | None, camera: str, time: float,
              in_hand_of: str | None, table: str | None) -> ObjectObservation:
    """An observation from an object's points (N, 3), colours (N, 3) uint8, a*b* (N, 2)
    and pixels (N, 2); ``bottom_z`` the height of the surface it rests on, if known."""
    centroid = points.mean(axis=0)
    d = centroid[:2] - camera_root[:2]
    norm = float(np.linalg.norm(d))
    d = d / norm if norm > 1e-6 else np.array([1.0, 0.0])
    e = np.array([-d[1], d[0]])
    along = points[:, :2] @ d
    across = points[:, :2] @ e
    a_lo, a_hi = np.percentile(along, [2.0, 98.0])
    c_lo, c_hi = np.percentile(across, [2.0, 98.0])
    width = float(c_hi - c_lo)
    depth = float(a_hi - a_lo)
    centre_along = a_lo + max(width, depth) / 2.0
    centre_across = (c_lo + c_hi) / 2.0
    z_lo, z_hi = np.percentile(points[:, 2], [1.0, 99.0])
    if bottom_z is not None:
        z_lo = min(float(z_lo), bottom_z)
    xy = centre_along * d + centre_across * e
    position = np.array([xy[0], xy[1], (z_lo + z_hi) / 2.0])
    hist, achromatic = _hue_histogram(ab)
    colour = np.median(rgb, axis=0) / 255.0
    box = (int(uv[:, 0].min()), int(uv[:, 1].min()), int(uv[:, 0].max()) + 1,
           int(uv[:, 1].max()) + 1)
    return ObjectObservation(position, np.array([depth, width, float(z_hi - z_lo)]), colour,
                             hist, achromatic, points, box, camera, time,
                             in_hand_of=in_hand_of, table=table)


def _members(labels: np.ndarray, n: int, min_pixels: int) -> list[np.ndarray]:
    """The flat pixel indices of each label 1..n-1 with at least ``min_pixels`` pixels."""
    flat = labels.reshape(-1)
    order = np.argsort(flat, kind="stable")
    counts = np.bincount(flat, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)])
    return [order[starts[k]:starts[k + 1]] for k in range(1, n) if counts[k] >= min_pixels]


_FRAGMENT_PIXELS = 8
"""Surfaces smaller than this are noise; larger ones may join a neighbour (a duck's head)."""

_SUPPORT_POINTS = 3
"""Points near the plane under a surface's footprint that make it stand on the table."""

_HUE_TOL_DEG = 25.0
"""Surfaces whose hues are this close [deg] may be one object."""


def _check_frame(depth: DepthMap, image: np.ndarray) -> np.ndarray:
    if not isinstance(depth, DepthMap):
        raise ConfigurationError(f"depth must be a DepthMap, got {type(depth).__name__}")
    img = np.asarray(image)
    if img.shape != (*depth.shape, 3) or img.dtype != np.uint8:
        raise ConfigurationError(
            f"image must be {(*depth.shape, 3)} uint8 like the depth map of "
            f"{depth.camera!r}, got {img.shape} {img.dtype}")
    return img


def _check_volumes(exclude: Sequence[Volume]) -> tuple[Volume, ...]:
    volumes = tuple(exclude)
    for v in volumes:
        if not isinstance(v, Capsule | Box):
            raise ConfigurationError(
                f"exclusion volumes must be Capsule or Box, got {type(v).__name__}")
    return volumes


# ---------------------------------------------------------------------------- in hand
@dataclass(frozen=True)
class InHandConfig:
    """Settings of :class:`InHandExtractor` (lengths [m]).

    Attributes:
        box_half_m: half size of the image box around the hand, in metres at the hand's
            depth (§4.2.2: the box shrinks as the hand moves away).
        reach_m: object points lie within this of the hand's centre.
        depth_before_m, depth_behind_m: and within this much nearer / further than the
            hand along the optical axis (the partner's body is further).
        touch_m: a surface belongs to the held object if it comes this close to the
            hand's surface.
        forearm_radius_m: radius of the partner's forearm volume.
        body_share: a surface with more than this share of its points inside the hand or
            forearm volumes (with ``body_margin_m``) is the partner's own skin.
        body_margin_m: margin of the hand and forearm volumes.
        min_pixels: fewest pixels of an object (at full resolution).
        min_size_m: an object spans at least this much.
        edge_m: a surface reaching within this of ``reach_m`` from the hand runs on
            beyond it: it is what the hand rests on (a thigh, the table), not held.
        stride: every ``stride``-th pixel of every ``stride``-th row of the box is used.
    """

    box_half_m: float = 0.20
    reach_m: float = 0.24
    depth_before_m: float = 0.20
    depth_behind_m: float = 0.12
    touch_m: float = 0.05
    forearm_radius_m: float = 0.04
    body_share: float = 0.5
    body_margin_m: float = 0.012
    min_pixels: int = 30
    min_size_m: float = 0.025
    edge_m: float = 0.02
    stride: int = 2

    def __post_init__(self) -> None:
        if self.stride < 1:
            raise ConfigurationError(f"stride must be >= 1, got {self.stride}")
        for name in ("box_half_m", "reach_m", "edge_m", "depth_before_m", "depth_behind_m",
                     "touch_m", "forearm_radius_m", "min_size_m"):
            _positive(getattr(self, name), name)
        _positive(self.body_margin_m, "body_margin_m", zero_ok=True)
        if not 0 < self.body_share <= 1:
            raise ConfigurationError(f"body_share must be in (0, 1], got {self.body_share}")
        if self.min_pixels < 1:
            raise ConfigurationError(f"min_pixels must be >= 1, got {self.min_pixels}")


class InHandExtractor:
    """The object in each partner hand (or none), from one camera's depth and image."""

    def __init__(self, config: InHandConfig | None = None) -> None:
        self.config = config or InHandConfig()

    def box(self, depth: DepthMap, hand: HandKeypoint) -> tuple[int, int, int, int] | None:
        """The image box (u0, v0, u1, v1) [px] searched around a hand, clipped to the
        image; None when the hand is behind the camera or out of the image (a hand out of
        view shows nothing it holds; its box would see only what is beside it, a thigh)."""
        T = depth.T_root_camera
        p_c = T[:3, :3].T @ (hand.p_root - T[:3, 3])
        if p_c[2] <= 0.05:
            return None
        K = depth.K
        u, v = K[0, 0] * p_c[0] / p_c[2] + K[0, 2], K[1, 1] * p_c[1] / p_c[2] + K[1, 2]
        half = K[0, 0] * self.config.box_half_m / p_c[2]
        h, w = depth.shape
        if not (0.0 <= u < w and 0.0 <= v < h):
            return None
        u0, u1 = max(int(u - half), 0), min(int(u + half) + 1, w)
        v0, v1 = max(int(v - half), 0), min(int(v + half) + 1, h)
        if u0 >= u1 or v0 >= v1:
            return None
        return u0, v0, u1, v1

    def process(self, depth: DepthMap, image: np.ndarray, hands: Sequence[HandKeypoint],
                exclude: Sequence[Volume] = ()) -> tuple[ObjectObservation, ...]:
        """The objects held in ``hands`` (at most one per hand).

        Args:
            depth: the camera's depth map (any :class:`DepthMap` source).
            image: (H, W, 3) uint8 RGB image of the same camera and instant.
            hands: the partners' hands (from the skeleton), root frame.
            exclude: volumes to keep out besides the hands and forearms (the robot's own
                hands near a handover, other body parts).

        Returns:
            One observation per hand holding something seen; an empty hand, a hand out
            of view or without valid depth around it gives nothing.
        """
        img = _check_frame(depth, image)
        volumes = _check_volumes(exclude)
        out = []
        ab_full: np.ndarray | None = None
        for hand in hands:
            if not isinstance(hand, HandKeypoint):
                raise ConfigurationError(
                    f"hands must be HandKeypoint values, got {type(hand).__name__}")
            box = self.box(depth, hand)
            if box is None:
                continue
            if ab_full is None:
                ab_full = _lab_ab(img)
            obs = self._one(depth, img, ab_full, hand, box, volumes)
            if obs is not None:
                out.append(obs)
        return tuple(out)

    def _one(self, depth: DepthMap, img: np.ndarray, ab_full: np.ndarray, hand: HandKeypoint,
             box: tuple[int, int, int, int], volumes: tuple[Volume, ...]
             ) -> ObjectObservation | None:
        cfg = self.config
        u0, v0, u1, v1 = box
        st = cfg.stride
        window = slice(v0, v1, st), slice(u0, u1, st)
        z = depth.depth_m[window]
        pts = depth.points_root[window]
        valid = depth.valid[window]
        min_px = max(1, cfg.min_pixels // (st * st))
        T = depth.T_root_camera
        z_hand = float((T[:3, :3].T @ (hand.p_root - T[:3, 3]))[2])
        with np.errstate(invalid="ignore"):
            mask = valid & (z > z_hand - cfg.depth_before_m) & (z < z_hand + cfg.depth_behind_m)
            mask &= np.linalg.norm(pts - hand.p_root.astype(np.float32), axis=-1) < cfg.reach_m
        if mask.sum() < min_px:
            return None
        if volumes:
            idx = np.flatnonzero(mask)
            flat = pts.reshape(-1, 3)[idx].astype(float)
            mask.reshape(-1)[idx[~_outside(flat, volumes, 0.0)]] = False
        ab = ab_full[window]
        n, labels = surfaces(mask, z, ab)
        if n <= 1:
            return None
        body = hand.body(cfg.forearm_radius_m)
        flat_pts = pts.reshape(-1, 3)
        flat_ab = ab.reshape(-1, 2)
        parts, hues = [], []
        for members in _members(labels, n, _FRAGMENT_PIXELS):
            p = flat_pts[members].astype(float)
            if (~_outside(p, body, cfg.body_margin_m)).mean() > cfg.body_share:
                continue  # the partner's own hand or forearm
            parts.append(members)
            hues.append(_median_hue(flat_ab[members]))
        if not parts:
            return None
        clouds = [flat_pts[m].astype(float) for m in parts]
        best: np.ndarray | None = None
        best_centre = np.inf
        for group in merge_adjacent(clouds, hues):
            dist = [np.linalg.norm(clouds[i] - hand.p_root, axis=1) for i in group]
            near = min(float(np.min(d)) for d in dist)
            if near > hand.radius + cfg.touch_m:
                continue  # does not touch the hand: something behind or beside it
            # the centre nearest the hand: what rests in the palm, not the corner of a
            # table object below a low hand
            centre = float(np.linalg.norm(
                np.concatenate([clouds[i] for i in group]).mean(axis=0) - hand.p_root))
            far = max(float(np.max(np.linalg.norm(clouds[i] - hand.p_root, axis=1)))
                      for i in group)
            if far > cfg.reach_m - cfg.edge_m:
                continue  # runs out of the searched region: what the hand rests on (a lap)
            members = np.concatenate([parts[i] for i in group])
            if len(members) >= min_px and centre < best_centre:
                best, best_centre = members, centre
        if best is None or len(best) < min_px:
            return None
        members = best
        p = flat_pts[members].astype(float)
        span = p.max(axis=0) - p.min(axis=0)
        if span.max() < cfg.min_size_m:
            return None
        w = z.shape[1]
        uv = np.stack([members % w * st + u0, members // w * st + v0], axis=1)
        rgb = img[window].reshape(-1, 3)[members]
        return _describe(p, rgb, ab.reshape(-1, 2)[members], uv, T[:3, 3], None,
                         depth.camera, depth.time, hand.holder, None)


# ---------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class TableConfig:
    """Settings of :class:`TableObjectExtractor` (lengths [m]).

    Attributes:
        band_m: plane candidates lie within this of a table's nominal height.
        plane_threshold_m: RANSAC inlier distance.
        plane_iterations: RANSAC hypotheses.
        max_plane_offset_m: a fitted plane further than this from the table's nominal
            height (at its centre) is refused: the table is not in view.
        min_plane_points: fewest inliers of a table plane.
        min_height_m, max_height_m: object points lie this high above the plane.
        rest_m: an object's lowest points lie within this of the plane (it rests on it;
            a held object or an arm above the table does not).
        edge_margin_m: object points lie over the table, at most this beyond its edges.
        min_pixels: fewest pixels of an object (at full resolution).
        min_size_m: an object spans at least this much (a fragment smaller is dropped).
        stride: every ``stride``-th pixel of every ``stride``-th row is used (2: a
            quarter of the work; a 5 cm object at 1 m still spans 6 pixels).
        seed: seed of the RANSAC sampling (same frame, same plane).
        look_below_px: how many valid strided pixels under a surface (within three
            times as many rows) are searched for what hides its bottom.
        occluder_m: a pixel under a surface nearer than it by more than this hides its
            bottom (the robot's arm, an object in front).
        hidden_share: a surface whose bottom is hidden (by the image's edge or by
            something in front) under at least this share of its columns is taken to
            rest on the table.
        stack_gap_m: surfaces of one hue whose footprints on the floor plan come within
            this of each other are one object if one of them rests (a duck's head above
            its body).
        occluded_gap_m, occluded_share: two resting objects of one hue whose footprints
            come within ``occluded_gap_m`` are one, cut by something in front, when at
            least ``occluded_share`` of the other pixels of the image box spanning both
            are nearer than either by ``occluder_m`` or without depth (a bottle behind
            the robot's arm).
        min_area_share: an object shows at least this share of the pixels a
            ``min_size_m`` square would cover at its depth (fewer is a sliver of depth
            noise; the bar falls with distance as an object's image shrinks); four
            fifths of it do for a coloured one that something in front may hide (at least
            ``occluded_share`` of the pixels around it are nearer by ``occluder_m`` or
            without depth: a ladybug's red back above the robot's forearm).
    """

    band_m: float = 0.05
    plane_threshold_m: float = 0.006
    plane_iterations: int = 60
    max_plane_offset_m: float = 0.04
    min_plane_points: int = 300
    min_height_m: float = 0.007
    max_height_m: float = 0.35
    rest_m: float = 0.025
    edge_margin_m: float = 0.02
    min_pixels: int = 30
    min_size_m: float = 0.025
    stride: int = 2
    seed: int = 0
    look_below_px: int = 4
    occluder_m: float = 0.02
    hidden_share: float = 0.5
    stack_gap_m: float = 0.015
    occluded_gap_m: float = 0.06
    occluded_share: float = 0.2
    min_area_share: float = 0.5

    def __post_init__(self) -> None:
        for name in ("band_m", "plane_threshold_m", "max_plane_offset_m", "min_height_m",
                     "max_height_m", "rest_m", "min_size_m"):
            _positive(getattr(self, name), name)
        _positive(self.edge_margin_m, "edge_margin_m", zero_ok=True)
        for name in ("plane_iterations", "min_plane_points", "min_pixels", "stride"):
            if getattr(self, name) < 1:
                raise ConfigurationError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.max_height_m <= self.min_height_m:
            raise ConfigurationError("max_height_m must be above min_height_m")


@dataclass(frozen=True)
class TableScene:
    """What :meth:`TableObjectExtractor.process` found in one frame.

    Attributes:
        planes: table name -> its fitted :class:`Plane` (tables in view only).
        objects: the objects resting on them (unlabelled).
    """

    planes: dict[str, Plane]
    objects: tuple[ObjectObservation, ...]


class TableObjectExtractor:
    """Table planes and the objects resting on them, from one camera's depth and image."""

    def __init__(self, tables: Sequence[TableRegion], config: TableConfig | None = None
                 ) -> None:
        self.tables = tuple(tables)
        if not self.tables or not all(isinstance(t, TableRegion) for t in self.tables):
            raise ConfigurationError("TableObjectExtractor needs at least one TableRegion")
        names = [t.name for t in self.tables]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"table names must be unique, got {names}")
        self.config = config or TableConfig()

    def process(self, depth: DepthMap, image: np.ndarray, exclude: Sequence[Volume] = ()
                ) -> TableScene:
        """Fit each table in view and extract the objects resting on it.

        Args:
            depth: the camera's depth map.
            image: (H, W, 3) uint8 RGB image of the same camera and instant.
            exclude: volumes to keep out (the robot's hands, the partner's body parts, a
                fixture such as the basket).
        """
        cfg = self.config
        img = _check_frame(depth, image)
        volumes = _check_volumes(exclude)
        st = cfg.stride
        valid = depth.valid[::st, ::st]
        z_img = depth.depth_m[::st, ::st]
        img = img[::st, ::st]
        flat_valid = np.flatnonzero(valid.reshape(-1))
        pts = depth.points_root[::st, ::st].reshape(-1, 3)[flat_valid]
        min_plane, min_px = (max(1, v // (st * st)) for v in (cfg.min_plane_points,
                                                                 cfg.min_pixels))
        planes: dict[str, Plane] = {}
        candidates = np.zeros(len(pts), dtype=bool)
        height = np.full(len(pts), np.nan)
        owner = np.full(len(pts), -1)
        rng = np.random.default_rng(cfg.seed)
        for k, table in enumerate(self.tables):
            over = table.contains_xy(pts, -cfg.edge_margin_m)
            near = over & (np.abs(pts[:, 2] - table.top_z) < cfg.band_m)
            if near.sum() < min_plane:
                continue
            plane = fit_plane_ransac(pts[near], cfg.plane_threshold_m, cfg.plane_iterations,
                                     rng=rng)
            if plane is None or plane.inliers < min_plane:
                continue
            centre = np.array([*table.center, table.top_z])
            if abs(float(plane.height(centre[None])[0])) > cfg.max_plane_offset_m:
                continue
            planes[table.name] = plane
            h = plane.height(pts[over])
            above = (h > cfg.min_height_m) & (h < cfg.max_height_m)
            idx = np.flatnonzero(over)[above]
            candidates[idx] = True
            height[idx] = h[above]
            owner[idx] = k
        if volumes and candidates.any():
            idx = np.flatnonzero(candidates)
            candidates[idx[~_outside(pts[idx], volumes, 0.0)]] = False
        if not candidates.any():
            return TableScene(planes, ())
        h_img, w_img = valid.shape
        mask = np.zeros(h_img * w_img, dtype=bool)
        mask[flat_valid[candidates]] = True
        mask = mask.reshape(h_img, w_img)
        ab = _lab_ab(img)
        n, labels = surfaces(mask, z_img, ab)
        # per pixel: its index among the valid points, to reach heights and owners
        index = np.full(h_img * w_img, -1)
        index[flat_valid] = np.arange(len(flat_valid))
        flat_rgb = img.reshape(-1, 3)
        flat_ab = ab.reshape(-1, 2)
        camera_root = depth.T_root_camera[:3, 3]
        parts = _members(labels, n, _FRAGMENT_PIXELS)
        # the candidate points near the plane: what an object's legs stand on it with
        support = pts[candidates & (height < cfg.rest_m)]
        clouds = [pts[index[m]] for m in parts]
        hues = [_median_hue(flat_ab[m]) for m in parts]
        objects = []
        groups = [np.concatenate([parts[g] for g in group])
                  for group in merge_adjacent(clouds, hues)]
        rests = [self._rests(m, height[index[m]], pts[index[m]], z_img, support, w_img)
                 for m in groups]
        # groups of one hue one above the other are one object: a duck's head over its
        # body, a bottle's top and foot on either side of the robot's arm
        footprints = [pts[index[m]] * np.array([1.0, 1.0, 0.0]) for m in groups]
        stacks = merge_adjacent(footprints, [_median_hue(flat_ab[m]) for m in groups],
                                gap_m=cfg.stack_gap_m)
        resting = [np.concatenate([groups[g] for g in stack]) for stack in stacks
                   if any(rests[g] for g in stack)]  # the others: an arm, a held object
        for members in self._join_occluded(resting, pts, index, z_img, flat_ab, w_img):
            if len(members) < min_px:
                continue
            i = index[members]
            p = pts[i]
            bar = self._min_pixels_at(depth.K, z_img.reshape(-1)[members])
            if len(members) < bar and (
                    len(members) < 0.8 * bar or _median_hue(flat_ab[members]) is None
                    or not self._partly_hidden(members, z_img)):
                continue  # a sliver: too few pixels for something of min_size_m there
            span = p.max(axis=0) - p.min(axis=0)
            if span.max() < cfg.min_size_m:
                continue
            table = self.tables[int(np.bincount(owner[i]).argmax())]
            plane = planes[table.name]
            # the plane's height under the object's centre
            c = p.mean(axis=0)
            bottom = (plane.offset - plane.normal[0] * c[0] - plane.normal[1] * c[1]) / (
                plane.normal[2])
            uv = np.stack([members % w_img, members // w_img], axis=1) * st
            objects.append(_describe(p, flat_rgb[members], flat_ab[members], uv, camera_root,
                                     float(bottom), depth.camera, depth.time, None,
                                     table.name))
        return TableScene(planes, tuple(objects))

    def _min_pixels_at(self, K: np.ndarray, z: np.ndarray) -> float:
        """Fewest strided pixels of an object at depths ``z`` [m]: ``min_area_share`` of
        the image area of a ``min_size_m`` square at their median depth."""
        cfg = self.config
        side = float(K[0, 0]) * cfg.min_size_m / max(float(np.median(z)), 1e-3) / cfg.stride
        return cfg.min_area_share * side * side

    def _partly_hidden(self, members: np.ndarray, z_img: np.ndarray) -> bool:
        """Whether at least ``occluded_share`` of the pixels bordering a surface group
        (flat indices ``members`` of the strided image ``z_img`` [m]) are nearer than
        it by ``occluder_m`` or without depth: something in front may hide part of it."""
        own = np.zeros(z_img.shape, np.uint8)
        own.reshape(-1)[members] = 1
        ring = cv2.dilate(own, np.ones((3, 3), np.uint8)).astype(bool) & ~own.astype(bool)
        z_ring = z_img[ring]
        nearest = float(np.min(z_img.reshape(-1)[members]))
        with np.errstate(invalid="ignore"):
            near = ~np.isfinite(z_ring) | (z_ring < nearest - self.config.occluder_m)
        return bool(len(z_ring)) and float(np.mean(near)) >= self.config.occluded_share

    def _join_occluded(self, objects: list[np.ndarray], pts: np.ndarray, index: np.ndarray,
                       z_img: np.ndarray, flat_ab: np.ndarray, w_img: int
                       ) -> list[np.ndarray]:
        """Objects of one hue on either side of something nearer (the robot's forearm
        across a bottle) joined into one: their footprints come within
        ``occluded_gap_m`` and at least ``occluded_share`` of the other pixels of the
        image box spanning both are nearer than either by ``occluder_m`` or without
        depth (too near or too dark for the sensor: the robot's forearm). A grey piece
        may join a coloured one (a ladybug's black head below the arm, its red back
        above it); two grey pieces are not joined."""
        from scipy.spatial import cKDTree

        cfg = self.config
        n = len(objects)
        if n < 2:
            return objects
        hues = [_median_hue(flat_ab[m]) for m in objects]
        xy = [pts[index[m], :2] for m in objects]
        z = [z_img.reshape(-1)[m] for m in objects]
        parent = list(range(n))

        def find(i: int) -> int:
            while parent[i] != i:
                i = parent[i]
            return i

        for a in range(n):
            for b in range(a + 1, n):
                ha, hb = hues[a], hues[b]
                if ha is None and hb is None:
                    continue  # two grey pieces: nothing says they are one thing
                if ha is not None and hb is not None and abs(
                        (ha - hb + 180.0) % 360.0 - 180.0) > _HUE_TOL_DEG:
                    continue
                d, _ = cKDTree(xy[a]).query(xy[b], k=1)
                if float(d.min()) > cfg.occluded_gap_m:
                    continue
                both = np.concatenate([objects[a], objects[b]])
                u, v = both % w_img, both // w_img
                box = (slice(int(v.min()), int(v.max()) + 1),
                       slice(int(u.min()), int(u.max()) + 1))
                own = np.zeros(z_img.shape, bool)
                own.reshape(-1)[both] = True
                others = z_img[box][~own[box]]
                nearest = min(float(np.min(z[a])), float(np.min(z[b])))
                with np.errstate(invalid="ignore"):  # no depth: too near, too dark
                    hides = ~np.isfinite(others) | (others < nearest - cfg.occluder_m)
                if len(others) and float(np.mean(hides)) >= cfg.occluded_share:
                    parent[find(b)] = find(a)
        joined: dict[int, list[np.ndarray]] = {}
        for i in range(n):
            joined.setdefault(find(i), []).append(objects[i])
        return [np.concatenate(v) for v in joined.values()]

    def _rests(self, members: np.ndarray, height: np.ndarray, points: np.ndarray,
               z_img: np.ndarray, support: np.ndarray, w_img: int) -> bool:
        """Whether a surface group rests on its table.

        It does when its lowest points lie within ``rest_m`` of the plane; when points
        near the plane lie under its footprint (an octopus's body on thin legs); or when
        its bottom is hidden: under at least ``hidden_share`` of its image columns the
        image ends or the first valid pixel below it that lies off its own depth by more
        than ``occluder_m`` is nearer (the robot's arm, another object in front; a row of
        its own rim that the occluder's edge cut from it is looked past), or no pixel
        below has a valid depth for ``3 * look_below_px`` rows (what hides it is too
        near or too dark for the depth sensor: the robot's own forearm). A held object
        over a table shows the table behind it below its silhouette, and is refused.

        Args:
            members: its flat pixel indices in the strided image.
            height: (N,) its points' heights above the plane [m].
            points: (N, 3) its points [m], root frame.
            z_img: (h, w) the strided depth image [m] (NaN where invalid).
            support: (M, 3) candidate points within ``rest_m`` of a plane [m].
            w_img: the strided image's width [px].
        """
        cfg = self.config
        if np.percentile(height, 5.0) <= cfg.rest_m:
            return True
        if len(support):
            lo, hi = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
            under = ((support[:, 0] >= lo[0]) & (support[:, 0] <= hi[0])
                     & (support[:, 1] >= lo[1]) & (support[:, 1] <= hi[1]))
            if int(under.sum()) >= _SUPPORT_POINTS:
                return True
        u, v = members % w_img, members // w_img
        cols = np.unique(u)
        v_low = np.full(len(cols), -1)
        np.maximum.at(v_low, np.searchsorted(cols, u), v)
        z_own = z_img[v_low, cols]
        h_img = z_img.shape[0]
        hidden = 0
        look = cfg.look_below_px
        for c, vl, zo in zip(cols, v_low, z_own, strict=True):
            if vl + 1 >= h_img:
                hidden += 1
                continue
            # the first ``look`` valid pixels below, past invalid ones (a depth camera's
            # dropout along an occluding edge), and of those the first off the surface's
            # own depth (its own rim, cut from it at the occluder's edge, is looked past)
            below = z_img[vl + 1:min(vl + 1 + 3 * look, h_img), c]
            seen = np.flatnonzero(np.isfinite(below))[:look]
            off = seen[np.abs(below[seen] - zo) > cfg.occluder_m]
            if len(off) and below[off[0]] < zo - cfg.occluder_m:
                hidden += 1
            elif not len(off) and vl + 1 + look > h_img:
                hidden += 1
            elif not len(seen) and len(below) == 3 * look:
                hidden += 1  # nothing measurable below: too near for the sensor (an arm)
        return hidden >= cfg.hidden_share * len(cols)
