"""What the planner plans in: axis-aligned box obstacles and a goal box, robot root frame.

OBTAIN-SCENE (Algorithm 3, line 3) reads objects from the OPC and turns each into a box
(:func:`scene_from_objects`); :func:`tabletop_scene` builds the seeded benchmark scenes of
§5.2.5: a table, the target on it (the 0.15 m goal box) and up to 10 random obstacles
slightly taller than the target, none on the target. Collision checks against boxes are
inequalities (§5.2.3): :meth:`Box.contains`, :meth:`Box.segment_hits`,
:meth:`Box.signed_distance`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from pps_bt.planning.errors import SceneError

__all__ = [
    "GOAL_BOX_SIZE_M",
    "Box",
    "Scene",
    "TabletopConfig",
    "clip_goal_box",
    "scene_from_objects",
    "segment_hits_aabb",
    "tabletop_scene",
]

FloatArray = npt.NDArray[np.float64]

GOAL_BOX_SIZE_M = 0.15
"""Edge of the goal box of §5.2.5 [m]."""

_OVERLAP_TOL_M = 1e-4  # boxes that merely touch (a can on the table) do not overlap


def _vec3(name: str, value: Any) -> FloatArray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise SceneError(f"{name}={value!r} is not a 3-vector of numbers [m]") from exc
    if arr.shape != (3,):
        raise SceneError(f"{name} has {arr.size} values; give 3 (x, y, z) [m]")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{name}={arr.tolist()} holds NaN or inf; give finite metres")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Box:
    """An axis-aligned box in the robot root frame.

    Attributes:
        centre_m: centre, shape (3,) [m].
        size_m: full edge lengths (x, y, z), shape (3,), each > 0 [m].
        name: label (an OPC object name, "table", "goal").

    Raises:
        SceneError: NaN/inf, wrong shape, or a degenerate (non-positive) edge.
    """

    centre_m: FloatArray
    size_m: FloatArray
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre_m", _vec3(f"box {self.name!r} centre_m", self.centre_m))
        size = _vec3(f"box {self.name!r} size_m", self.size_m)
        if np.any(size <= 0.0):
            raise SceneError(
                f"box {self.name!r} has size_m={size.tolist()}: every edge must be > 0 m "
                "(a degenerate box encloses nothing; drop it or give its real size)"
            )
        object.__setattr__(self, "size_m", size)

    def _key(self) -> tuple[object, ...]:
        return (tuple(self.centre_m.tolist()), tuple(self.size_m.tolist()), self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Box) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @classmethod
    def from_bounds(
        cls,
        lower_m: Sequence[float] | FloatArray,
        upper_m: Sequence[float] | FloatArray,
        name: str = "",
    ) -> Box:
        """The box with corners ``lower_m`` and ``upper_m`` [m]."""
        lo = _vec3(f"box {name!r} lower_m", lower_m)
        hi = _vec3(f"box {name!r} upper_m", upper_m)
        return cls(centre_m=(lo + hi) / 2.0, size_m=hi - lo, name=name)

    @property
    def lower_m(self) -> FloatArray:
        """Lower corner, shape (3,) [m]."""
        return np.asarray(self.centre_m - self.size_m / 2.0)

    @property
    def upper_m(self) -> FloatArray:
        """Upper corner, shape (3,) [m]."""
        return np.asarray(self.centre_m + self.size_m / 2.0)

    def inflated(self, margin_m: float) -> Box:
        """The box grown by ``margin_m`` on every side [m] (shrunk if negative, >= 1 µm)."""
        size = np.maximum(self.size_m + 2.0 * margin_m, 1e-6)
        return Box(self.centre_m, size, self.name)

    def contains(self, p_m: Sequence[float] | FloatArray) -> bool:
        """Whether ``p_m`` (3,) [m] lies inside or on the box."""
        p = np.asarray(p_m, dtype=float)
        return bool(np.all(p >= self.lower_m) and np.all(p <= self.upper_m))

    def signed_distance(self, p_m: Sequence[float] | FloatArray) -> float:
        """Euclidean distance from ``p_m`` (3,) to the box [m]; negative inside (depth)."""
        p = np.asarray(p_m, dtype=float)
        q = np.abs(p - self.centre_m) - self.size_m / 2.0
        outside = float(np.linalg.norm(np.maximum(q, 0.0)))
        inside = float(min(np.max(q), 0.0))
        return outside + inside

    def segment_hits(
        self, a_m: Sequence[float] | FloatArray, b_m: Sequence[float] | FloatArray
    ) -> bool:
        """Whether the straight segment ``a_m → b_m`` [m] touches the box (exact slab test)."""
        lo, hi = self.lower_m, self.upper_m
        a = np.asarray(a_m, dtype=float)
        b = np.asarray(b_m, dtype=float)
        return segment_hits_aabb(
            (float(a[0]), float(a[1]), float(a[2])),
            (float(b[0]), float(b[1]), float(b[2])),
            (float(lo[0]), float(lo[1]), float(lo[2]), float(hi[0]), float(hi[1]), float(hi[2])),
        )

    def overlaps(self, other: Box, tol_m: float = _OVERLAP_TOL_M) -> bool:
        """Whether the two boxes share volume deeper than ``tol_m`` on every axis [m]."""
        depth = np.minimum(self.upper_m, other.upper_m) - np.maximum(self.lower_m, other.lower_m)
        return bool(np.all(depth > tol_m))


def segment_hits_aabb(
    a: tuple[float, float, float],
    b: tuple[float, float, float],
    box: tuple[float, float, float, float, float, float],
) -> bool:
    """Slab test of segment ``a → b`` against box ``(xlo, ylo, zlo, xhi, yhi, zhi)`` [m].

    Pure Python on floats: the planners call it from OMPL callbacks.
    """
    t0, t1 = 0.0, 1.0
    for k in range(3):
        d = b[k] - a[k]
        lo, hi = box[k], box[k + 3]
        if abs(d) < 1e-12:
            if a[k] < lo or a[k] > hi:
                return False
            continue
        inv = 1.0 / d
        u0 = (lo - a[k]) * inv
        u1 = (hi - a[k]) * inv
        if u0 > u1:
            u0, u1 = u1, u0
        if u0 > t0:
            t0 = u0
        if u1 < t1:
            t1 = u1
        if t0 > t1:
            return False
    return True


@dataclass(frozen=True)
class Scene:
    """Obstacles and goal of one planning problem, robot root frame.

    Attributes:
        obstacles: box obstacles (the table included, if any).
        goal: the goal box; the hand plans to its centre.
    """

    obstacles: tuple[Box, ...]
    goal: Box

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for b in (*obstacles, self.goal):
            if not isinstance(b, Box):
                raise SceneError(f"scene entries must be Box, got {type(b).__name__}")
        object.__setattr__(self, "obstacles", obstacles)

    @classmethod
    def from_opc(
        cls,
        objects: Iterable[Any],
        target: str,
        goal_size_m: float = GOAL_BOX_SIZE_M,
        table: Box | None = None,
        default_size_m: float | None = None,
    ) -> Scene:
        """OBTAIN-SCENE from OPC objects; see :func:`scene_from_objects`."""
        return scene_from_objects(objects, target, goal_size_m, table, default_size_m)

    def overlapping_pair(self) -> tuple[str, str] | None:
        """Names of the first two boxes (obstacles or obstacle and goal) that interpenetrate.

        Solid objects cannot share volume, so an overlap means the scene is inconsistent
        (perception merged or duplicated an object, or an obstacle sits on the target). Boxes
        that only touch (an object standing on the table) do not count.
        """
        for i, a in enumerate(self.obstacles):
            if a.overlaps(self.goal):
                return (a.name or f"obstacle {i}", self.goal.name or "goal")
            for j in range(i + 1, len(self.obstacles)):
                b = self.obstacles[j]
                if a.overlaps(b):
                    return (a.name or f"obstacle {i}", b.name or f"obstacle {j}")
        return None

    def aabbs(self, margin_m: float = 0.0) -> list[tuple[float, float, float, float, float, float]]:
        """Obstacles as ``(xlo, ylo, zlo, xhi, yhi, zhi)`` tuples grown by ``margin_m`` [m]."""
        out = []
        for b in self.obstacles:
            lo, hi = b.lower_m - margin_m, b.upper_m + margin_m
            out.append(
                (float(lo[0]), float(lo[1]), float(lo[2]), float(hi[0]), float(hi[1]), float(hi[2]))
            )
        return out


@dataclass(frozen=True)
class TabletopConfig:
    """The tabletop scenario of §5.2.5, root frame (x backwards, y right, z up) [m].

    Attributes:
        table_top_z_m: height of the table surface [m].
        table_x_m: table extent along x (near edge is the larger value) [m].
        table_y_m: table extent along y [m].
        goal_centre_xy_m: target position on the table (x, y) [m].
        goal_size_m: edge of the goal box [m] (0.15 in the thesis).
        obstacle_region_x_m: where obstacle centres are drawn, x range [m].
        obstacle_region_y_m: where obstacle centres are drawn, y range [m].
        obstacle_footprint_m: range of obstacle edge lengths in x and y [m].
        obstacle_extra_height_m: obstacles are this much taller than the target [m].
        n_obstacles: obstacles drawn; those that land on the target are omitted.
    """

    table_top_z_m: float = -0.10
    table_x_m: tuple[float, float] = (-0.60, -0.12)
    table_y_m: tuple[float, float] = (-0.40, 0.60)
    goal_centre_xy_m: tuple[float, float] = (-0.40, 0.05)
    goal_size_m: float = GOAL_BOX_SIZE_M
    obstacle_region_x_m: tuple[float, float] = (-0.50, -0.18)
    obstacle_region_y_m: tuple[float, float] = (-0.10, 0.35)
    obstacle_footprint_m: tuple[float, float] = (0.04, 0.07)
    obstacle_extra_height_m: tuple[float, float] = (0.01, 0.04)
    n_obstacles: int = 10


def tabletop_scene(seed: int, config: TabletopConfig = TabletopConfig()) -> Scene:  # noqa: B008
    """A seeded tabletop scene of §5.2.5.

    A table, the goal box standing on it, and ``config.n_obstacles`` boxes drawn uniformly
    in the obstacle region; an obstacle that would overlap the target is omitted (as in the
    thesis), and so is one that would overlap an earlier obstacle (objects cannot
    interpenetrate), so the number of obstacles varies from scene to scene.
    """
    rng = np.random.default_rng(seed)
    c = config
    top = c.table_top_z_m
    table = Box.from_bounds(
        (c.table_x_m[0], c.table_y_m[0], top - 0.05),
        (c.table_x_m[1], c.table_y_m[1], top),
        name="table",
    )
    g = c.goal_size_m
    goal = Box(
        np.array([c.goal_centre_xy_m[0], c.goal_centre_xy_m[1], top + g / 2.0]),
        np.full(3, g),
        name="goal",
    )
    obstacles: list[Box] = []
    for n in range(c.n_obstacles):
        fx, fy = rng.uniform(*c.obstacle_footprint_m, size=2)
        h = g + rng.uniform(*c.obstacle_extra_height_m)
        x = rng.uniform(*c.obstacle_region_x_m)
        y = rng.uniform(*c.obstacle_region_y_m)
        box = Box(np.array([x, y, top + h / 2.0]), np.array([fx, fy, h]), name=f"obstacle_{n}")
        if box.overlaps(goal, 0.0) or any(box.overlaps(o, 0.0) for o in obstacles):
            continue
        obstacles.append(box)
    return Scene(obstacles=(table, *obstacles), goal=goal)


def scene_from_objects(
    objects: Iterable[Any],
    target: str,
    goal_size_m: float = GOAL_BOX_SIZE_M,
    table: Box | None = None,
    default_size_m: float | None = None,
) -> Scene:
    """OBTAIN-SCENE: boxes from OPC objects (duck-typed).

    Args:
        objects: items with ``name`` (str), ``position`` (3,) [m] and ``dimensions`` (3,)
            [m] in the robot root frame, and optionally ``orientation`` (w, x, y, z) and
            ``present``, e.g. :class:`pps_bt.knowledge.Object` entities. Objects not present
            or not localised (``position is None``) are skipped. A rotated object becomes
            the axis-aligned box that bounds it.
        target: name of the object to reach; it becomes the goal box (a cube of
            ``goal_size_m`` centred on it, shrunk where it would reach into an obstacle,
            see :func:`clip_goal_box`) and is not an obstacle.
        goal_size_m: edge of the goal box [m].
        table: the table as a box, if it is not among the objects.
        default_size_m: edge of the cube used for an obstacle whose ``dimensions`` are
            unknown (``None``); if this is None too, such an object raises.

    Raises:
        SceneError: no object is named ``target``, an obstacle has no dimensions and no
            default is given, or an object's geometry is malformed (NaN, zero extent).
    """
    obstacles: list[Box] = [] if table is None else [table]
    goal: Box | None = None
    names = []
    if not (np.isfinite(goal_size_m) and goal_size_m > 0):
        raise SceneError(f"goal_size_m={goal_size_m} must be a positive edge [m]")
    for obj in objects:
        position = getattr(obj, "position", None)
        if not getattr(obj, "present", True) or position is None:
            continue
        name = str(getattr(obj, "name", ""))
        names.append(name)
        if name == target:
            goal = Box(position, np.full(3, goal_size_m), name=name)
            continue
        dims = getattr(obj, "dimensions", None)
        if dims is None:
            if default_size_m is None:
                raise SceneError(
                    f"object {name!r} has unknown dimensions; measure it or pass default_size_m"
                )
            dims = (default_size_m,) * 3
        size = _vec3(f"object {name!r} dimensions", dims)
        quat = getattr(obj, "orientation", None)
        if quat is not None:
            size = np.abs(_rotation(quat)) @ size  # extent of the rotated box along root axes
        obstacles.append(Box(position, size, name=name))
    if goal is None:
        raise SceneError(f"no present, localised object named {target!r}; objects are {names}")
    return Scene(obstacles=tuple(obstacles), goal=clip_goal_box(goal, obstacles))


def clip_goal_box(goal: Box, obstacles: Iterable[Box]) -> Box:
    """The goal box shrunk, about its centre, until it shares no volume with ``obstacles``.

    A small object lying on the table gets a goal box (0.15 m by default) that reaches into
    the table; the planner would refuse the scene (boxes overlap). For every obstacle that
    overlaps the goal and does not contain the goal's centre, the half-edge of the goal on
    one axis is cut to the centre's distance from that obstacle's face: the axis that loses
    the least. The centre (where the hand plans to) stays the object's centre. An obstacle
    that contains the centre is left for :meth:`Scene.overlapping_pair` to report.
    """
    c = np.asarray(goal.centre_m, dtype=float)
    half = np.asarray(goal.size_m, dtype=float) / 2.0
    for box in obstacles:
        lo, hi = box.lower_m, box.upper_m
        depth = np.minimum(c + half, hi) - np.maximum(c - half, lo)
        if not np.all(depth > _OVERLAP_TOL_M):
            continue
        best: tuple[float, int, float] | None = None
        for k in range(3):
            if c[k] >= hi[k]:
                gap = float(c[k] - hi[k])
            elif c[k] <= lo[k]:
                gap = float(lo[k] - c[k])
            else:
                continue
            loss = float(half[k] - gap)
            if gap > 1e-6 and (best is None or loss < best[0]):
                best = (loss, k, gap)
        if best is not None:
            half[best[1]] = best[2]
    if np.allclose(2.0 * half, goal.size_m):
        return goal
    return Box(c, 2.0 * half, name=goal.name)


def _rotation(quat: Any) -> FloatArray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised here)."""
    q = np.asarray(quat, dtype=float).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
        raise SceneError(f"orientation {q.tolist()} is not a (w, x, y, z) quaternion")
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
