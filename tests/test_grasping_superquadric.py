"""Superquadric model and fit: F and its sampling, ZYZ angles, recovery of known shapes
(full, noisy, partial), bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_bt.errors import PPSBTError
from pps_bt.grasping import (
    PointCloudError,
    Superquadric,
    euler_zyz_from_matrix,
    fit_superquadric,
    matrix_from_euler_zyz,
)

EYE = np.array([-0.082, 0.0, 0.352])  # the robot's eyes, root frame [m]
BOX = Superquadric((0.03, 0.025, 0.04), (0.1, 0.1), (-0.32, 0.06, -0.06), (0.5, 0.0, 0.0))
CYLINDER = Superquadric((0.028, 0.028, 0.09), (0.1, 1.0), (-0.33, 0.02, -0.01))
ELLIPSOID = Superquadric((0.035, 0.03, 0.02), (1.0, 1.0), (-0.30, 0.10, -0.08), (0.3, 0.2, 0.1))


def _visible(sq: Superquadric, points: np.ndarray) -> np.ndarray:
    """Surface points whose normal faces the eye (one side seen; convex, no occlusion)."""
    return np.asarray(points[np.einsum("ij,ij->i", sq.normals(points), EYE - points) > 0])


def _noisy(points: np.ndarray, sigma_per_m2: float, seed: int) -> np.ndarray:
    """Depth noise along the eye ray: sigma = sigma_per_m2 * z^2."""
    rng = np.random.default_rng(seed)
    ray = points - EYE
    z = np.linalg.norm(ray, axis=1, keepdims=True)
    noise = rng.normal(0.0, 1.0, (len(points), 1)) * sigma_per_m2 * z**2
    return np.asarray(points + ray / z * noise)


def test_inside_outside_is_one_on_sampled_surface_and_orders_inside_outside() -> None:
    for sq in (BOX, CYLINDER, ELLIPSOID):
        P = sq.sample_surface(300, seed=1)
        assert np.allclose(sq.inside_outside(P), 1.0, atol=1e-8)
        c = np.asarray(sq.center)
        assert np.all(sq.inside_outside(c + 0.5 * (P - c)) < 1.0)
        assert np.all(sq.inside_outside(c + 1.5 * (P - c)) > 1.0)
        assert np.allclose(sq.radial_distance(P), 0.0, atol=1e-9)
        # surface_along agrees with F: the ray's exit point is on the surface
        assert np.allclose(sq.inside_outside(sq.surface_along(P - c)), 1.0, atol=1e-8)


def test_sampling_covers_the_surface_evenly() -> None:
    P = BOX.to_local(BOX.sample_surface(3000, seed=2))
    # each of the six faces of the box gets about its share of the area
    a = np.asarray(BOX.sizes)
    face = np.argmax(np.abs(P) / a, axis=1) * 2 + (P[np.arange(len(P)),
                                                     np.argmax(np.abs(P) / a, axis=1)] > 0)
    areas = np.array([a[1] * a[2], a[1] * a[2], a[0] * a[2], a[0] * a[2], a[0] * a[1],
                      a[0] * a[1]])
    share = np.bincount(face, minlength=6) / len(P)
    assert np.allclose(share, areas / areas.sum(), atol=0.03)


def test_volume_of_known_shapes() -> None:
    assert math.isclose(ELLIPSOID.volume_m3, 4 / 3 * math.pi * 0.035 * 0.03 * 0.02, rel_tol=1e-9)
    # eps -> small: a box of 8 a1 a2 a3; a cylinder of 2 pi a^2 a3
    assert math.isclose(Superquadric((0.03, 0.02, 0.01), (0.02, 0.02), (0, 0, 0)).volume_m3,
                        8 * 0.03 * 0.02 * 0.01, rel_tol=0.03)
    assert math.isclose(Superquadric((0.02, 0.02, 0.05), (0.02, 1.0), (0, 0, 0)).volume_m3,
                        2 * math.pi * 0.02**2 * 0.05, rel_tol=0.03)


@pytest.mark.parametrize("angles", [(0.3, 0.7, -1.2), (-2.5, 2.9, 0.4), (1.0, 0.0, 0.0),
                                    (0.4, math.pi, 0.0)])
def test_euler_zyz_round_trip(angles: tuple[float, float, float]) -> None:
    R = matrix_from_euler_zyz(angles)
    assert np.allclose(R, _rz(angles[0]) @ _ry(angles[1]) @ _rz(angles[2]))
    assert np.allclose(matrix_from_euler_zyz(euler_zyz_from_matrix(R)), R, atol=1e-12)
    sq = Superquadric((0.03, 0.02, 0.01), (0.5, 0.5), (0.1, 0.2, 0.3), angles)
    back = Superquadric.from_pose(sq.sizes, sq.exponents, sq.T_root_sq)
    assert np.allclose(back.T_root_sq, sq.T_root_sq, atol=1e-12)
    assert np.allclose(Superquadric.from_params(sq.params).T_root_sq, sq.T_root_sq)


def _rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def _ry(a: float) -> np.ndarray:
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _same_shape(fit: Superquadric, truth: Superquadric, tol_m: float) -> float:
    """Largest distance [m] of the truth's surface to the fitted surface (both ways)."""
    a, b = truth.sample_surface(300, seed=5), fit.sample_surface(300, seed=6)
    return max(float(fit.radial_distance(a).max()), float(truth.radial_distance(b).max()))


