"""Surface points of a prop's true geometry: the union of its MJCF primitives.

The clouds the grasp benchmark and the skills' trials give as the "true geometry"
baseline (:func:`prop_cloud`), sampled area-weighted from the primitives that
:func:`pps_bt.sim.props.build_prop` gives the world, with the points that lie inside
another primitive dropped.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pps_bt.sim.props import PROPS, build_prop

__all__ = ["SURFACE_POINTS", "prop_cloud"]

SURFACE_POINTS = 2000
"""Points :func:`prop_cloud` samples by default."""
_SURFACE_POINTS = SURFACE_POINTS


def _geoms(name: str) -> list[dict[str, Any]]:
    out = []
    for g in build_prop(PROPS[name]).find_all("geom"):
        out.append({"type": g.type, "size": np.asarray(g.size, dtype=float),
                    "pos": np.zeros(3) if g.pos is None else np.asarray(g.pos, dtype=float),
                    "fromto": None if g.fromto is None else np.asarray(g.fromto, dtype=float)})
    return out


def _sample_geom(g: dict[str, Any], n: int, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``n`` surface points and outward normals of one primitive, prop frame [m]."""
    t = g["type"]
    if t in ("ellipsoid", "sphere"):
        a = g["size"] if t == "ellipsoid" else np.repeat(g["size"][0], 3)
        u = rng.normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        nrm = u / a
        return g["pos"] + u * a, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    if t == "box":
        h = g["size"]
        areas = np.array([h[1] * h[2], h[0] * h[2], h[0] * h[1]]).repeat(2)
        face = rng.choice(6, size=n, p=areas / areas.sum())
        axis, sign = face // 2, np.where(face % 2 == 0, -1.0, 1.0)
        p = rng.uniform(-1, 1, (n, 3)) * h
        p[np.arange(n), axis] = sign * h[axis]
        nrm = np.zeros((n, 3))
        nrm[np.arange(n), axis] = sign
        return g["pos"] + p, nrm
    if t == "cylinder":
        r, hh = g["size"][0], g["size"][1]
        side, cap = 2 * math.pi * r * 2 * hh, math.pi * r * r
        kind = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
        phi = rng.uniform(0, 2 * math.pi, n)
        rad = np.where(kind == 0, r, r * np.sqrt(rng.random(n)))
        z = np.where(kind == 0, rng.uniform(-hh, hh, n), np.where(kind == 1, hh, -hh))
        p = np.stack([rad * np.cos(phi), rad * np.sin(phi), z], axis=1)
        nrm = np.where((kind == 0)[:, None],
                       np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1),
                       np.stack([np.zeros(n), np.zeros(n), np.where(kind == 1, 1.0, -1.0)],
                                axis=1))
        return g["pos"] + p, nrm
    # capsule: points on the sphere around a random point of the segment (close enough to
    # area-uniform for a short capsule), kept where they lie on the capsule's surface
    a, b = g["fromto"][:3], g["fromto"][3:]
    r = g["size"][0]
    s = rng.random(n)[:, None]
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return a + s * (b - a) + r * u, u


def _inside(g: dict[str, Any], p: np.ndarray, shrink: float = 1e-4) -> np.ndarray:
    """Whether points lie strictly inside a primitive (``shrink`` [m] in from its skin)."""
    t = g["type"]
    if t in ("ellipsoid", "sphere"):
        a = g["size"] if t == "ellipsoid" else np.repeat(g["size"][0], 3)
        return np.asarray(np.sum(((p - g["pos"]) / (a - shrink)) ** 2, axis=1) < 1.0)
    if t == "box":
        return np.asarray(np.all(np.abs(p - g["pos"]) < g["size"] - shrink, axis=1))
    if t == "cylinder":
        q = p - g["pos"]
        r, hh = g["size"][0], g["size"][1]
        radial = np.hypot(q[:, 0], q[:, 1]) < r - shrink
        return np.asarray(radial & (np.abs(q[:, 2]) < hh - shrink))
    a, b = g["fromto"][:3], g["fromto"][3:]
    ab = b - a
    s = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.asarray(np.linalg.norm(p - (a + s[:, None] * ab), axis=1) < g["size"][0] - shrink)


def prop_cloud(name: str, rng: np.random.Generator, n: int = _SURFACE_POINTS
               ) -> tuple[np.ndarray, np.ndarray]:
    """Surface points and normals (prop frame [m]) of the union of a prop's primitives."""
    geoms = _geoms(name)
    # oversample each primitive by its rough area, then drop what lies inside another one
    sizes = [float(np.prod(np.sort(np.r_[g["size"], g["size"], g["size"]][:3])[1:]))
             if g["type"] != "capsule" else
             float(g["size"][0] * np.linalg.norm(g["fromto"][3:] - g["fromto"][:3]) * 2)
             for g in geoms]
    w = np.asarray(sizes) / np.sum(sizes)
    pts, nrm = [], []
    for k, g in enumerate(geoms):
        p, q = _sample_geom(g, max(20, int(1.6 * n * w[k])), rng)
        keep = np.ones(len(p), dtype=bool)
        for j, other in enumerate(geoms):
            if j != k:
                keep &= ~_inside(other, p)
        pts.append(p[keep])
        nrm.append(q[keep])
    P, N = np.concatenate(pts), np.concatenate(nrm)
    pick = rng.choice(len(P), size=min(n, len(P)), replace=False)
    return P[pick], N[pick]
