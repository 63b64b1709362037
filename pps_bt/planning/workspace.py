"""ESTIMATE-WORKSPACE (Algorithm 3, line 1): where the hand and the forearm midpoint can go.

The thesis estimates the reachable space of the hand with an IPOPT inverse kinematics
solver offline (Fig. 5.4). Here the same map comes from forward kinematics, which is
cheaper and has no IK failures to tell apart from unreachable points: joint vectors are
drawn uniformly inside the URDF limits, the hand point and the forearm midpoint are placed
with pinocchio, and every voxel hit is marked reachable, with the best manipulability
:math:`w = \\sqrt{\\det(J J^T)}` (hand position Jacobian) seen in it. The thesis derives the
midpoint's set by shrinking the hand's set by the EE–MP distance; since the same FK pass
places the midpoint too, its set is taken directly from the samples instead (exact where
the thesis approximates). A binary closing fills voxels the sampling missed inside the set.

The map is computed once per (arm, torso, samples, resolution, URDF) and cached as an
``.npz`` under :func:`cache_dir` (``$PPS_BT_CACHE`` or ``~/.cache/pps-bt``).
"""

from __future__ import annotations

import hashlib
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pps_bt.planning.control_points import ControlPoints, control_points
from pps_bt.planning.errors import WorkspaceError
from pps_bt.robot import Side, urdf_text

__all__ = ["Workspace", "cache_dir", "estimate_workspace", "load_workspace"]

FloatArray = npt.NDArray[np.float64]
_FORMAT_VERSION = 1