# Tolerances: measured (worst of seeds 0-4) and doubled; see docs/grasping.md.
@pytest.mark.parametrize(("sq", "prior", "tol_m"), [
    (BOX, "box", 0.003), (CYLINDER, "cylinder", 0.003), (ELLIPSOID, "blob", 0.002)])
def test_fit_recovers_a_full_cloud(sq: Superquadric, prior: str, tol_m: float) -> None:
    fit = fit_superquadric(sq.sample_surface(200, seed=3), prior)  # type: ignore[arg-type]
    assert fit.rms_radial_m < 1e-3
    assert fit.inlier_share > 0.97
    assert np.linalg.norm(np.subtract(fit.superquadric.center, sq.center)) < 0.002
    assert _same_shape(fit.superquadric, sq, tol_m) < tol_m
    assert fit.iterations > 0 and fit.time_s > 0 and fit.points_used == 100


def test_fit_without_prior_picks_the_right_kind() -> None:
    fit = fit_superquadric(CYLINDER.sample_surface(200, seed=4))
    assert fit.prior == "cylinder"
    assert {name.split(":")[0] for name, _ in fit.tried} == {"box", "cylinder", "blob"}
    assert _same_shape(fit.superquadric, CYLINDER, 0.004) < 0.004


@pytest.mark.parametrize(("sq", "prior"), [(BOX, "box"), (CYLINDER, "cylinder"),
                                           (ELLIPSOID, "blob")])
def test_fit_of_a_partial_noisy_cloud_puts_the_centre_behind_the_surface(
        sq: Superquadric, prior: str) -> None:
    P = _noisy(_visible(sq, sq.sample_surface(400, seed=7)), 0.003, seed=8)
    fit = fit_superquadric(P, prior, viewpoint=EYE)  # type: ignore[arg-type]
    err = np.linalg.norm(np.subtract(fit.superquadric.center, sq.center))
    # measured over seeds 7-10: centre <= 2.7 mm, surfaces <= 6.1 mm apart, rms <= 0.6 mm
    assert err < 0.006, err
    assert fit.rms_radial_m < 0.0015
    assert _same_shape(fit.superquadric, sq, 0.012) < 0.012


def test_nan_rows_are_dropped_and_counted() -> None:
    P = ELLIPSOID.sample_surface(60, seed=9)
    P[::10] = np.nan
    fit = fit_superquadric(P, "blob")
    assert fit.points_dropped == 6 and fit.points_finite == 54
    assert math.isfinite(fit.rms_radial_m)


@pytest.mark.parametrize(("points", "words"), [
    (np.zeros((5, 3)), "too few points"),
    (np.full((40, 3), np.nan), "too few points"),
    (np.zeros((40, 2)), r"shape \(N, 3\)"),
    (np.outer(np.linspace(0, 0.1, 40), [1.0, 2.0, 0.5]), "line"),
    (np.c_[np.random.default_rng(0).uniform(0, 0.05, (40, 2)), np.zeros(40)], "plane"),
    (np.ones((40, 3)), "one point"),
])
def test_bad_clouds_fail_clearly(points: np.ndarray, words: str) -> None:
    with pytest.raises(PointCloudError, match=words) as info:
        fit_superquadric(points)
    assert isinstance(info.value, PPSBTError)


def test_bad_superquadric_values_are_refused() -> None:
    with pytest.raises(PPSBTError, match="sizes"):
        Superquadric((0.0, 0.1, 0.1), (1, 1), (0, 0, 0))
    with pytest.raises(PPSBTError, match="exponents"):
        Superquadric((0.1, 0.1, 0.1), (0.0, 1), (0, 0, 0))
    with pytest.raises(PPSBTError, match="finite"):
        Superquadric((0.1, 0.1, 0.1), (1, 1), (0, math.nan, 0))
    with pytest.raises(PPSBTError, match="unknown shape prior"):
        fit_superquadric(ELLIPSOID.sample_surface(50), "sphere")  # type: ignore[arg-type]
