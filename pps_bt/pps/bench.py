"""``pps-bt bench pps``: cost of one PPS evaluation, vectorised vs a per-pair loop.

Scenes: the two arms at random postures inside the URDF limits (pinocchio link poses,
computed beforehand) and 1, 15 or 100 spheres (human-part and object sized, random
valence and contactable flag) scattered up to 0.5 m around the arms. Timed per call:

* ``pose``: placing the 58 taxels from the link poses;
* ``eval_S``: one full :meth:`PeripersonalSpace.evaluate` (posing, every taxel against
  every stimulus, modulation, max per taxel, aggregation into PPS points);
* ``aggregation``: Eq. 3.3 alone on the 15-stimulus activations;
* ``link_poses``: pinocchio forward kinematics of the four skin links, for reference;
* ``stimulus_build``: constructing one validated :class:`Stimulus`;
* ``tactile_points``: super-contacts from three pressed taxels (posing included).

Times are this process's CPU time per call (the machine is shared; time given to other
processes does not count), ``eval_S_wall_us`` the wall-clock equivalent.

The baseline is the same computation written the straightforward way, a Python loop
over taxels and taxel × stimulus pairs (:func:`loop_evaluate`), on the same inputs in the
same process, reading the same activation table; ``speedup_S_x`` is their ratio. The
loop is also the reference the tests hold the vectorised evaluator to.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pps_bt.pps.aggregation import aggregate
from pps_bt.pps.link_poses import LinkKinematics
from pps_bt.pps.peripersonal_space import PeripersonalSpace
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
    table = rf._table_1d.tolist()
    scale, offset, last = rf.table_scale, rf.table_offset, len(table) - 1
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
    rng = np.random.default_rng(seed)
    kin = LinkKinematics()
    pps = PeripersonalSpace()
    scenes = trials or (4 if quick else 16)
    calls = 200 if quick else 1000
    loop_calls = {1: 20, 15: 5, 100: 1} if quick else {1: 100, 15: 20, 100: 4}
    metrics: dict[str, float] = {}
    baseline: dict[str, float] = {}
    worst_error = 0.0
    for S in STIMULUS_COUNTS:
        fast: list[float] = []
        loop: list[float] = []
        best: list[float] = []
        wall: list[float] = []
        for _ in range(scenes):
            T, stimuli = random_scene(rng, kin, S)
            state = pps.evaluate(T, stimuli)
            acts, _ = loop_evaluate(T, stimuli, pps.rf, pps.threshold)
            worst_error = max(worst_error, float(np.abs(state.taxel_activation - acts).max()))
            def fast_call(T: Mapping[str, np.ndarray] = T, st: list[Stimulus] = stimuli
                          ) -> object:
                return pps.evaluate(T, st)

            def loop_call(T: Mapping[str, np.ndarray] = T, st: list[Stimulus] = stimuli
                          ) -> object:
                return loop_evaluate(T, st, pps.rf)

            med, top = _per_call_us(fast_call, calls // scenes + 1, 5)
            fast.append(med)
            best.append(top)
            wall.append(_per_call_us(fast_call, calls // scenes + 1, 3, time.perf_counter)[0])
            lmed, _ = _per_call_us(loop_call, loop_calls[S], 1)
            loop.append(lmed)
        metrics[f"eval_{S}_us"] = statistics.median(fast)
        metrics[f"eval_{S}_best_us"] = min(best)
        metrics[f"eval_{S}_wall_us"] = statistics.median(wall)
        baseline[f"loop_eval_{S}_us"] = statistics.median(loop)
        metrics[f"speedup_{S}_x"] = baseline[f"loop_eval_{S}_us"] / metrics[f"eval_{S}_us"]
    T, stimuli = random_scene(rng, kin, 15)
    skin = pps.pose(T)
    state = pps.evaluate_skin(skin, stimuli)
    metrics["pose_us"], _ = _per_call_us(lambda: pps.pose(T), calls, 5)
    metrics["aggregation_us"], _ = _per_call_us(
        lambda: aggregate(skin, state.taxel_activation, pps.threshold), calls, 5)
    metrics["link_poses_us"], _ = _per_call_us(lambda: kin.poses(np.zeros(kin.nq)), calls, 5)
    centre = stimuli[0].p_root
    metrics["stimulus_build_us"], _ = _per_call_us(
        lambda: Stimulus("partner/head", centre, 0.1, 0.5, False), calls, 5)
    pressed = {"r_forearm_skin_0": 0.4, "r_forearm_skin_1": 0.7, "l_palm_2": 0.3}
    metrics["tactile_points_us"], _ = _per_call_us(lambda: pps.tactile_points(T, pressed),
                                                   calls, 5)
    # largest activation difference vs the loop, in percentage points of activation
    metrics["max_abs_error_vs_loop_pct"] = 100.0 * worst_error
    metrics["goal_eval_15_met_count"] = float(metrics["eval_15_us"] <= GOAL_EVAL_15_US)
    return {
        "bench": "pps",
        "metrics": metrics,
        "baseline": baseline,
        "config": {
            "taxels": len(pps.layout),
            "stimulus_counts": list(STIMULUS_COUNTS),
            "scenes_per_count": scenes,
            "calls_per_scene": calls // scenes + 1,
            "goal_eval_15_us": GOAL_EVAL_15_US,
            "quick": quick,
            "seed": seed,
            "timer": "process CPU time (time.process_time), median of 5 batches per scene, "
                     "median over scenes; *_wall_us: the same with time.perf_counter",
        },
    }