def cache_dir() -> Path:
    """Directory of pps-bt's on-disk caches: ``$PPS_BT_CACHE`` or ``~/.cache/pps-bt``."""
    env = os.environ.get("PPS_BT_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "pps-bt"


@dataclass(frozen=True)
class Workspace:
    """Voxel maps of the reachable hand and forearm-midpoint positions, root frame.

    Voxel ``(i, j, k)`` covers ``origin + resolution * [i, i+1) x [j, j+1) x [k, k+1)`` [m].

    Attributes:
        side: the arm.
        with_torso: whether the torso joints were moved.
        origin_m: lower corner of voxel (0, 0, 0), shape (3,) [m].
        resolution_m: voxel edge [m].
        hand: reachable voxels of the hand point, bool, shape (nx, ny, nz).
        mp: reachable voxels of the forearm midpoint, bool, same shape.
        manipulability: best hand manipulability seen per voxel (0 where unreachable),
            float, same shape [m^3 for 3 rows of J, i.e. sqrt(det(J J^T)) in m^... per rad].
        samples: joint vectors drawn to build the map.
        build_time_s: wall time of the FK pass [s].
    """

    side: Side
    with_torso: bool
    origin_m: FloatArray
    resolution_m: float
    hand: npt.NDArray[np.bool_]
    mp: npt.NDArray[np.bool_]
    manipulability: npt.NDArray[np.float32]
    samples: int
    build_time_s: float

    def __post_init__(self) -> None:
        if self.hand.shape != self.mp.shape or self.hand.shape != self.manipulability.shape:
            raise WorkspaceError("workspace grids have different shapes; rebuild the cache")
        for arr in (self.origin_m, self.hand, self.mp, self.manipulability):
            arr.flags.writeable = False

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid shape (nx, ny, nz)."""
        s = self.hand.shape
        return (int(s[0]), int(s[1]), int(s[2]))

    @property
    def bounds_m(self) -> tuple[FloatArray, FloatArray]:
        """Lower and upper corners of the grid, each shape (3,) [m], root frame."""
        upper = self.origin_m + self.resolution_m * np.asarray(self.shape, dtype=float)
        return self.origin_m.copy(), upper

    def voxel_of(self, p: FloatArray) -> tuple[int, int, int] | None:
        """Index of the voxel holding ``p`` [m], or ``None`` outside the grid (or NaN)."""
        idx = np.floor((np.asarray(p, dtype=float) - self.origin_m) / self.resolution_m)
        if not np.all(np.isfinite(idx)):
            return None
        i, j, k = (int(v) for v in idx)
        nx, ny, nz = self.shape
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            return (i, j, k)
        return None

    def reachable(self, p: FloatArray, point: str = "hand") -> bool:
        """Whether control point ``point`` ("hand" or "mp") can reach ``p`` [m]."""
        grid = self._grid(point)
        v = self.voxel_of(p)
        return v is not None and bool(grid[v])

    def membership(self, point: str = "hand") -> _Membership:
        """A fast pure-Python membership test ``f(x, y, z) -> bool`` for planner callbacks."""
        return _Membership(self, self._grid(point))

    def voxel_centres(self, point: str = "hand") -> FloatArray:
        """Centres of the reachable voxels, shape (M, 3) [m]."""
        idx = np.argwhere(self._grid(point))
        return np.asarray(self.origin_m + (idx + 0.5) * self.resolution_m)

    def _grid(self, point: str) -> npt.NDArray[np.bool_]:
        if point == "hand":
            return self.hand
        if point == "mp":
            return self.mp
        raise WorkspaceError(
            f"unknown control point {point!r} for the workspace: use 'hand' or 'mp'"
        )

    def save(self, path: Path) -> None:
        """Write the map to ``path`` (``.npz``)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(
            tmp,
            version=_FORMAT_VERSION,
            side=self.side,
            with_torso=self.with_torso,
            origin_m=self.origin_m,
            resolution_m=self.resolution_m,
            hand=self.hand,
            mp=self.mp,
            manipulability=self.manipulability,
            samples=self.samples,
            build_time_s=self.build_time_s,
        )
        os.replace(tmp, path)


class _Membership:
    """Voxel lookup without numpy per call (OMPL calls it thousands of times per plan)."""

    def __init__(self, ws: Workspace, grid: npt.NDArray[np.bool_]) -> None:
        self._x0, self._y0, self._z0 = (float(v) for v in ws.origin_m)
        self._inv = 1.0 / ws.resolution_m
        self._nx, self._ny, self._nz = ws.shape
        self._flat = grid.ravel().tolist()

    def __call__(self, x: float, y: float, z: float) -> bool:
        i = int((x - self._x0) * self._inv)
        j = int((y - self._y0) * self._inv)
        k = int((z - self._z0) * self._inv)
        if x < self._x0 or y < self._y0 or z < self._z0:
            return False
        if i >= self._nx or j >= self._ny or k >= self._nz:
            return False
        return bool(self._flat[(i * self._ny + j) * self._nz + k])


def _cache_path(side: Side, with_torso: bool, samples: int, resolution_m: float, seed: int) -> Path:
    digest = hashlib.sha1(urdf_text(resolve_packages=False).encode()).hexdigest()[:10]
    name = (
        f"workspace_v{_FORMAT_VERSION}_{side}_{'torso' if with_torso else 'arm'}_"
        f"{samples}_{resolution_m * 1000:.0f}mm_s{seed}_{digest}.npz"
    )
    return cache_dir() / name


def load_workspace(path: Path) -> Workspace:
    """Read a map written by :meth:`Workspace.save`.

    Raises:
        WorkspaceError: the file is missing, unreadable or of another format version.
    """
    try:
        with np.load(path, allow_pickle=False) as f:
            if int(f["version"]) != _FORMAT_VERSION:
                raise WorkspaceError(f"{path} has format {int(f['version'])}; delete it to rebuild")
            side = str(f["side"])
            if side not in ("right", "left"):
                raise WorkspaceError(f"{path} names arm {side!r}; delete it to rebuild")
            return Workspace(
                side=side,  # type: ignore[arg-type]
                with_torso=bool(f["with_torso"]),
                origin_m=np.asarray(f["origin_m"], dtype=float),
                resolution_m=float(f["resolution_m"]),
                hand=np.asarray(f["hand"], dtype=bool),
                mp=np.asarray(f["mp"], dtype=bool),
                manipulability=np.asarray(f["manipulability"], dtype=np.float32),
                samples=int(f["samples"]),
                build_time_s=float(f["build_time_s"]),
            )
    except (OSError, KeyError, ValueError) as exc:
        raise WorkspaceError(
            f"cannot read workspace cache {path}: {exc}; delete it to rebuild"
        ) from exc


def estimate_workspace(
    side: Side = "right",
    with_torso: bool = True,
    samples: int = 200_000,
    resolution_m: float = 0.02,
    seed: int = 0,
    use_cache: bool = True,
) -> Workspace:
    """ESTIMATE-WORKSPACE: the reachable sets of hand and forearm midpoint.

    Args:
        side: the arm.
        with_torso: move the 3 torso joints too (the thesis' 10-DoF setting).
        samples: joint vectors drawn uniformly within the URDF limits.
        resolution_m: voxel edge [m], in (0.005, 0.2].
        seed: seed of the joint sampler.
        use_cache: read/write the map under :func:`cache_dir`.

    Returns:
        The workspace map; built once, then read from the cache (about 10 ms).
    """
    if not (0.005 < resolution_m <= 0.2) or not np.isfinite(resolution_m):
        raise WorkspaceError(f"resolution_m={resolution_m} out of (0.005, 0.2]: use e.g. 0.02")
    if samples < 1000:
        raise WorkspaceError(f"samples={samples} too few for a workspace map: use at least 1000")
    path = _cache_path(side, with_torso, samples, resolution_m, seed)
    if use_cache and path.is_file():
        return load_workspace(path)
    ws = _build(control_points(side, with_torso), samples, resolution_m, seed)
    if use_cache:
        try:
            ws.save(path)
        except OSError as exc:  # a read-only home must not stop planning
            warnings.warn(
                f"cannot cache the workspace map at {path} ({exc}); set PPS_BT_CACHE to a "
                "writable directory to avoid rebuilding it",
                stacklevel=2,
            )
    return ws


def _build(cp: ControlPoints, samples: int, resolution_m: float, seed: int) -> Workspace:
    from scipy import ndimage

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    qs = rng.uniform(cp.lower, cp.upper, size=(samples, cp.dof))
    hand = np.empty((samples, 3))
    mp = np.empty((samples, 3))
    manip = np.empty(samples)
    for n, q in enumerate(qs):
        J = cp.hand_jacobian(q)  # also runs the FK read below
        p = cp._read()
        hand[n] = p["hand"]
        mp[n] = p["mp"]
        manip[n] = np.sqrt(max(np.linalg.det(J @ J.T), 0.0))
    lo = np.floor(np.minimum(hand.min(0), mp.min(0)) / resolution_m) * resolution_m - resolution_m
    hi = np.ceil(np.maximum(hand.max(0), mp.max(0)) / resolution_m) * resolution_m + resolution_m
    shape = tuple(int(v) for v in np.round((hi - lo) / resolution_m))
    hand_grid = np.zeros(shape, dtype=bool)
    mp_grid = np.zeros(shape, dtype=bool)
    manip_grid = np.zeros(shape, dtype=np.float32)
    hi_idx = np.floor((hand - lo) / resolution_m).astype(int)
    mi_idx = np.floor((mp - lo) / resolution_m).astype(int)
    hand_grid[tuple(hi_idx.T)] = True
    mp_grid[tuple(mi_idx.T)] = True
    np.maximum.at(manip_grid, tuple(hi_idx.T), manip.astype(np.float32))
    structure = ndimage.generate_binary_structure(3, 1)
    hand_grid = ndimage.binary_closing(hand_grid, structure, iterations=1, border_value=0)
    mp_grid = ndimage.binary_closing(mp_grid, structure, iterations=1, border_value=0)
    return Workspace(
        side=cp.side,
        with_torso=cp.with_torso,
        origin_m=np.asarray(lo, dtype=float),
        resolution_m=float(resolution_m),
        hand=np.asarray(hand_grid),
        mp=np.asarray(mp_grid),
        manipulability=manip_grid,
        samples=samples,
        build_time_s=time.perf_counter() - t0,
    )
