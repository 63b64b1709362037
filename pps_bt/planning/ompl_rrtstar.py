"""MODULAR-PLANNER of Algorithm 3: OMPL's RRT* for one 3D point among box obstacles.

A small typed wrapper over OMPL's Python bindings (``ompl.base``, ``ompl.geometric``):
the state space is a box of :math:`\\mathbb{R}^3` (robot root frame, metres), a state is
valid when it lies inside no obstacle box and inside an optional region (the workspace
map), and a motion is checked exactly against every box with a slab test (no
discretisation gaps), then against the region every ``region_step_m``. The validity
checker also gives OMPL the signed clearance to the nearest box.

Every call returns a :class:`PointPlanResult`; bad input (NaN, a start in collision, a
goal outside the bounds) is reported, and nothing OMPL raises escapes.

Two choices keep plans fast without giving up RRT*'s optimality target:

* a straight start–goal segment that is collision-free is the shortest path there is, so
  it is returned without sampling;
* RRT* refines its first solution for ``refine_ratio`` times the iterations it took to find
  it (at least ``min_refine_iterations``, never beyond the call's iteration budget), then
  OMPL's path simplifier removes redundant via points and pulls the path taut around the
  boxes (rope shortcutting); the result is re-checked exactly and discarded if it fails.

**Deterministic by seed.** A call's budget is counted in RRT* iterations, not seconds, and
OMPL's random generators are reseeded from the call's ``seed`` before any planner,
sampler or simplifier is built, so the same problem and seed give the same path on any
machine and under any load, whatever was planned before in the process. A generous wall
time (``wall_cap_s``) stays only as a safety net; when it ends a call, the result says so
(``wall_capped``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pps_bt.planning.cost import path_cost
from pps_bt.planning.errors import SceneError
from pps_bt.planning.scene import segment_hits_aabb
from pps_bt.planning.status import PlanStatus

__all__ = ["PointPath", "PointPlanResult", "PointProblem", "PointRRTStar", "seed_ompl"]

FloatArray = npt.NDArray[np.float64]
AABB = tuple[float, float, float, float, float, float]
Region = Callable[[float, float, float], bool]

def seed_ompl(seed: int) -> None:
    """Reseed OMPL's generator of random seeds: every OMPL RNG built after this is seeded.

    OMPL gives every RNG it builds (planner, state sampler, path simplifier) the next seed
    of one process-wide generator; this resets that generator (OMPL logs an error when
    RNGs were built before, but does reset it; its log is silenced here), so what is built
    next repeats for the same ``seed``. :meth:`PointRRTStar.plan` calls it with its own
    seed before every call; the time-limited C-space baselines still differ run to run,
    since their iteration counts depend on the machine's speed.
    """
    import ompl.util as ou

    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(1 + (int(seed) & 0x7FFFFFFF) % 0x7FFFFFFE)  # OMPL ignores seed 0


@dataclass(frozen=True)
class PointProblem:
    """Where a point may go: inside ``[lower_m, upper_m]``, outside every box, inside ``region``.

    Attributes:
        lower_m: lower corner of the sampling bounds, shape (3,) [m].
        upper_m: upper corner, shape (3,) [m].
        boxes: obstacles ``(xlo, ylo, zlo, xhi, yhi, zhi)`` [m], already grown by any margin.
        region: extra membership test ``f(x, y, z) -> bool`` (e.g. the workspace), or None.
        region_step_m: spacing of region checks along a motion [m].
    """

    lower_m: FloatArray
    upper_m: FloatArray
    boxes: tuple[AABB, ...] = ()
    region: Region | None = field(default=None, compare=False)
    region_step_m: float = 0.01

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower_m, dtype=float).reshape(-1)
        hi = np.asarray(self.upper_m, dtype=float).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(np.r_[lo, hi])):
            raise SceneError(f"bounds {lo.tolist()} .. {hi.tolist()} must be finite 3-vectors [m]")
        if np.any(hi - lo <= 0.0):
            raise SceneError(
                f"bounds {lo.tolist()} .. {hi.tolist()} are empty: upper must exceed lower"
            )
        lo.flags.writeable = False
        hi.flags.writeable = False
        object.__setattr__(self, "lower_m", lo)
        object.__setattr__(self, "upper_m", hi)
        object.__setattr__(self, "_lo", tuple(float(v) for v in lo))
        object.__setattr__(self, "_hi", tuple(float(v) for v in hi))
        boxes = tuple(tuple(float(v) for v in b) for b in self.boxes)
        for b in boxes:
            if len(b) != 6 or not all(math.isfinite(v) for v in b):
                raise SceneError(
                    f"box {b} must be 6 finite numbers (xlo, ylo, zlo, xhi, yhi, zhi) [m]"
                )
        object.__setattr__(self, "boxes", boxes)
        if not (self.region_step_m > 0.0 and math.isfinite(self.region_step_m)):
            raise SceneError(f"region_step_m={self.region_step_m} must be a positive length [m]")

    # -- the checks, on plain floats (OMPL calls them from C++ thousands of times per plan) --

    def valid(self, x: float, y: float, z: float) -> bool:
        """Whether the point (x, y, z) [m] is a valid state."""
        lo: tuple[float, ...] = self._lo  # type: ignore[attr-defined]
        hi: tuple[float, ...] = self._hi  # type: ignore[attr-defined]
        if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]):
            return False
        for b in self.boxes:
            if b[0] <= x <= b[3] and b[1] <= y <= b[4] and b[2] <= z <= b[5]:
                return False
        return self.region is None or self.region(x, y, z)

    def motion_valid(self, a: tuple[float, float, float], b: tuple[float, float, float]) -> bool:
        """Whether the straight motion ``a → b`` [m] is valid (both ends valid, boxes exact)."""
        if not (self.valid(*a) and self.valid(*b)):
            return False
        for box in self.boxes:
            if segment_hits_aabb(a, b, box):
                return False
        if self.region is not None:
            length = math.dist(a, b)
            n = int(length / self.region_step_m)
            for i in range(1, n + 1):
                t = i / (n + 1)
                if not self.region(
                    a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])
                ):
                    return False
        return True

    def clearance(self, x: float, y: float, z: float) -> float:
        """Signed distance to the nearest obstacle box [m]: negative inside one (its depth)."""
        best = math.inf
        for b in self.boxes:
            qx = max(b[0] - x, x - b[3])
            qy = max(b[1] - y, y - b[4])
            qz = max(b[2] - z, z - b[5])
            outside = math.sqrt(max(qx, 0.0) ** 2 + max(qy, 0.0) ** 2 + max(qz, 0.0) ** 2)
            d = outside + min(max(qx, qy, qz), 0.0)
            best = min(best, d)
        return best


@dataclass(frozen=True)
class PointPath:
    """A path of straight segments through via points.

    Attributes:
        points_m: via points from start to goal, shape (N, 3), N >= 2 [m].
        cost_m: its length (Eq. 5.3) [m].
    """

    points_m: FloatArray
    cost_m: float

    def __post_init__(self) -> None:
        pts = np.array(self.points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise SceneError(f"a path needs (N >= 2, 3) via points, got shape {pts.shape}")
        pts.flags.writeable = False
        object.__setattr__(self, "points_m", pts)


@dataclass(frozen=True)
class PointPlanResult:
    """Outcome of one :meth:`PointRRTStar.plan` call.

    Attributes:
        status: how it ended.
        message: why, for a failure; empty on success.
        path: the path when ``status`` is SOLVED, else None.
        time_s: wall time of the call [s].
        used_sampling: False when the straight segment was valid and OMPL was not run.
        iterations: RRT* iterations run (0 without sampling).
        wall_capped: the safety-net wall time ended the call before its iteration budget
            (the result then depends on the machine's speed).
    """

    status: PlanStatus
    message: str
    path: PointPath | None
    time_s: float
    used_sampling: bool = True
    iterations: int = 0
    wall_capped: bool = False

    @property
    def success(self) -> bool:
        """Whether a path was found."""
        return self.status is PlanStatus.SOLVED


def _as_point(name: str, value: Sequence[float] | FloatArray) -> tuple[float, float, float] | str:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return f"{name}={value!r} is not a 3-vector of numbers [m]"
    if arr.shape != (3,):
        return f"{name} has {arr.size} values; give (x, y, z) [m]"
    if not np.all(np.isfinite(arr)):
        return f"{name}={arr.tolist()} holds NaN or inf"
    return (float(arr[0]), float(arr[1]), float(arr[2]))


class PointRRTStar:
    """OMPL RRT* for a point in 3D, with exact box collision checks.

    Args:
        range_m: RRT*'s maximum extension per step [m]; None lets OMPL pick (20 % of the
            bounds' diagonal).
        goal_bias: probability of sampling the goal.
        refine_ratio: keep refining the first solution for this multiple of the iterations
            it took to find it.
        min_refine_iterations: refine at least this many iterations after the first
            solution.
        simplify: run OMPL's path simplifier on the result.
        wall_cap_s: safety net: a call also stops after this wall time [s], reported in
            :attr:`PointPlanResult.wall_capped`; the iteration budget normally ends it long
            before.
    """

    def __init__(
        self,
        range_m: float | None = None,
        goal_bias: float = 0.05,
        refine_ratio: float = 1.0,
        min_refine_iterations: int = 20,
        simplify: bool = True,
        wall_cap_s: float = 5.0,
    ) -> None:
        if range_m is not None and not (range_m > 0.0 and math.isfinite(range_m)):
            raise SceneError(f"range_m={range_m} must be a positive length [m] or None")
        if not 0.0 <= goal_bias <= 1.0:
            raise SceneError(f"goal_bias={goal_bias} must be a probability in [0, 1]")
        if not (refine_ratio >= 0.0 and math.isfinite(refine_ratio)) or min_refine_iterations < 0:
            raise SceneError(f"refine_ratio={refine_ratio} and min_refine_iterations="
                             f"{min_refine_iterations} must be finite and >= 0")
        if not (wall_cap_s > 0.0 and math.isfinite(wall_cap_s)):
            raise SceneError(f"wall_cap_s={wall_cap_s} must be a positive time [s]")
        self.range_m = range_m
        self.goal_bias = goal_bias
        self.refine_ratio = refine_ratio
        self.min_refine_iterations = int(min_refine_iterations)
        self.simplify = simplify
        self.wall_cap_s = float(wall_cap_s)

    def plan(
        self,
        problem: PointProblem,
        start_m: Sequence[float] | FloatArray,
        goal_m: Sequence[float] | FloatArray,
        iterations: int,
        straight_first: bool = True,
        taut: bool = True,
        seed: int = 0,
        wall_cap_s: float | None = None,
    ) -> PointPlanResult:
        """Plan a collision-free path from ``start_m`` to ``goal_m`` (each (3,) [m]).

        ``iterations`` is the RRT* budget (refinement included); ``seed`` seeds OMPL's
        random generators for this call, so the same problem and seed give the same path.
        ``straight_first`` returns a valid straight segment without sampling; turn it off to
        get a fresh RRT* path (replanning after the lower levels rejected the straight one).
        ``taut`` pulls the path tight around the boxes (shortest, but with little room to
        spare for the rest of the arm); off, the simplified RRT* path keeps its slack.
        ``wall_cap_s`` [s] overrides the planner's safety-net wall time for this call.

        Returns a failed result (never raises) for NaN input, a start or goal that is
        invalid, a budget that is not a positive integer, no path within the budget
        (TIMEOUT), or an OMPL error.
        """
        t0 = time.perf_counter()

        def fail(status: PlanStatus, message: str) -> PointPlanResult:
            return PointPlanResult(status, message, None, time.perf_counter() - t0)

        if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer) \
                or iterations < 1:
            return fail(PlanStatus.INVALID_INPUT,
                        f"iterations={iterations!r} must be a positive integer (RRT* budget)")
        cap = self.wall_cap_s if wall_cap_s is None else wall_cap_s
        if not (isinstance(cap, int | float) and math.isfinite(cap) and cap > 0.0):
            return fail(PlanStatus.INVALID_INPUT, f"wall_cap_s={cap!r} must be > 0 s")
        start = _as_point("start_m", start_m)
        goal = _as_point("goal_m", goal_m)
        if isinstance(start, str):
            return fail(PlanStatus.INVALID_INPUT, start)
        if isinstance(goal, str):
            return fail(PlanStatus.INVALID_INPUT, goal)
        if not problem.valid(*start):
            return fail(
                PlanStatus.START_IN_COLLISION,
                f"start {np.round(start, 4).tolist()} m is in an obstacle or outside the region "
                f"(clearance {problem.clearance(*start):.3f} m)",
            )
        if not problem.valid(*goal):
            return fail(
                PlanStatus.GOAL_UNREACHABLE,
                f"goal {np.round(goal, 4).tolist()} m is in an obstacle or outside the region "
                f"(clearance {problem.clearance(*goal):.3f} m)",
            )
        if straight_first and problem.motion_valid(start, goal):
            path = np.array([start, goal])
            return PointPlanResult(
                PlanStatus.SOLVED,
                "",
                PointPath(path, path_cost(path)),
                time.perf_counter() - t0,
                used_sampling=False,
            )
        try:
            return self._solve(problem, start, goal, int(iterations), t0, t0 + cap, taut, seed)
        except Exception as exc:  # noqa: BLE001 - nothing from inside OMPL may escape
            return fail(PlanStatus.PLANNER_ERROR, f"OMPL failed: {type(exc).__name__}: {exc}")

    def _solve(
        self,
        problem: PointProblem,
        start: tuple[float, float, float],
        goal: tuple[float, float, float],
        iterations: int,
        t0: float,
        wall_deadline: float,
        taut: bool,
        seed: int,
    ) -> PointPlanResult:
        import ompl.base as ob
        import ompl.geometric as og

        seed_ompl(seed)  # before any OMPL object that draws a seed is built
        space = ob.RealVectorStateSpace(3)
        bounds = ob.RealVectorBounds(3)
        for k in range(3):
            bounds.setLow(k, float(problem.lower_m[k]))
            bounds.setHigh(k, float(problem.upper_m[k]))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        checker = _Checker(si, problem)
        motion = _Motion(si, problem)
        si.setStateValidityChecker(checker)
        si.setMotionValidator(motion)
        si.setup()
        pdef = ob.ProblemDefinition(si)
        s, g = space.allocState(), space.allocState()
        for k in range(3):
            s[k] = start[k]
            g[k] = goal[k]
        pdef.setStartAndGoalStates(s, g, 1e-6)
        objective = ob.PathLengthOptimizationObjective(si)
        objective.setCostThreshold(ob.Cost(math.dist(start, goal) * 1.001))
        pdef.setOptimizationObjective(objective)
        planner = og.RRTstar(si)
        planner.setGoalBias(self.goal_bias)
        if self.range_m is not None:
            planner.setRange(self.range_m)
        planner.setProblemDefinition(pdef)
        planner.setup()

        # OMPL evaluates the condition once per RRT* iteration: count them. The budget
        # ends the call; the wall time only as a safety net
        count = [0]
        first = [0]  # iterations to the first solution (0: none yet)
        capped = [False]

        def done() -> bool:
            count[0] += 1
            n = count[0]
            if n > iterations:
                return True
            if time.perf_counter() >= wall_deadline:
                capped[0] = True
                return True
            if first[0] == 0:
                if math.isfinite(planner.bestCost().value()):  # RRT* has a solution
                    first[0] = n
                return False
            return n >= first[0] + max(self.min_refine_iterations,
                                       math.ceil(self.refine_ratio * first[0]))

        planner.solve(ob.PlannerTerminationCondition(done))
        runs = min(count[0], iterations)
        if not pdef.hasExactSolution():
            why = (f"the {wall_deadline - t0:.1f} s wall-time cap (a safety net) fired after "
                   f"{runs} iterations" if capped[0] else f"{iterations} iterations")
            return PointPlanResult(PlanStatus.TIMEOUT, f"RRT* found no path within {why}",
                                   None, time.perf_counter() - t0, iterations=runs,
                                   wall_capped=capped[0])
        path = pdef.getSolutionPath()
        raw = _points(path)
        if self.simplify:
            simplifier = og.PathSimplifier(si)
            simplifier.reduceVertices(path)
            simplifier.collapseCloseVertices(path)
            simplifier.reduceVertices(path)
            # pull the path taut around the boxes (1 cm steps), then drop redundant points
            if taut:
                simplifier.ropeShortcutPath(path, 0.01, 0.05)
                simplifier.reduceVertices(path)
            simplified = _points(path)
            if _path_ok(problem, simplified, start, goal):
                raw = simplified
        if not _path_ok(problem, raw, start, goal):
            return PointPlanResult(
                PlanStatus.PLANNER_ERROR,
                "OMPL returned a path that fails the exact box check",
                None,
                time.perf_counter() - t0,
                iterations=runs,
                wall_capped=capped[0],
            )
        return PointPlanResult(
            PlanStatus.SOLVED, "", PointPath(raw, path_cost(raw)), time.perf_counter() - t0,
            iterations=runs, wall_capped=capped[0],
        )


def _points(path: object) -> FloatArray:
    n = path.getStateCount()  # type: ignore[attr-defined]
    out = np.empty((n, 3))
    for i in range(n):
        st = path.getState(i)  # type: ignore[attr-defined]
        out[i] = (st[0], st[1], st[2])
    return out


def _path_ok(
    problem: PointProblem,
    pts: FloatArray,
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
) -> bool:
    if len(pts) < 2 or not np.allclose(pts[0], start) or not np.allclose(pts[-1], goal, atol=1e-5):
        return False
    tuples = [(float(p[0]), float(p[1]), float(p[2])) for p in pts]
    return all(problem.motion_valid(a, b) for a, b in zip(tuples[:-1], tuples[1:], strict=True))


def _make_checker_classes() -> tuple[type, type]:
    import ompl.base as ob

    class Checker(ob.StateValidityChecker):  # type: ignore[misc]
        def __init__(self, si: object, problem: PointProblem) -> None:
            super().__init__(si)
            self._problem = problem

        def isValid(self, state: object) -> bool:  # noqa: N802 - OMPL's name
            return self._problem.valid(state[0], state[1], state[2])  # type: ignore[index]

        def clearance(self, state: object) -> float:
            return self._problem.clearance(state[0], state[1], state[2])  # type: ignore[index]

    class Motion(ob.MotionValidator):  # type: ignore[misc]
        def __init__(self, si: object, problem: PointProblem) -> None:
            super().__init__(si)
            self._problem = problem

        def checkMotion(self, s1: object, s2: object, *rest: object) -> bool:  # noqa: N802
            return self._problem.motion_valid((s1[0], s1[1], s1[2]), (s2[0], s2[1], s2[2]))  # type: ignore[index]

    return Checker, Motion


class _Lazy:
    """Build the OMPL subclasses on first use, so importing this module does not load OMPL."""

    classes: tuple[type, type] | None = None


def _Checker(si: object, problem: PointProblem) -> object:  # noqa: N802
    if _Lazy.classes is None:
        _Lazy.classes = _make_checker_classes()
    return _Lazy.classes[0](si, problem)


def _Motion(si: object, problem: PointProblem) -> object:  # noqa: N802
    if _Lazy.classes is None:
        _Lazy.classes = _make_checker_classes()
    return _Lazy.classes[1](si, problem)
