"""``pps-bt bench grasp``: superquadric fits and grasp poses on the five props.

Each trial puts one prop (octopus, duck, bottle, ladybug, box; its primitives from
:func:`pps_bt.sim.props.build_prop`, the world's own geometry) upright on Table 2 at a
seeded random position in the world's prop region and a random yaw, and samples its true
surface (the union of its primitives, ~2000 points, area-weighted):

* ``full``: every surface point (the cloud of the true geometry);
* ``partial``: what the robot's left eye sees: the points whose normal faces the eye and
  that are nearest in their one-pixel ray bin (f = 257 px, so the prop's own parts occlude
  each other), moved along the ray by depth noise of σ = 3 mm × z² (z [m], the depth
  camera's model).

On each cloud, completed as the grasp skill completes it (:func:`complete_cloud`: the
table's points dropped, the footprint on Table 2's top added and, for partial clouds, the
hidden side mirrored from the eye), :func:`fit_superquadric` runs with no prior (box,
cylinder and blob tried, the best kept) and
:func:`grasp_candidates` on the fitted superquadric with Table 2's top, both hands and
the default reach test. Per prop and cloud:

* ``fit_err_mm``: RMS radial distance of the *true* surface (all of it, seen or not) to the
  fitted superquadric (how well the model stands for the object);
* ``fit_rms_mm``: the fit's own quality, RMS radial distance of the cloud to the surface;
* ``centre_err_mm``: distance of the fitted centre to the prop's bounding-box centre;
* ``fit_ms``: time of one fit; ``grasp_ms``: one grasp-pose search (goal: 100 ms);
* ``grasp_found_pct``: trials with at least one feasible candidate.

The baseline is the plain superquadric-model recipe on the same clouds as seen: the
ellipsoid alone (``blob`` prior, one fit, ``viewpoint`` = the eye for partial clouds), no
completion. Times are wall-clock on this
machine; the config records the load average.

**Sim trials** (:func:`pps_bt.experiments.grasp_trial.pick_trial`): the skills pick the prop
from Table 2 of the simulated world (seeded pose and yaw, both arms) and place it 8 cm
across the table, from the cloud perception tracks (``perceived``: the object stage on the
left eye's rendered depth; in ``metrics``) and from the true geometry (``true``; in
``baseline``), or (odd trials) into the basket; the skills see the prop in the hand after
the lift and over the place (eyes: its catalogue colour in the rendered depth near the
hand; true: its surface at its pose) and check at the end that it stayed, and a place
they report failed is tried once more from a fresh pick. Per prop:
``sim_<prop>_<cloud>_grasp_success_pct`` (ground truth: after the
10 cm lift and 1 s hold the prop has risen over 7 cm and its centre lies within half its
largest dimension plus 5 cm of the palm), ``..._verdict_correct_pct`` (the skill's
held / not held matches the ground truth),
``..._place_success_pct`` (of all trials: the prop rests upright within 4 cm of the spot,
the hand away; in the basket: inside its walls, below the rim, the hand away),
``..._place_table_success_pct`` and ``..._place_basket_success_pct`` (of the trials of
that target), ``..._place_verdict_correct_pct`` (of the trials that placed: the place
skill's success matches the ground truth), each share with its 95 % Wilson interval
(``..._lo_pct``, ``..._hi_pct``),
``..._reach_s`` (backend time of the pre-grasp and grasp reaches),
``..._grasp_s`` (the whole grasp skill). ``--quick``: one trial of the box per cloud;
otherwise ``trials`` per prop with the perceived cloud and ``max(1, trials // 5)`` with the
true one. They run as ``grasp`` trials of the campaigns runner
(:func:`pps_bt.campaigns.run_trials`) on the machine's CPUs, one world per worker
and prop; a trial that crashes or hangs counts as failed (``..._crashed_count``). The
config's ``sim_failures`` says why each failed trial failed.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from pps_bt.campaigns.stats import wilson_pct
from pps_bt.experiments.prop_cloud import SURFACE_POINTS, prop_cloud
from pps_bt.grasping import (
    Superquadric,
    complete_cloud,
    default_reach,
    fit_superquadric,
    grasp_candidates,
)
from pps_bt.sim.arena import TABLE_TOP_Z
from pps_bt.sim.icub import EYE_CAMERAS
from pps_bt.sim.props import PROPS

__all__ = ["GOAL_GRASP_MS", "prop_cloud", "run"]

GOAL_GRASP_MS = 100.0
_REGION = {"x": (-0.42, -0.29), "y": (-0.05, 0.24)}  # the world's prop region on Table 2
_F_PX = 257.3  # the eyes' focal length [px]
_DEPTH_NOISE = 0.003  # sigma per z^2 [m / m^2]
_SURFACE_POINTS = SURFACE_POINTS


def _seen(P: np.ndarray, N: np.ndarray, eye: np.ndarray, rng: np.random.Generator
          ) -> np.ndarray:
    """The points one eye sees (facing it, nearest in their pixel), with depth noise."""
    ray = P - eye
    rng_m = np.linalg.norm(ray, axis=1)
    facing = np.einsum("ij,ij->i", N, -ray) > 0
    u = ray / rng_m[:, None]
    az = np.floor(np.arctan2(u[:, 1], -u[:, 0]) * _F_PX).astype(int)
    el = np.floor(np.arcsin(np.clip(u[:, 2], -1, 1)) * _F_PX).astype(int)
    keep = np.zeros(len(P), dtype=bool)
    nearest: dict[tuple[int, int], float] = {}
    for i in np.flatnonzero(facing):
        key = (int(az[i]), int(el[i]))
        nearest[key] = min(nearest.get(key, math.inf), float(rng_m[i]))
    for i in np.flatnonzero(facing):
        keep[i] = rng_m[i] <= nearest[(int(az[i]), int(el[i]))] + 0.003
    d = rng_m[keep]
    noisy = d + rng.normal(0.0, 1.0, len(d)) * _DEPTH_NOISE * d**2
    return np.asarray(eye + u[keep] * noisy[:, None])


def _pose(name: str, rng: np.random.Generator) -> np.ndarray:
    yaw = rng.uniform(-math.pi, math.pi)
    T = np.eye(4)
    T[:3, :3] = np.array([[math.cos(yaw), -math.sin(yaw), 0.0],
                          [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    T[:3, 3] = (rng.uniform(*_REGION["x"]), rng.uniform(*_REGION["y"]),
                TABLE_TOP_Z + PROPS[name].dimensions[2] / 2 + 0.002)
    return T


def _rms_mm(sq: Superquadric, P: np.ndarray) -> float:
    d = sq.radial_distance(P)
    return float(np.sqrt(np.mean(d**2)) * 1e3)


def _share(out: dict[str, float], key: str, hits: list[bool]) -> None:
    """``key_pct`` and its Wilson interval ``key_lo_pct``, ``key_hi_pct``."""
    n, k = len(hits), int(sum(hits))
    lo, hi = wilson_pct(k, n)
    stem = key.removesuffix("_pct")
    out[key] = 100.0 * k / n if n else math.nan
    out[f"{stem}_lo_pct"] = lo
    out[f"{stem}_hi_pct"] = hi


def _outcome_shares(out: dict[str, float], stem: str, rs: list[Any]) -> None:
    """The grasp, verdict, place and place-verdict shares of the trial results ``rs``,
    as ``stem_..._pct`` with their intervals (see :func:`_share`)."""
    _share(out, f"{stem}_grasp_success_pct", [r.subtasks.get("Grasp") == "success"
                                               for r in rs])
    _share(out, f"{stem}_verdict_correct_pct", [bool(r.data.get("verdict_correct"))
                                                 for r in rs])
    _share(out, f"{stem}_place_success_pct", [r.subtasks.get("Place") == "success"
                                               for r in rs])
    _share(out, f"{stem}_place_verdict_correct_pct",
           [(r.data.get("place_status") == "succeeded") == (r.subtasks.get("Place") == "success")
            for r in rs if r.data.get("place_status") is not None])


def _sim_trials(props: tuple[str, ...], trials: int, seed: int, true_trials: int,
                workers: int | None = None) -> tuple[dict[str, float], list[str]]:
    """Pick-and-place trials of the skills in the simulated world (see the docstring), run
    as ``grasp`` trials of :func:`pps_bt.campaigns.run_trials` on ``workers`` processes
    (default: the CPUs this process may use); every trial resets its world from its seed,
    so the figures do not depend on how the trials are shared out. Trial k of a prop
    places on the table for even k, into the basket for odd k. Returns the figures and
    one line per failed trial (``prop cloud seed target: why``)."""
    from pps_bt.campaigns import Trial, run_trials

    todo = [Trial("grasp", seed * 1000 + k, {"prop": name, "cloud": cloud,
                                             "target": "basket" if k % 2 else "table"},
                  time_limit_s=900.0)
            for name in props for cloud, n in (("perceived", trials), ("true", true_trials))
            for k in range(n)]
    results = run_trials(todo, workers=workers, desc="grasp trials")
    out: dict[str, float] = {}
    rows: dict[str, list[Any]] = {}
    failures = [f"{r.trial.params['prop']} {r.trial.params['cloud']} {r.trial.seed} "
                f"{r.trial.params['target']}: {r.failure or r.status}"
                for r in results if not r.success]
    for r in results:
        rows.setdefault(f"{r.trial.params['prop']}_{r.trial.params['cloud']}", []).append(r)
    for key, rs in rows.items():
        _outcome_shares(out, f"sim_{key}", rs)
        for target in ("table", "basket"):
            _share(out, f"sim_{key}_place_{target}_success_pct",
                   [r.subtasks.get("Place") == "success" for r in rs
                    if r.trial.params["target"] == target])
        out[f"sim_{key}_reach_s"] = float(np.nanmean([r.metrics.get("reach_s", np.nan)
                                                      for r in rs]))
        out[f"sim_{key}_grasp_s"] = float(np.nanmean([r.metrics.get("grasp_s", np.nan)
                                                      for r in rs]))
        out[f"sim_{key}_trials_count"] = float(len(rs))
        out[f"sim_{key}_crashed_count"] = float(sum(r.status != "ok" for r in rs))
    for cloud in ("true", "perceived"):
        picked = [r for k, rs in rows.items() if k.endswith(f"_{cloud}") for r in rs]
        if not picked:
            continue
        _outcome_shares(out, f"sim_all_{cloud}", picked)
    return out, failures


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; see the module docstring. ``trials``: per prop, both the fit
    trials and the sim trials of the perceived cloud (those of the true geometry: a fifth
    of it); default 50."""
    n_trials = trials if trials is not None else (2 if quick else 50)
    eye = np.asarray(next(c for c in EYE_CAMERAS if c.name == "left_eye").p_root_at_zero)
    load0 = os.getloadavg()[0]
    default_reach("right")
    default_reach("left")  # built once per process (FK samples), not timed
    rng = np.random.default_rng(seed)
    rows: dict[str, dict[str, list[float]]] = {}
    for name in PROPS:
        for _ in range(n_trials):
            T = _pose(name, rng)
            P_prop, N_prop = prop_cloud(name, rng)
            P_true = P_prop @ T[:3, :3].T + T[:3, 3]
            N_true = N_prop @ T[:3, :3].T
            clouds = {"full": (P_true, None),
                      "partial": (_seen(P_true, N_true, eye, rng), eye)}
            for cloud, (P, view) in clouds.items():
                for variant, prior in (("", None), ("blob_", "blob")):
                    if variant:  # the baseline: the plain recipe on the cloud as seen
                        fit = fit_superquadric(P, prior, viewpoint=view,  # type: ignore[arg-type]
                                               seed=int(rng.integers(1 << 30)))
                    else:  # what the grasp skill fits: the cloud completed on the table
                        Q = complete_cloud(P, table_z_m=TABLE_TOP_Z, viewpoint=view).points
                        fit = fit_superquadric(Q, seed=int(rng.integers(1 << 30)))
                    sq = fit.superquadric
                    key = f"{variant}{name}_{cloud}"
                    r = rows.setdefault(key, {})
                    r.setdefault("fit_err_mm", []).append(_rms_mm(sq, P_true))
                    r.setdefault("fit_rms_mm", []).append(fit.rms_radial_m * 1e3)
                    r.setdefault("centre_err_mm", []).append(
                        float(np.linalg.norm(np.subtract(sq.center, T[:3, 3])) * 1e3))
                    r.setdefault("fit_ms", []).append(fit.time_s * 1e3)
                    r.setdefault("points_count", []).append(float(len(P)))
                    if variant:
                        continue
                    gs = grasp_candidates(sq, table_z_m=TABLE_TOP_Z)
                    r.setdefault("grasp_ms", []).append(gs.time_s * 1e3)
                    r.setdefault("grasp_found_pct", []).append(100.0 * (gs.best is not None))
    metrics: dict[str, float] = {}
    baseline: dict[str, float] = {}
    for key, r in rows.items():
        out = baseline if key.startswith("blob_") else metrics
        for m, values in r.items():
            out[f"{key}_{m}".replace("_mm", "_mean_mm") if m.endswith("_mm") else f"{key}_{m}"] \
                = float(np.mean(values))
            if m in ("fit_err_mm", "fit_ms", "grasp_ms"):
                stem = m.rsplit("_", 1)[0]
                unit = m.rsplit("_", 1)[1]
                out[f"{key}_{stem}_p95_{unit}"] = float(np.percentile(values, 95))
    for cloud in ("full", "partial"):
        for m in ("fit_err_mean_mm", "fit_ms", "grasp_ms"):
            vals = [metrics[f"{n}_{cloud}_{m}"] for n in PROPS]
            metrics[f"all_{cloud}_{m}"] = float(np.mean(vals))
        bvals = [baseline[f"blob_{n}_{cloud}_fit_err_mean_mm"] for n in PROPS]
        baseline[f"blob_all_{cloud}_fit_err_mean_mm"] = float(np.mean(bvals))
    grasp_all = [v for k, r in rows.items() for v in r.get("grasp_ms", [])]
    metrics["grasp_p95_ms"] = float(np.percentile(grasp_all, 95))
    metrics["grasp_goal_ms"] = GOAL_GRASP_MS
    sim_props = ("box",) if quick else tuple(PROPS)
    sim_trials = 1 if quick else n_trials
    true_trials = 1 if quick else max(1, n_trials // 5)
    sim, failures = _sim_trials(sim_props, sim_trials, seed, true_trials)
    for key, value in sim.items():
        (baseline if "_true_" in key else metrics)[key] = value
    return {
        "bench": "grasp",
        "metrics": metrics,
        "baseline": baseline,
        "config": {
            "quick": quick,
            "seed": seed,
            "trials_per_prop": n_trials,
            "props": list(PROPS),
            "eye_root_m": eye.tolist(),
            "depth_noise_sigma": "0.003 m * z^2",
            "surface_points": _SURFACE_POINTS,
            "table_top_z_m": TABLE_TOP_Z,
            "sim_props": list(sim_props),
            "sim_trials_per_prop_perceived": sim_trials,
            "sim_trials_per_prop_true": true_trials,
            "sim_failures": failures,
            "load_average_start": load0,
            "load_average_end": os.getloadavg()[0],
            "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        },
    }
