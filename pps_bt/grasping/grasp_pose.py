"""Grasp poses on a superquadric for either hand (thesis §4.3.2; Vezzani et al. 2017).

The hand frame is the iCub's ``{r,l}_hand_dh_frame`` (what ``ReactiveController.hand_pose()``
and ``World.hand_pose()`` return): origin on the palm surface, x along the fingers, z out
of the right palm; the left hand is the right one mirrored through its palm plane, so its
palm faces -z. Below, ``s`` is +1 for the right hand and -1 for the left, and the *approach
direction* ``n`` is the way the palm faces and the hand moves to close on the object:
``z_hand = s n``.

The graspable volume of the hand is an ellipsoid H with semi-axes (0.03, 0.06, 0.03) m
along the hand's (x, y, z): a 3 cm-radius tube across the palm that the closing fingers
wrap, centred 3 cm in front of the palm (``(0.01, 0, 0.03 s)`` in the hand frame). A
candidate pose puts the palm 5 mm short of the superquadric's surface on the line through
its centre along ``n``, with H's centre in line with the object's centre, and is scored by
how well H's sampled points lie on the superquadric O,

.. math::  c_{shape} = \\frac{1}{M} \\sum_{k=1}^{M} (F_O(h_k)^{\\varepsilon_1} - 1)^2 ,

plus the tilt from the approach cone's axis and the distance from the shoulder. The
candidates are the approach directions inside each cone (the axis and two rings) times
the spin of the fingers about ``n`` (every 45 degrees). A candidate is rejected when a
point of the open hand (palm corners, wrist, fingertips, thumb) at the grasp, along the
approach or at the pre-grasp pose lies below the table top plus a margin, or inside an
obstacle box plus a margin, or when the reachability test refuses the grasp or the
pre-grasp pose. The pre-grasp pose is the grasp pose moved back along ``n``.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pps_bt.errors import ConfigurationError
from pps_bt.grasping.reach import Reachable, default_reach
from pps_bt.grasping.superquadric import Superquadric
from pps_bt.robot import Side

__all__ = [
    "Approach",
    "GraspCandidate",
    "GraspConfig",
    "GraspSet",
    "HandModel",
    "ObstacleBox",
    "default_approaches",
    "grasp_candidates",
    "shoulder_position",
]

FloatArray = npt.NDArray[np.float64]

# Points of the open right hand in its DH frame [m], from the primitive hand of the
# simulation (pps_bt/sim/hand.py, HandGeometry): the palm box corners (x -0.048..0.020,
# y +-0.031, z -0.023..0), the wrist, the open fingertips (x 0.086) and the thumb tip.
_OPEN_HAND_RIGHT = np.array(
    [[x, y, z] for x in (-0.048, 0.020) for y in (-0.031, 0.031) for z in (-0.023, 0.0)]
    + [[-0.07, 0.0, -0.012]]
    + [[0.086, y, 0.0068] for y in (0.0215, 0.0072, -0.0072, -0.0215)]
    + [[-0.01, -0.03, 0.03]]
)


# The fingertips of the right hand while it closes on nothing, in its DH frame [m]: the
# tip of the index finger of the simulation's hand (pps_bt/sim/hand.py) at closure 0,
# 0.25, 0.5, 0.75 and 1 (measured at rest), as (x, z); every finger (y of HandGeometry)
# sweeps the same arc. The closing fingers reach 5 cm in front of the palm at closure 0.5.
_CLOSING_TIP_XZ = np.array([[0.086, -0.006], [0.068, 0.037], [0.029, 0.054],
                            [-0.005, 0.042], [-0.017, 0.020]])
_FINGER_Y = (0.0215, 0.0072, -0.0072, -0.0215)
_FINGER_RADIUS_M = 0.0068


def _closing_sweep(samples: int = 13) -> FloatArray:
    """(4, samples, 3) fingertip points of the closing right hand, open to closed."""
    k = np.linspace(0.0, len(_CLOSING_TIP_XZ) - 1.0, samples)
    x = np.interp(k, np.arange(len(_CLOSING_TIP_XZ)), _CLOSING_TIP_XZ[:, 0])
    z = np.interp(k, np.arange(len(_CLOSING_TIP_XZ)), _CLOSING_TIP_XZ[:, 1])
    return np.stack([np.stack([x, np.full(samples, y), z], axis=1) for y in _FINGER_Y])


def _read_only(a: npt.ArrayLike) -> FloatArray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class HandModel:
    """The hand as the grasp-pose search sees it (right hand; the left is mirrored in z).

    Attributes:
        ellipsoid_semi_axes_m: semi-axes of the graspable volume H along the hand's
            (x, y, z) [m] (the thesis' (0.03, 0.06, 0.03)).
        ellipsoid_center_m: centre of H in the right hand's frame [m].
        check_points_m: points (K, 3) of the open right hand in its frame [m], kept clear
            of the table and the obstacles.
        palm_clearance_m: how far short of the surface the palm stops [m].
        closing_sweep_m: (fingers, samples, 3) the fingertips of the right hand closing
            on nothing, open to closed, in its frame [m]: a finger sweeps its arc until it
            meets the object, and that swept part must stay out of the table.
        finger_radius_m: the fingertips' radius [m] (the swept points are their centres).
    """

    ellipsoid_semi_axes_m: tuple[float, float, float] = (0.03, 0.06, 0.03)
    ellipsoid_center_m: tuple[float, float, float] = (0.01, 0.0, 0.03)
    check_points_m: FloatArray = field(default_factory=lambda: _read_only(_OPEN_HAND_RIGHT))
    palm_clearance_m: float = 0.005
    closing_sweep_m: FloatArray = field(default_factory=lambda: _read_only(_closing_sweep()))
    finger_radius_m: float = _FINGER_RADIUS_M

    def __post_init__(self) -> None:
        object.__setattr__(self, "check_points_m", _read_only(self.check_points_m))
        object.__setattr__(self, "closing_sweep_m", _read_only(self.closing_sweep_m))
        if self.closing_sweep_m.ndim != 3 or self.closing_sweep_m.shape[2] != 3:
            raise ConfigurationError(
                f"closing_sweep_m must be (fingers, samples, 3), got "
                f"{self.closing_sweep_m.shape}")
        if self.check_points_m.ndim != 2 or self.check_points_m.shape[1] != 3:
            raise ConfigurationError(
                f"check_points_m must be (K, 3), got {self.check_points_m.shape}")
        if min(self.ellipsoid_semi_axes_m) <= 0:
            raise ConfigurationError(
                f"ellipsoid semi-axes must be > 0 [m]: {self.ellipsoid_semi_axes_m}")


@dataclass(frozen=True)
class Approach:
    """A cone of approach directions.

    Attributes:
        name: a label (``top``, ``side``).
        axis: unit direction (3,) the palm faces and the hand moves along, root frame.
        half_angle_rad: half-angle of the cone [rad].
    """

    name: str
    axis: tuple[float, float, float]
    half_angle_rad: float

    def __post_init__(self) -> None:
        a = np.asarray(self.axis, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-9:
            raise ConfigurationError(f"approach axis must be a non-zero (3,) vector: {self.axis}")
        a = a / np.linalg.norm(a)
        object.__setattr__(self, "axis", (float(a[0]), float(a[1]), float(a[2])))
        if not 0.0 <= self.half_angle_rad < math.pi / 2:
            raise ConfigurationError(
                f"approach half-angle must lie in [0, pi/2) [rad]: {self.half_angle_rad}")


@dataclass(frozen=True)
class ObstacleBox:
    """An axis-aligned box to keep the hand out of: centre (3,) and half sizes (3,) [m]."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.center) != 3 or len(self.half) != 3 or min(self.half) < 0:
            raise ConfigurationError(
                f"an obstacle box needs a (3,) centre and (3,) half sizes >= 0: "
                f"{self.center}, {self.half}")

    def signed_distance(self, points: FloatArray) -> FloatArray:
        """Signed distance (N,) of points (N, 3) to the box [m]: negative inside."""
        q = np.abs(np.asarray(points) - np.asarray(self.center)) - np.asarray(self.half)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return np.asarray(outside + np.minimum(q.max(axis=-1), 0.0))


@dataclass(frozen=True)
class GraspConfig:
    """Settings of the grasp-pose search.

    Attributes:
        hand: the hand model.
        pregrasp_distance_m: how far back along the approach the pre-grasp pose is [m].
        table_margin_m: the open hand stays this far above the table top [m].
        sweep_table_depth_m: the closing fingertips, until they meet the object, may go
            at most this far below the table top [m]: a fingertip pressed a centimetre or
            so onto the table slides under a low object (the ladybug's best top grasps
            reach 1-1.5 cm), one driven deeper jams.
        obstacle_margin_m: and this far outside the obstacle boxes [m].
        spins: finger directions tried about each approach direction.
        rings: rings of tilted directions inside each cone (at k/rings of the half-angle).
        ring_size: directions per ring.
        weight_tilt: score weight of the tilt from the cone axis (per half-angle).
        weight_distance: score weight of the grasp's distance from the shoulder [1/m].
    """

    hand: HandModel = field(default_factory=HandModel)
    pregrasp_distance_m: float = 0.09
    table_margin_m: float = 0.005
    sweep_table_depth_m: float = 0.02
    obstacle_margin_m: float = 0.01
    spins: int = 8
    rings: int = 2
    ring_size: int = 6
    weight_tilt: float = 0.1
    weight_distance: float = 0.5

    def __post_init__(self) -> None:
        if self.spins < 1 or self.rings < 0 or self.ring_size < 1:
            raise ConfigurationError(
                f"spins and ring_size must be >= 1 and rings >= 0: "
                f"{self.spins}, {self.ring_size}, {self.rings}")
        if self.pregrasp_distance_m < 0:
            raise ConfigurationError(
                f"pregrasp_distance_m must be >= 0 [m]: {self.pregrasp_distance_m}")


@dataclass(frozen=True)
class GraspCandidate:
    """One feasible grasp pose.

    Attributes:
        side: the hand.
        approach: the name of the approach cone it came from.
        T_root_hand: pose (4, 4) of the hand DH frame at the grasp, root frame [m].
        T_root_pregrasp: the pose (4, 4) back along the approach line [m].
        score: higher is better (minus the sum of the weighted costs below).
        shape_cost: mean (F^ε1 − 1)² of the hand ellipsoid's points on the object.
        tilt_rad: angle between the approach direction and the cone axis [rad].
        table_clearance_m: lowest open-hand point above the table top, grasp to
            pre-grasp, and of the closing fingertips until they meet the object [m] (inf
            without a table; negative where the fingertips press onto the table).
        obstacle_clearance_m: nearest open-hand point to an obstacle box [m] (inf when
            none).
        shoulder_distance_m: distance of the grasp from the shoulder [m].
    """

    side: Side
    approach: str
    T_root_hand: FloatArray
    T_root_pregrasp: FloatArray
    score: float
    shape_cost: float
    tilt_rad: float
    table_clearance_m: float
    obstacle_clearance_m: float
    shoulder_distance_m: float

    @property
    def approach_direction(self) -> FloatArray:
        """Unit direction (3,) the hand moves along to close (the palm normal), root."""
        z = self.T_root_hand[:3, 2]
        return np.asarray(z if self.side == "right" else -z)


@dataclass(frozen=True)
class GraspSet:
    """The result of :func:`grasp_candidates`: the feasible poses, best first.

    Attributes:
        candidates: feasible candidates sorted by score, best first (both hands).
        tried: poses evaluated.
        rejected: ``(reason, count)`` pairs of the poses left out.
        time_s: wall time of the search [s].
    """

    candidates: tuple[GraspCandidate, ...]
    tried: int
    rejected: tuple[tuple[str, int], ...]
    time_s: float

    @property
    def best(self) -> GraspCandidate | None:
        """The best candidate of either hand, or ``None`` when there is none."""
        return self.candidates[0] if self.candidates else None

    def best_for(self, side: Side) -> GraspCandidate | None:
        """The best candidate of one hand, or ``None``."""
        return next((c for c in self.candidates if c.side == side), None)

    @property
    def reason(self) -> str:
        """Why there is no candidate (empty when there is one)."""
        if self.candidates:
            return ""
        parts = ", ".join(f"{n} {r}" for r, n in self.rejected)
        return f"no feasible grasp: {self.tried} poses tried; rejected: {parts}"


def shoulder_position(side: Side) -> FloatArray:
    """The shoulder (``*_shoulder_pitch`` joint) at the home posture, root frame [m]."""
    return np.asarray(default_reach(side).shoulder_m, dtype=float)


def default_approaches(side: Side, superquadric: Superquadric,
                       half_angle_rad: float = math.radians(30.0)) -> tuple[Approach, ...]:
    """From above (palm down) and from the robot's side (horizontal, from the shoulder
    towards the object's centre), each a cone of ``half_angle_rad``."""
    d = np.asarray(superquadric.center) - shoulder_position(side)
    d[2] = 0.0
    if np.linalg.norm(d) < 1e-6:
        d = np.array([-1.0, 0.0, 0.0])  # straight ahead of the robot (root x is backwards)
    d = d / np.linalg.norm(d)
    return (Approach("top", (0.0, 0.0, -1.0), half_angle_rad),
            Approach("side", (float(d[0]), float(d[1]), 0.0), half_angle_rad))


def _perpendicular(n: FloatArray) -> FloatArray:
    e = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(n, e)
    return np.asarray(u / np.linalg.norm(u))


def _cone_directions(approach: Approach, rings: int, ring_size: int
                     ) -> tuple[FloatArray, FloatArray]:
    """Unit directions (D, 3) in the cone and their tilt from its axis (D,) [rad]."""
    a = np.asarray(approach.axis)
    u = _perpendicular(a)
    v = np.cross(a, u)
    dirs, tilts = [a], [0.0]
    for r in range(1, rings + 1):
        tilt = approach.half_angle_rad * r / rings
        if tilt <= 0.0:
            continue
        for k in range(ring_size):
            phi = 2 * math.pi * (k + 0.5 * (r % 2)) / ring_size
            dirs.append(math.cos(tilt) * a + math.sin(tilt) * (math.cos(phi) * u
                                                               + math.sin(phi) * v))
            tilts.append(tilt)
    return np.asarray(dirs), np.asarray(tilts)


def _unit_sphere(m: int) -> FloatArray:
    """``m`` near-uniform points on the unit sphere (Fibonacci lattice)."""
    k = np.arange(m) + 0.5
    z = 1.0 - 2.0 * k / m
    r = np.sqrt(1.0 - z**2)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_H_POINTS = _unit_sphere(40)


def grasp_candidates(
    superquadric: Superquadric,
    *,
    sides: Sequence[Side] = ("right", "left"),
    table_z_m: float | None = None,
    obstacles: Sequence[ObstacleBox] = (),
    reachable: Reachable | None = None,
    approaches: dict[Side, Sequence[Approach]] | None = None,
    config: GraspConfig | None = None,
) -> GraspSet:
    """Grasp poses of either hand on a superquadric, feasible ones ranked best first.

    Args:
        superquadric: the object, root frame.
        sides: the hands to try.
        table_z_m: height of the table top the object stands on [m], or ``None``.
        obstacles: boxes (the other objects) the open hand must stay out of.
        reachable: ``reachable(side, T_root_hand) -> bool``; default
            :func:`pps_bt.grasping.reach.default_reach` (distance bounds from the shoulder).
        approaches: the approach cones per side; default :func:`default_approaches`.
        config: the search settings.

    Returns:
        The feasible candidates, best first, and how many poses were rejected and why.
    """
    t0 = time.perf_counter()
    cfg = config or GraspConfig()
    hand = cfg.hand
    for side in sides:
        if side not in ("right", "left"):
            raise ConfigurationError(f"unknown hand {side!r}: use 'right' or 'left'")
    if table_z_m is not None and not math.isfinite(table_z_m):
        raise ConfigurationError(f"table_z_m must be finite [m] or None: {table_z_m}")
    c = np.asarray(superquadric.center)
    e1 = superquadric.exponents[0]
    H_local = _H_POINTS * np.asarray(hand.ellipsoid_semi_axes_m)
    candidates: list[GraspCandidate] = []
    rejected: Counter[str] = Counter()
    tried = 0
    fractions = np.linspace(0.0, 1.0, 4)  # grasp, two points on the approach, pre-grasp
    for side in sides:
        s = 1.0 if side == "right" else -1.0
        mirror = np.array([1.0, 1.0, s])
        H_hand = H_local + np.asarray(hand.ellipsoid_center_m) * mirror
        checks = hand.check_points_m * mirror
        hx = hand.ellipsoid_center_m[0]
        reach = reachable if reachable is not None else default_reach(side)
        shoulder = shoulder_position(side)
        cones = approaches[side] if approaches is not None else default_approaches(
            side, superquadric)
        for cone in cones:
            dirs, tilts = _cone_directions(cone, cfg.rings, cfg.ring_size)
            # palm distance from the centre along each direction: where -n leaves O
            t_surf = np.linalg.norm(superquadric.surface_along(-dirs) - c, axis=1)
            u = np.stack([_perpendicular(n) for n in dirs])
            v = np.cross(dirs, u)
            ang = 2 * np.pi * np.arange(cfg.spins) / cfg.spins
            # candidate arrays, (D * spins, ...): direction-major
            n = np.repeat(dirs, cfg.spins, axis=0)
            x = (np.cos(ang)[None, :, None] * u[:, None, :]
                 + np.sin(ang)[None, :, None] * v[:, None, :]).reshape(-1, 3)
            z = s * n
            R = np.stack([x, np.cross(z, x), z], axis=2)  # (C, 3, 3), columns x, y, z
            t = np.repeat(t_surf, cfg.spins)
            tilt = np.repeat(tilts, cfg.spins)
            p = c - n * (t + hand.palm_clearance_m)[:, None] - hx * x
            C = len(p)
            tried += C
            # open-hand points at the grasp, along the approach and at the pre-grasp
            back = p[:, None, :] - (fractions * cfg.pregrasp_distance_m)[None, :, None] \
                * n[:, None, :]                                       # (C, 4, 3)
            hand_pts = checks @ R.transpose(0, 2, 1)                  # (C, K, 3)
            pts = hand_pts[:, None, :, :] + back[:, :, None, :]       # (C, 4, K, 3)
            ok = np.ones(C, dtype=bool)
            clear_table = np.full(C, math.inf)
            if table_z_m is not None:
                clear_table = pts[..., 2].min(axis=(1, 2)) - table_z_m
                low = clear_table < cfg.table_margin_m
                rejected["hand below the table top"] += int(low.sum())
                ok &= ~low
            clear_obs = np.full(C, math.inf)
            for box in obstacles:
                clear_obs = np.minimum(
                    clear_obs, box.signed_distance(pts.reshape(-1, 3)).reshape(C, -1).min(axis=1))
            hit = ok & (clear_obs < cfg.obstacle_margin_m)
            rejected["hand in an obstacle"] += int(hit.sum())
            ok &= ~hit
            if table_z_m is not None and ok.any():
                # the closing fingers sweep until they meet the object: that part of
                # their arcs must stay above the table (a fingertip that lands on the
                # table jams there and the grip closes on the table's edge, not around
                # the object)
                sw = np.flatnonzero(ok)
                arcs = hand.closing_sweep_m * mirror                      # (F, S, 3)
                A = np.einsum("cij,fsj->cfsi", R[sw], arcs) + p[sw, None, None, :]
                with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                    outside = superquadric.inside_outside(A.reshape(-1, 3)).reshape(
                        A.shape[:3]) > 1.0
                reached = np.cumprod(outside, axis=2).astype(bool)
                lowest = np.where(reached, A[..., 2], np.inf).min(axis=(1, 2)) \
                    - hand.finger_radius_m
                jam = lowest < table_z_m - cfg.sweep_table_depth_m
                rejected["closing fingers hit the table"] += int(jam.sum())
                ok[sw[jam]] = False
                clear_table[sw] = np.minimum(clear_table[sw], lowest - table_z_m)
            idx = np.flatnonzero(ok)
            if len(idx) == 0:
                continue
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                F = superquadric.inside_outside(
                    (H_hand @ R[idx].transpose(0, 2, 1) + p[idx, None, :]).reshape(-1, 3))
                shape = np.mean((F.reshape(len(idx), len(H_hand)) ** e1 - 1.0) ** 2, axis=1)
            dist = np.linalg.norm(p[idx] - shoulder, axis=1)
            tilt_term = tilt[idx] / cone.half_angle_rad if cone.half_angle_rad else 0 * dist
            score = -(shape + cfg.weight_tilt * tilt_term + cfg.weight_distance * dist)
            for j, i in enumerate(idx):
                if not math.isfinite(float(shape[j])):
                    rejected["shape cost not finite"] += 1
                    continue
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = R[i], p[i]
                T_pre = T.copy()
                T_pre[:3, 3] = back[i, -1]
                if not (reach(side, T) and reach(side, T_pre)):
                    rejected[f"out of reach of the {side} arm"] += 1
                    continue
                candidates.append(GraspCandidate(
                    side=side, approach=cone.name, T_root_hand=_read_only(T),
                    T_root_pregrasp=_read_only(T_pre), score=float(score[j]),
                    shape_cost=float(shape[j]), tilt_rad=float(tilt[i]),
                    table_clearance_m=float(clear_table[i]),
                    obstacle_clearance_m=float(clear_obs[i]),
                    shoulder_distance_m=float(dist[j])))
    candidates.sort(key=lambda g: -g.score)
    return GraspSet(candidates=tuple(candidates), tried=tried,
                    rejected=tuple(sorted((r, k) for r, k in rejected.items() if k)),
                    time_s=time.perf_counter() - t0)
