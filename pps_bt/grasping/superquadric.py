"""Superquadrics: the object model of thesis §4.3.2 (superquadric-lib), and its fit.

A superquadric has 11 parameters: three sizes :math:`\\lambda_{1,2,3}` [m] along its own
axes, two exponents :math:`\\varepsilon_1` (the profile along its z axis) and
:math:`\\varepsilon_2` (the cross-section in its x-y plane), a centre in the root frame
[m] and its orientation as ZYZ Euler angles [rad], :math:`R = R_z(\\varphi) R_y(\\theta)
R_z(\\psi)`. In its own frame the inside-outside function is

.. math::

    F(x, y, z) = \\left( \\left|\\tfrac{x}{\\lambda_1}\\right|^{2/\\varepsilon_2}
        + \\left|\\tfrac{y}{\\lambda_2}\\right|^{2/\\varepsilon_2}
      \\right)^{\\varepsilon_2/\\varepsilon_1}
      + \\left|\\tfrac{z}{\\lambda_3}\\right|^{2/\\varepsilon_1}

(< 1 inside, 1 on the surface, > 1 outside). Exponents near 0.1 make a box, ε1 ≈ 0.1 with
ε2 = 1 a cylinder along z, both 1 an ellipsoid.

:func:`fit_superquadric` fits the 11 parameters to an object's point cloud with the cost
of DESIGN.md §3, :math:`\\frac{\\lambda_1\\lambda_2\\lambda_3}{N}\\sum_i (F(p_i)^{\\varepsilon_1}
- 1)^2`, by bounded nonlinear least squares (``scipy.optimize.least_squares``, ``trf``) on
a seeded subsample of the points, initialised from the cloud's principal axes. Shape
priors (``box``, ``cylinder``, ``blob``) bound and initialise the exponents; with no prior
every prior is tried and the fit with the smallest RMS radial distance is kept. For a
partial cloud (one side seen) pass the camera position as ``viewpoint``: the initial
centre is then put behind the visible surface, away from the camera.

The optimiser turns the orientation as a rotation vector about the initial principal axes
(ZYZ angles are singular for an upright object, θ = 0, the commonest case on a table);
the result is reported as ZYZ angles.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares
from scipy.special import beta

from pps_bt.errors import ConfigurationError
from pps_bt.grasping.errors import FitError, PointCloudError

__all__ = [
    "MIN_POINTS",
    "PRIORS",
    "PriorName",
    "ShapePrior",
    "Superquadric",
    "SuperquadricFit",
    "euler_zyz_from_matrix",
    "fit_superquadric",
    "matrix_from_euler_zyz",
]

FloatArray = npt.NDArray[np.float64]
PriorName = Literal["box", "cylinder", "blob"]

MIN_POINTS = 10
"""Fewest finite points a fit accepts (11 parameters; fewer is under-determined)."""

_EXP_MIN, _EXP_MAX = 0.1, 1.0  # convex superquadrics only (superquadric-lib's bounds)
_SIZE_MIN_M = 0.002
_SCREEN_EVALUATIONS = 25  # cost evaluations of each prior before the best is refined
_TINY = 1e-12


def _rz(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def matrix_from_euler_zyz(angles_rad: Sequence[float]) -> FloatArray:
    """Rotation matrix (3, 3) of ZYZ Euler angles ``(phi, theta, psi)`` [rad]:
    :math:`R_z(\\varphi) R_y(\\theta) R_z(\\psi)` (intrinsic z, y', z'')."""
    phi, theta, psi = (float(a) for a in angles_rad)
    return _rz(phi) @ _ry(theta) @ _rz(psi)


def euler_zyz_from_matrix(R: npt.ArrayLike) -> tuple[float, float, float]:
    """ZYZ Euler angles ``(phi, theta, psi)`` [rad] of a rotation matrix, theta in [0, pi].

    At the singularities (theta = 0 or pi) psi is set to 0 and phi carries the rotation.
    """
    M = np.asarray(R, dtype=float)
    theta = math.acos(max(-1.0, min(1.0, float(M[2, 2]))))
    if math.sin(theta) > 1e-9:
        phi = math.atan2(M[1, 2], M[0, 2])
        psi = math.atan2(M[2, 1], -M[2, 0])
    elif M[2, 2] > 0:
        phi, psi = math.atan2(M[1, 0], M[0, 0]), 0.0
    else:
        phi, psi = math.atan2(-M[1, 0], -M[0, 0]), 0.0
    return (phi, theta, psi)


def _signed_pow(v: FloatArray, e: float) -> FloatArray:
    return np.asarray(np.sign(v) * np.abs(v) ** e)


def _inside_outside(local: FloatArray, a: FloatArray, e1: float, e2: float) -> FloatArray:
    """F of points (N, 3) in the superquadric's frame."""
    ax = np.abs(local[:, 0] / a[0]) + _TINY
    ay = np.abs(local[:, 1] / a[1]) + _TINY
    az = np.abs(local[:, 2] / a[2]) + _TINY
    xy = ax ** (2.0 / e2) + ay ** (2.0 / e2)
    return np.asarray(xy ** (e2 / e1) + az ** (2.0 / e1))


@dataclass(frozen=True)
class Superquadric:
    """A superquadric in the robot root frame (see the module docstring for F).

    Attributes:
        sizes: semi-axes (λ1, λ2, λ3) along the superquadric's x, y, z [m], each > 0.
        exponents: (ε1, ε2), each in (0, 2]; ε1 shapes the z profile, ε2 the x-y section.
        center: centre (3,) in the root frame [m].
        euler_zyz: orientation (φ, θ, ψ) [rad]: ``R_root_sq = Rz(φ) Ry(θ) Rz(ψ)``.
    """

    sizes: tuple[float, float, float]
    exponents: tuple[float, float]
    center: tuple[float, float, float]
    euler_zyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _R: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        values = (*self.sizes, *self.exponents, *self.center, *self.euler_zyz)
        if len(self.sizes) != 3 or len(self.exponents) != 2 or len(self.center) != 3 \
                or len(self.euler_zyz) != 3:
            raise ConfigurationError(
                f"a superquadric needs 3 sizes, 2 exponents, a 3D centre and 3 angles; got "
                f"{self.sizes}, {self.exponents}, {self.center}, {self.euler_zyz}")
        if not all(math.isfinite(float(v)) for v in values):
            raise ConfigurationError(f"superquadric parameters must be finite: {values}")
        if min(self.sizes) <= 0:
            raise ConfigurationError(f"superquadric sizes must be > 0 [m]: {self.sizes}")
        if not all(0.0 < e <= 2.0 for e in self.exponents):
            raise ConfigurationError(
                f"superquadric exponents must lie in (0, 2]: {self.exponents}")
        for name in ("sizes", "exponents", "center", "euler_zyz"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        R = matrix_from_euler_zyz(self.euler_zyz)
        R.flags.writeable = False
        object.__setattr__(self, "_R", R)

    @classmethod
    def from_params(cls, params: npt.ArrayLike) -> Superquadric:
        """From the 11-vector (λ1, λ2, λ3, ε1, ε2, cx, cy, cz, φ, θ, ψ)."""
        p = np.asarray(params, dtype=float).ravel()
        if p.shape != (11,):
            raise ConfigurationError(f"a superquadric has 11 parameters, got {p.shape[0]}")
        return cls((p[0], p[1], p[2]), (p[3], p[4]), (p[5], p[6], p[7]), (p[8], p[9], p[10]))

    @classmethod
    def from_pose(cls, sizes: Sequence[float], exponents: Sequence[float],
                  T_root_sq: npt.ArrayLike) -> Superquadric:
        """From sizes [m], exponents and a pose ``T_root_sq`` (4, 4) [m]."""
        T = np.asarray(T_root_sq, dtype=float)
        if T.shape != (4, 4):
            raise ConfigurationError(f"T_root_sq must be (4, 4), got {T.shape}")
        s = tuple(float(v) for v in sizes)
        e = tuple(float(v) for v in exponents)
        c = T[:3, 3]
        return cls((s[0], s[1], s[2]), (e[0], e[1]), (c[0], c[1], c[2]),
                   euler_zyz_from_matrix(T[:3, :3]))

    @property
    def params(self) -> FloatArray:
        """The 11-vector (λ1, λ2, λ3, ε1, ε2, cx, cy, cz, φ, θ, ψ) [m, -, m, rad]."""
        return np.array([*self.sizes, *self.exponents, *self.center, *self.euler_zyz])

    @property
    def R_root_sq(self) -> FloatArray:
        """Rotation (3, 3) of the superquadric's frame in the root frame (read-only)."""
        return self._R

    @property
    def T_root_sq(self) -> FloatArray:
        """Pose (4, 4) of the superquadric's frame in the root frame [m]."""
        T = np.eye(4)
        T[:3, :3] = self._R
        T[:3, 3] = self.center
        return T

    @property
    def volume_m3(self) -> float:
        """Enclosed volume [m^3] (Jaklič et al.: 2 λ1λ2λ3 ε1ε2 B(ε1/2+1, ε1) B(ε2/2, ε2/2))."""
        a1, a2, a3 = self.sizes
        e1, e2 = self.exponents
        return float(2.0 * a1 * a2 * a3 * e1 * e2
                     * beta(e1 / 2.0 + 1.0, e1) * beta(e2 / 2.0, e2 / 2.0))

    def to_local(self, points_root: npt.ArrayLike) -> FloatArray:
        """Points (N, 3) from the root frame into the superquadric's frame [m]."""
        p = np.atleast_2d(np.asarray(points_root, dtype=float))
        return np.asarray((p - np.asarray(self.center)) @ self._R)

    def inside_outside(self, points_root: npt.ArrayLike) -> FloatArray:
        """F (N,) at points (N, 3) in the root frame: < 1 inside, 1 on the surface."""
        return _inside_outside(self.to_local(points_root), np.asarray(self.sizes),
                               *self.exponents)

    def radial_distance(self, points_root: npt.ArrayLike) -> FloatArray:
        """Radial distance (N,) [m] of points to the surface: along the ray from the centre,
        ``|p - c| * |1 - F(p)^(-ε1/2)|`` (exact for a sphere, close near the surface)."""
        local = self.to_local(points_root)
        F = _inside_outside(local, np.asarray(self.sizes), *self.exponents)
        r = np.linalg.norm(local, axis=1)
        return np.asarray(r * np.abs(1.0 - F ** (-self.exponents[0] / 2.0)))

    def normals(self, points_root: npt.ArrayLike) -> FloatArray:
        """Outward unit normals (N, 3) of the level sets of F at points (N, 3), root frame
        (the surface normal at surface points), from a central difference of F."""
        p = np.atleast_2d(np.asarray(points_root, dtype=float))
        h = 1e-6 * max(self.sizes)
        g = np.empty_like(p)
        for k in range(3):
            d = np.zeros(3)
            d[k] = h
            g[:, k] = self.inside_outside(p + d) - self.inside_outside(p - d)
        return np.asarray(g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300))

    def surface_along(self, directions_root: npt.ArrayLike) -> FloatArray:
        """Where rays from the centre along directions (N, 3) (root frame, any length)
        leave the surface, (N, 3) [m]: F is homogeneous of degree 2/ε1 along a ray."""
        d = np.atleast_2d(np.asarray(directions_root, dtype=float))
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        F = _inside_outside(u @ self._R, np.asarray(self.sizes), *self.exponents)
        t = F ** (-self.exponents[0] / 2.0)
        return np.asarray(np.asarray(self.center) + u * t[:, None])

    def sample_surface(self, n: int, seed: int | np.random.Generator = 0) -> FloatArray:
        """``n`` points (n, 3) on the surface, root frame [m], close to uniform in area.

        The parametric surface is evaluated on a 48 x 96 grid of (η, ω); cells are drawn
        with probability proportional to their area and a point is taken at a random
        parameter inside the cell, so the sharp edges of a box-like superquadric do not
        crowd the samples.
        """
        if n < 1:
            raise ConfigurationError(f"sample_surface needs n >= 1, got {n}")
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        ne, nw = 48, 96
        eta = np.linspace(-np.pi / 2, np.pi / 2, ne + 1)
        om = np.linspace(-np.pi, np.pi, nw + 1)
        E, W = np.meshgrid(eta, om, indexing="ij")
        P = self._param_points(E, W)
        d1 = P[1:, :-1] - P[:-1, :-1]
        d2 = P[:-1, 1:] - P[:-1, :-1]
        d3 = P[1:, 1:] - P[1:, :-1]
        d4 = P[1:, 1:] - P[:-1, 1:]
        area = 0.5 * (np.linalg.norm(np.cross(d1, d2), axis=-1)
                      + np.linalg.norm(np.cross(d3, d4), axis=-1)) + 1e-15
        prob = (area / area.sum()).ravel()
        cells = rng.choice(prob.size, size=n, p=prob)
        i, j = np.divmod(cells, nw)
        e = eta[i] + rng.random(n) * (eta[1] - eta[0])
        w = om[j] + rng.random(n) * (om[1] - om[0])
        local = self._param_points(e, w)
        return np.asarray(local @ self._R.T + np.asarray(self.center))

    def _param_points(self, eta: FloatArray, omega: FloatArray) -> FloatArray:
        a1, a2, a3 = self.sizes
        e1, e2 = self.exponents
        ce, se = _signed_pow(np.cos(eta), e1), _signed_pow(np.sin(eta), e1)
        cw, sw = _signed_pow(np.cos(omega), e2), _signed_pow(np.sin(omega), e2)
        return np.stack([a1 * ce * cw, a2 * ce * sw, a3 * se], axis=-1)


@dataclass(frozen=True)
class ShapePrior:
    """Bounds and initial values of the exponents for one kind of object.

    Attributes:
        name: ``box``, ``cylinder`` or ``blob``.
        eps1_bounds: (low, high) of ε1.
        eps2_bounds: (low, high) of ε2.
        eps_init: initial (ε1, ε2).
        axis_variants: whether each principal axis is tried as the superquadric's z axis
            (a cylinder's axis is its z axis; for a box or a blob the choice is immaterial).
    """

    name: str
    eps1_bounds: tuple[float, float]
    eps2_bounds: tuple[float, float]
    eps_init: tuple[float, float]
    axis_variants: bool = False


PRIORS: dict[str, ShapePrior] = {
    "box": ShapePrior("box", (0.1, 0.4), (0.1, 0.4), (0.2, 0.2)),
    "cylinder": ShapePrior("cylinder", (0.1, 0.4), (0.7, 1.0), (0.2, 0.95), axis_variants=True),
    "blob": ShapePrior("blob", (0.5, 1.0), (0.5, 1.0), (0.9, 0.9)),
}
"""The shape priors (superquadric-lib uses the same idea with the object's class)."""


@dataclass(frozen=True)
class SuperquadricFit:
    """The result of :func:`fit_superquadric`.

    Attributes:
        superquadric: the fitted superquadric.
        prior: the shape prior of the kept fit.
        rms_radial_m: RMS radial distance of the finite input points to the surface [m].
        inlier_share: share of the finite input points within ``tolerance_m`` of the
            surface, in [0, 1].
        tolerance_m: the tolerance of ``inlier_share`` [m].
        cost: the final cost (λ1λ2λ3/N)·Σ(F^ε1 − 1)² on the subsample [m^3].
        iterations: optimiser iterations (Jacobian evaluations) of the kept fit.
        evaluations: cost evaluations over all fits tried (finite differences included).
        time_s: wall time of the whole call [s].
        points_used: points in the subsample the optimiser saw.
        points_finite: finite input points.
        points_dropped: non-finite input points (NaN or inf rows), left out.
        tried: (prior, rms_radial_m) of every fit tried, kept one included.
        converged: whether the optimiser of the kept fit met a tolerance (not the
            evaluation limit).
    """

    superquadric: Superquadric
    prior: str
    rms_radial_m: float
    inlier_share: float
    tolerance_m: float
    cost: float
    iterations: int
    evaluations: int
    time_s: float
    points_used: int
    points_finite: int
    points_dropped: int
    tried: tuple[tuple[str, float], ...]
    converged: bool


def _check_cloud(points: npt.ArrayLike) -> tuple[FloatArray, int]:
    try:
        P = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PointCloudError(f"points must be an (N, 3) array of numbers: {exc}") from None
    if P.ndim != 2 or P.shape[1] != 3:
        raise PointCloudError(f"points must have shape (N, 3), got {P.shape}")
    finite = np.all(np.isfinite(P), axis=1)
    dropped = int((~finite).sum())
    P = P[finite]
    if len(P) < MIN_POINTS:
        raise PointCloudError(
            f"too few points to fit a superquadric: {len(P)} finite of {len(finite)} "
            f"({dropped} with NaN or inf); at least {MIN_POINTS} are needed")
    return P, dropped


def _principal_axes(P: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean (3,), axes (3, 3) as columns (largest spread first, right-handed) and the
    standard deviations (3,) along them; raises on a point, a line or a plane."""
    mean = P.mean(axis=0)
    cov = np.cov((P - mean).T)
    w, V = np.linalg.eigh(cov)
    order = np.argsort(w)[::-1]
    std = np.sqrt(np.maximum(w[order], 0.0))
    V = V[:, order]
    if np.linalg.det(V) < 0:
        V[:, 2] = -V[:, 2]
    if std[0] < 1e-3:
        raise PointCloudError(
            f"degenerate point cloud: all points within {std[0] * 1e3:.2f} mm of one point")
    if std[1] < 2e-4 or std[1] < 1e-3 * std[0]:
        raise PointCloudError(
            f"degenerate point cloud: the points lie on a line (spread {std[1] * 1e3:.2f} mm "
            f"across it, {std[0] * 1e3:.1f} mm along it)")
    if std[2] < 2e-4 or std[2] < 1e-3 * std[0]:
        raise PointCloudError(
            f"degenerate point cloud: the points lie on a plane (spread {std[2] * 1e3:.2f} mm "
            f"out of it); a superquadric needs depth")
    return mean, V, std


def _tightest_axes(P: FloatArray, mean: FloatArray, V: FloatArray) -> FloatArray:
    """The principal axes turned about one of themselves by 0-75 degrees, whichever gives
    the smallest bounding box: the principal axes of a near-cubic box's surface points are
    ill-defined, its tightest bounding box is not."""
    best, best_vol = V, math.inf
    for k in range(3):
        for deg in (0.0, 15.0, 30.0, 45.0, 60.0, 75.0):
            if deg == 0.0 and k > 0:
                continue
            w = np.zeros(3)
            w[k] = math.radians(deg)
            Vk = V @ _rotvec_matrix(w)
            proj = (P - mean) @ Vk
            vol = float(np.prod(np.ptp(proj, axis=0)))
            if vol < best_vol - 1e-12:
                best, best_vol = Vk, vol
    return best


def _rotvec_matrix(w: FloatArray) -> FloatArray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.asarray(np.eye(3) + math.sin(th) * K + (1.0 - math.cos(th)) * (K @ K))


def _initial_guess(P: FloatArray, mean: FloatArray, V: FloatArray,
                   viewpoint: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """Initial centre (3,) and sizes (3,) along the axes V (columns)."""
    proj = (P - mean) @ V
    center = mean + V @ (0.5 * (proj.max(axis=0) + proj.min(axis=0)))
    half = 0.5 * (proj.max(axis=0) - proj.min(axis=0))
    if viewpoint is not None:
        v = center - viewpoint
        if np.linalg.norm(v) > 1e-6:
            v = v / np.linalg.norm(v)
            depth = (P - center) @ v
            r_v = float(np.median(half))  # the object's likely half size along the view
            # the visible surface is at the front (min depth); the centre lies r_v behind it
            center = center + v * max(0.0, float(depth.min()) + r_v)
    sizes = np.maximum(np.abs((P - center) @ V).max(axis=0), _SIZE_MIN_M * 2)
    return center, sizes


def _rotvec_matrices(W: FloatArray) -> FloatArray:
    """Rotation matrices (K, 3, 3) of rotation vectors (K, 3) (Rodrigues)."""
    th = np.linalg.norm(W, axis=1)
    k = W / np.where(th > 1e-12, th, 1.0)[:, None]
    K = np.zeros((len(W), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], (1.0 - np.cos(th))[:, None, None]
    return np.asarray(np.eye(3) + s * K + c * (K @ K))


def _fit_one(P: FloatArray, prior: ShapePrior, center0: FloatArray, sizes0: FloatArray,
             R0: FloatArray, extent: float, max_evaluations: int,
             start: FloatArray | None = None
             ) -> tuple[FloatArray, FloatArray, float, int, int, bool]:
    """One bounded least-squares fit; returns (x, R, cost, iterations, evaluations,
    converged) where x = (λ1..3, ε1, ε2, c, rotation vector about R0).

    The residuals are those of the thesis cost times a constant (1 / the initial volume
    factor), which leaves the minimiser unchanged and keeps the optimiser's absolute
    tolerances meaningful; the Jacobian is a forward difference of all 11 parameters in
    one vectorised pass.
    """
    N = len(P)
    e_lo = np.array([prior.eps1_bounds[0], prior.eps2_bounds[0]])
    e_hi = np.array([prior.eps1_bounds[1], prior.eps2_bounds[1]])
    s_hi = max(1.5 * extent, 0.02)
    c_span = extent + 0.05
    lo = np.concatenate([np.full(3, _SIZE_MIN_M), e_lo, center0 - c_span, np.full(3, -np.pi)])
    hi = np.concatenate([np.full(3, s_hi), e_hi, center0 + c_span, np.full(3, np.pi)])
    x0 = np.concatenate([np.clip(sizes0, _SIZE_MIN_M * 1.01, s_hi * 0.99),
                         np.clip(prior.eps_init, e_lo + 1e-3, e_hi - 1e-3),
                         center0, np.zeros(3)])
    if start is not None:
        x0 = np.clip(start, lo + 1e-9, hi - 1e-9)
    scale = 1.0 / math.sqrt(float(np.prod(x0[0:3])) / N)
    steps = np.concatenate([np.full(3, 1e-5), np.full(2, 1e-4), np.full(3, 1e-5),
                            np.full(3, 1e-4)])

    def batch(X: FloatArray) -> FloatArray:
        a = X[:, 0:3]
        R = R0 @ _rotvec_matrices(X[:, 8:11])
        local = (P[None, :, :] - X[:, None, 5:8]) @ R
        ax = np.abs(local / a[:, None, :]) + _TINY
        e1, e2 = X[:, 3:4], X[:, 4:5]
        xy = ax[:, :, 0] ** (2.0 / e2) + ax[:, :, 1] ** (2.0 / e2)
        F = xy ** (e2 / e1) + ax[:, :, 2] ** (2.0 / e1)
        vol = np.sqrt(np.prod(a, axis=1))[:, None]
        return np.asarray(scale * vol * (F ** e1 - 1.0))

    def fun(x: FloatArray) -> FloatArray:
        return np.asarray(batch(x[None, :])[0])

    def jac(x: FloatArray) -> FloatArray:
        h = np.where(x + steps <= hi, steps, -steps)
        X = np.vstack([x, x + np.diag(h)])
        r = batch(X)
        return np.asarray(((r[1:] - r[0]) / h[:, None]).T)

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        try:
            sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf",
                                x_scale="jac", max_nfev=max_evaluations, ftol=1e-6,
                                xtol=1e-6, gtol=1e-8)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            raise FitError(f"the least-squares fit failed ({prior.name} prior): {exc}") from exc
    if not np.all(np.isfinite(sol.x)):
        raise FitError(f"the least-squares fit diverged ({prior.name} prior): {sol.x}")
    R = R0 @ _rotvec_matrix(sol.x[8:11])
    njev = int(sol.njev or 0)
    evals = int(sol.nfev) + 11 * njev
    return sol.x, R, float(2.0 * sol.cost) / scale**2, njev, evals, bool(sol.status > 0)


def _superquadric(x: FloatArray, R: FloatArray) -> Superquadric:
    return Superquadric((x[0], x[1], x[2]), (x[3], x[4]), (x[5], x[6], x[7]),
                        euler_zyz_from_matrix(R))


def _rms(x: FloatArray, R: FloatArray, P: FloatArray) -> float:
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        d = _superquadric(x, R).radial_distance(P)
    return float(np.sqrt(np.mean(d**2))) if np.all(np.isfinite(d)) else math.inf


def fit_superquadric(
    points: npt.ArrayLike,
    prior: PriorName | None = None,
    *,
    viewpoint: npt.ArrayLike | None = None,
    max_points: int = 100,
    tolerance_m: float = 0.004,
    max_evaluations: int = 100,
    seed: int = 0,
) -> SuperquadricFit:
    """Fit a superquadric to an object's point cloud (thesis §4.3.2, DESIGN.md §3).

    Args:
        points: the object's points (N, 3), root frame [m]; rows with NaN or inf are left
            out (and counted in ``points_dropped``).
        prior: ``box``, ``cylinder`` or ``blob`` to bound the exponents; ``None`` tries
            each and keeps the fit with the smallest RMS radial distance.
        viewpoint: the camera position (3,) [m] that saw a partial cloud: the initial
            centre goes behind the visible surface, away from it. ``None`` for a full
            cloud.
        max_points: size of the seeded random subsample the optimiser sees (50-300 keeps
            a fit at a few milliseconds; the quality is measured on every point).
        tolerance_m: distance to the surface under which a point counts as an inlier [m].
        max_evaluations: cost evaluations allowed per fit (per prior and axis variant).
        seed: seed of the subsample.

    Returns:
        The fit: superquadric, quality (RMS radial distance, inlier share), cost,
        iterations, time.

    Raises:
        PointCloudError: the cloud is not (N, 3), has fewer than :data:`MIN_POINTS` finite
            points, or lies on a point, a line or a plane.
        FitError: the optimiser failed on a valid cloud (its error chained).
        ConfigurationError: an unknown prior or a bad argument.
    """
    t0 = time.perf_counter()
    if prior is not None and prior not in PRIORS:
        raise ConfigurationError(f"unknown shape prior {prior!r}; known: {sorted(PRIORS)}")
    if max_points < MIN_POINTS:
        raise ConfigurationError(f"max_points must be >= {MIN_POINTS}, got {max_points}")
    if not tolerance_m > 0:
        raise ConfigurationError(f"tolerance_m must be > 0 [m], got {tolerance_m}")
    P_all, dropped = _check_cloud(points)
    eye: FloatArray | None = None
    if viewpoint is not None:
        eye = np.asarray(viewpoint, dtype=float).reshape(-1)
        if eye.shape != (3,) or not np.all(np.isfinite(eye)):
            raise ConfigurationError(f"viewpoint must be a finite (3,) position [m]: {viewpoint}")
    rng = np.random.default_rng(seed)
    P = P_all if len(P_all) <= max_points else P_all[
        rng.choice(len(P_all), size=max_points, replace=False)]
    mean, V, _ = _principal_axes(P)
    V = _tightest_axes(P, mean, V)
    center0, sizes0 = _initial_guess(P, mean, V, eye)
    extent = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))

    # every prior (and axis variant) gets a short run; the best one is run to the end
    variants: list[tuple[ShapePrior, list[int], str]] = []
    for pr in [PRIORS[prior]] if prior is not None else list(PRIORS.values()):
        if pr.axis_variants:
            # principal axis k on the superquadric's z axis (cyclic, right-handed)
            variants += [(pr, [(k + 1) % 3, (k + 2) % 3, k], f"{pr.name}:{'xyz'[k]}")
                         for k in range(3)]
        else:
            variants.append((pr, [0, 1, 2], pr.name))
    budget = max_evaluations if len(variants) == 1 else min(_SCREEN_EVALUATIONS,
                                                             max_evaluations)
    runs = []
    evaluations = 0
    for pr, order, label in variants:
        R0 = V[:, order]
        run = _fit_one(P, pr, center0, sizes0[order], R0, extent, budget)
        evaluations += run[4]
        runs.append((_rms(run[0], run[1], P), label, pr, order, R0, run))
    runs.sort(key=lambda r: r[0])
    rms0, _, pr, order, R0, run = runs[0]
    tried = tuple((label, float(r)) for r, label, *_ in runs)
    if budget < max_evaluations and not run[5]:
        run = _fit_one(P, pr, center0, sizes0[order], R0, extent,
                       max_evaluations - budget, start=run[0])
        evaluations += run[4]
    x, R, cost, iters, _, conv = run
    name = pr.name
    sq = _superquadric(x, R)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        d = sq.radial_distance(P_all)
    d = np.where(np.isfinite(d), d, np.inf)
    finite_d = d[np.isfinite(d)]
    rms_all = float(np.sqrt(np.mean(finite_d ** 2))) if len(finite_d) else math.inf
    return SuperquadricFit(
        superquadric=sq,
        prior=name,
        rms_radial_m=rms_all,
        inlier_share=float(np.mean(d <= tolerance_m)),
        tolerance_m=float(tolerance_m),
        cost=cost,
        iterations=iters,
        evaluations=evaluations,
        time_s=time.perf_counter() - t0,
        points_used=len(P),
        points_finite=len(P_all),
        points_dropped=dropped,
        tried=tried,
        converged=conv,
    )
