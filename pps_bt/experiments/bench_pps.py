"""``pps-bt bench pps``: cost of one PPS evaluation, both backends vs a per-pair loop.

Scenes: the two arms at random postures inside the URDF limits (pinocchio link poses,
computed beforehand) and 1, 15 or 100 spheres (human-part and object sized, random
valence and contactable flag) scattered up to 0.5 m around the arms. Timed per call, on
the same scenes and in turns for the two backends of :class:`PeripersonalSpace`
(``numba``, the default, compiled loops; ``numpy``, the vectorised reference):

* ``eval_S`` / ``eval_S_numpy``: one full :meth:`PeripersonalSpace.evaluate` (posing,
  every taxel against every stimulus, modulation, max per taxel, aggregation into PPS
  points);
* ``pose`` / ``pose_numpy``: placing the 58 taxels from the link poses;
* ``aggregation`` / ``aggregation_numpy``: Eq. 3.3 alone on 15-stimulus activations;
* ``link_poses``: pinocchio forward kinematics of the four skin links, for reference;
* ``stimulus_build``: constructing one validated :class:`Stimulus`;
* ``tactile_points``: super-contacts from three pressed taxels (posing included).

Times are this process's CPU time per call (the machine is shared; time given to other
processes does not count), ``*_wall_us`` the wall-clock equivalent; the config records
the load average at the start and end of the run.

The baseline is the same computation written the straightforward way, a Python loop
over taxels and taxel × stimulus pairs (:func:`loop_evaluate`), on the same inputs in the
same process, reading the same activation table; ``numba_vs_loop_S_x``,
``numba_vs_numpy_S_x`` and ``numpy_vs_loop_S_x`` are the ratios of the times. The loop
is also a reference the tests hold both backends to.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pps_bt.pps.aggregation import aggregate
from pps_bt.pps.compiled import CompiledPPS
from pps_bt.pps.link_poses import LinkKinematics
from pps_bt.pps.peripersonal_space import DEFAULT_BACKEND, PeripersonalSpace, PPSState
from pps_bt.pps.receptive_field import SKIN_PLANE_TOL_M, ReceptiveField
from pps_bt.pps.skin_layout import SkinLayout
from pps_bt.pps.stimulus import Stimulus
from pps_bt.robot import BodyPart, Side, arm_joint_names, joint_limits

__all__ = ["GOAL_EVAL_15_US", "loop_evaluate", "random_scene", "run"]

GOAL_EVAL_15_US = 100.0
STIMULUS_COUNTS = (1, 15, 100)


def loop_evaluate(
    T_root_link: Mapping[str, np.ndarray],
    stimuli: Sequence[Stimulus],
    rf: ReceptiveField,
    threshold: float = 0.2,
    layout: SkinLayout | None = None,
) -> tuple[list[float], list[tuple[Side, BodyPart, list[float], list[float], float]]]:
    """PPS written as plain loops: the benchmark's baseline and the tests' reference.

    Returns:
        ``(taxel_activation, points)``: the (N,) modulated activation of every taxel and,
        per body part above ``threshold``, ``(side, part, P_C, n_C, a_PPS)``.
    """
    layout = layout or SkinLayout.default()
    scale, offset = rf.table_scale, rf.table_offset
    reach = max(rf.distance_range_m[1] - rf.distance_range_m[0], 0.0) + 1.0
    table = rf.lookup(np.arange(int(reach * scale + offset) + 2, dtype=float)).tolist()
    last = len(table) - 1
    tan_a, h = math.tan(rf.half_angle_rad), rf.apex_offset_m
    poses = {link: np.asarray(T_root_link[link]).tolist() for link in layout.links}
    spheres = [(s.p_root.tolist(), s.radius, s.valence, s.contactable) for s in stimuli]
    acts: list[float] = []
    posed: list[tuple[list[float], list[float]]] = []
    for taxel in layout.taxels:
        T = poses[taxel.link]
        pl, nl = taxel.p_link.tolist(), taxel.n_link.tolist()
        p = [sum(T[i][j] * pl[j] for j in range(3)) + T[i][3] for i in range(3)]
        n = [sum(T[i][j] * nl[j] for j in range(3)) for i in range(3)]
        posed.append((p, n))
        best = 0.0
        for c, radius, theta, contactable in spheres:
            diff = [c[i] - p[i] for i in range(3)]
            z = sum(n[i] * diff[i] for i in range(3))
            lateral_sq = max(sum(x * x for x in diff) - z * z, 0.0)
            zr = z - radius
            reach = (zr + h) * tan_a
            if reach < 0.0 or lateral_sq > reach * reach:
                continue
            dist = math.copysign(math.sqrt(lateral_sq + zr * zr), zr + SKIN_PLANE_TOL_M)
            u = min(max(dist * scale + offset, 0.0), last)
            a = table[int(u)]
            a = min(a, a * (1 + theta)) if contactable else max(a, a * (1 + theta))
            best = max(best, min(a, 1.0))
        acts.append(best)
    points = []
    for k, (side, part) in enumerate(layout.parts):
        members = [i for i in range(len(layout))
                   if layout.part_index[i] == k and acts[i] > threshold]
        if not members:
            continue
        total = sum(acts[i] for i in members)
        P = [sum(acts[i] * posed[i][0][j] for i in members) / total for j in range(3)]
        N = [sum(acts[i] * posed[i][1][j] for i in members) for j in range(3)]
        norm = math.sqrt(sum(x * x for x in N))
        N = [x / norm for x in N]
        points.append((side, part, P, N, max(acts[i] for i in members)))
    return acts, points


def random_scene(rng: np.random.Generator, kin: LinkKinematics, n_stimuli: int
                 ) -> tuple[dict[str, np.ndarray], list[Stimulus]]:
    """Link poses at a random posture of both arms and ``n_stimuli`` spheres near them."""
    limits = joint_limits()
    q = {}
    for side in ("right", "left"):
        for joint in arm_joint_names(side, with_torso=side == "right"):
            lo, hi = limits[joint]
            q[joint] = rng.uniform(lo, hi)
    T = kin.poses(q)
    anchors = np.array([T[name][:3, 3] for name in kin.links])
    stimuli = []
    for k in range(n_stimuli):
        centre = anchors[rng.integers(len(anchors))] + rng.normal(0.0, 0.2, 3)
        radius = float(rng.choice([0.0, 0.035, 0.05, 0.1]))
        stimuli.append(Stimulus(f"s{k}", centre, radius, float(rng.uniform(-1, 1)),
                                bool(rng.integers(2))))
    return T, stimuli


def _per_call_us(fn: Callable[[], object], calls: int, batches: int,
                 clock: Callable[[], float] = time.process_time) -> tuple[float, float]:
    """(median, best) time per call [µs] over ``batches`` batches of ``calls`` calls.

    The default clock is this process's CPU time, so time the scheduler gives to other
    processes on a shared machine is not counted (contention for caches still is).
    """
    times = []
    for _ in range(batches):
        start = clock()
        for _ in range(calls):
            fn()
        times.append((clock() - start) / calls * 1e6)
    return statistics.median(times), min(times)


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Benchmark entry point (see the module docstring)."""
    load_start = os.getloadavg()[0]
    rng = np.random.default_rng(seed)
    kin = LinkKinematics()
    fast = PeripersonalSpace(backend="numba")
    ref = PeripersonalSpace(backend="numpy")
    scenes = trials or (4 if quick else 16)
    calls = 200 if quick else 1000
    per_scene = calls // scenes + 1
    loop_calls = {1: 20, 15: 5, 100: 1} if quick else {1: 100, 15: 20, 100: 4}
    metrics: dict[str, float] = {}
    baseline: dict[str, float] = {}
    error_vs_loop = 0.0
    error_backends = 0.0
    for S in STIMULUS_COUNTS:
        times: dict[str, list[float]] = {k: [] for k in (
            "numba", "numba_best", "numba_wall", "numpy", "numpy_best", "numpy_wall", "loop")}
        for _ in range(scenes):
            T, stimuli = random_scene(rng, kin, S)
            a, b = fast.evaluate(T, stimuli), ref.evaluate(T, stimuli)
            acts, _ = loop_evaluate(T, stimuli, fast.rf, fast.threshold)
            error_vs_loop = max(error_vs_loop, float(np.abs(a.taxel_activation - acts).max()),
                                float(np.abs(b.taxel_activation - acts).max()))
            error_backends = max(error_backends, _state_difference(a, b))
            # the backends take turns on the same scene, so load changes hit both alike
            for name, pps in (("numba", fast), ("numpy", ref)):
                def call(pps: PeripersonalSpace = pps, T: Mapping[str, np.ndarray] = T,
                         st: list[Stimulus] = stimuli) -> object:
                    return pps.evaluate(T, st)

                med, top = _per_call_us(call, per_scene, 5)
                times[name].append(med)
                times[f"{name}_best"].append(top)
                times[f"{name}_wall"].append(
                    _per_call_us(call, per_scene, 3, time.perf_counter)[0])

            def loop_call(T: Mapping[str, np.ndarray] = T, st: list[Stimulus] = stimuli
                          ) -> object:
                return loop_evaluate(T, st, fast.rf)

            times["loop"].append(_per_call_us(loop_call, loop_calls[S], 1)[0])
        metrics[f"eval_{S}_us"] = statistics.median(times["numba"])
        metrics[f"eval_{S}_best_us"] = min(times["numba_best"])
        metrics[f"eval_{S}_wall_us"] = statistics.median(times["numba_wall"])
        metrics[f"eval_{S}_numpy_us"] = statistics.median(times["numpy"])
        metrics[f"eval_{S}_numpy_best_us"] = min(times["numpy_best"])
        metrics[f"eval_{S}_numpy_wall_us"] = statistics.median(times["numpy_wall"])
        baseline[f"loop_eval_{S}_us"] = statistics.median(times["loop"])
        metrics[f"numba_vs_numpy_{S}_x"] = metrics[f"eval_{S}_numpy_us"] / metrics[f"eval_{S}_us"]
        metrics[f"numba_vs_loop_{S}_x"] = baseline[f"loop_eval_{S}_us"] / metrics[f"eval_{S}_us"]
        metrics[f"numpy_vs_loop_{S}_x"] = (baseline[f"loop_eval_{S}_us"]
                                           / metrics[f"eval_{S}_numpy_us"])
    T, stimuli = random_scene(rng, kin, 15)
    skin = ref.pose(T)
    state = ref.evaluate_skin(skin, stimuli)
    compiled = CompiledPPS(fast.rf, fast.layout, fast.threshold)
    metrics["pose_us"], _ = _per_call_us(lambda: fast.pose(T), calls, 5)
    metrics["pose_numpy_us"], _ = _per_call_us(lambda: ref.pose(T), calls, 5)
    metrics["aggregation_us"], _ = _per_call_us(
        lambda: compiled.aggregate(skin, state.taxel_activation), calls, 5)
    metrics["aggregation_numpy_us"], _ = _per_call_us(
        lambda: aggregate(skin, state.taxel_activation, ref.threshold), calls, 5)
    metrics["numba_vs_numpy_aggregation_x"] = (metrics["aggregation_numpy_us"]
                                               / metrics["aggregation_us"])
    metrics["link_poses_us"], _ = _per_call_us(lambda: kin.poses(np.zeros(kin.nq)), calls, 5)
    centre = stimuli[0].p_root
    metrics["stimulus_build_us"], _ = _per_call_us(
        lambda: Stimulus("partner/head", centre, 0.1, 0.5, False), calls, 5)
    pressed = {"r_forearm_skin_0": 0.4, "r_forearm_skin_1": 0.7, "l_palm_2": 0.3}
    metrics["tactile_points_us"], _ = _per_call_us(lambda: fast.tactile_points(T, pressed),
                                                   calls, 5)
    # largest activation difference vs the loop (either backend), and between the
    # backends (activations, pair activations, skin, points), in percentage points
    metrics["max_abs_error_vs_loop_pct"] = 100.0 * error_vs_loop
    metrics["max_abs_diff_numba_vs_numpy_pct"] = 100.0 * error_backends
    metrics["goal_eval_15_met_count"] = float(metrics["eval_15_us"] <= GOAL_EVAL_15_US)
    from pps_bt import kernels

    return {
        "bench": "pps",
        "metrics": metrics,
        "baseline": baseline,
        "config": {
            "taxels": len(fast.layout),
            "stimulus_counts": list(STIMULUS_COUNTS),
            "scenes_per_count": scenes,
            "calls_per_scene": per_scene,
            "goal_eval_15_us": GOAL_EVAL_15_US,
            "default_backend": DEFAULT_BACKEND,
            "metrics_backend": "eval_*_us, pose_us, aggregation_us: numba (the default); "
                               "*_numpy_*: the NumPy reference; baseline: per-pair Python loop",
            "numba_version": numba_version(),
            "numba_cache_dir": kernels.cache_dir(),
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "load_average_1min_start_end": [round(load_start, 2), round(os.getloadavg()[0], 2)],
            "cpu_count": os.cpu_count(),
            "quick": quick,
            "seed": seed,
            "timer": "process CPU time (time.process_time), median of 5 batches per scene, "
                     "median over scenes; *_wall_us: the same with time.perf_counter",
        },
    }


def numba_version() -> str:
    """Installed numba version (for the benchmark's config)."""
    import numba

    return str(numba.__version__)


def _state_difference(a: PPSState, b: PPSState) -> float:
    """Largest absolute difference between two states' arrays and points (inf if their
    points are not for the same body parts)."""
    if [(p.side, p.part) for p in a.points] != [(p.side, p.part) for p in b.points]:
        return math.inf
    diffs = [float(np.abs(a.taxel_activation - b.taxel_activation).max()),
             float(np.abs(a.skin.features - b.skin.features).max())]
    if a.pair_activation.size:
        diffs.append(float(np.abs(a.pair_activation - b.pair_activation).max()))
    for p, q in zip(a.points, b.points, strict=True):
        diffs += [float(np.abs(p.p_root - q.p_root).max()),
                  float(np.abs(p.n_root - q.n_root).max()), abs(p.activation - q.activation)]
    return max(diffs)
