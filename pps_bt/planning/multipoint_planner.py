"""The multiple-Cartesian-point planner of §5.2.3 (Algorithm 3).

Control points, planned top-down, each with OMPL's RRT* (:class:`PointRRTStar`):

1. **hand (EE)**: a global plan from the current hand position to the goal box centre,
   among the obstacles grown by ``margin_m`` (the arm's radius), inside the hand's
   workspace map (MODULAR-PLANNER(EE)).
2. **forearm midpoint (MP)**: obstacles near any EE via point (closer than the EE–MP
   distance) are grown by a further ``dilation_m`` (DILATE-OBSTACLE); then for every EE
   segment ``(w_i, w_{i+1})`` a local RRT* takes the MP from its current position to a
   goal at the EE–MP distance from ``w_{i+1}`` (PICK-VIAPOINT: the forearm direction of
   the previous via point if free, else the free direction closest to it), inside the
   MP workspace map and within ``mp_band`` of the EE–MP distance from the EE segment.
   A local path with intermediate via points pads the EE path with as many points on
   the segment, at the same length fractions (PAD-VIAPOINT), so all control points have
   the same number of via points.
3. **elbow**: placed on the ray EE → MP at the EE–elbow distance (FIND-ELBOW); its via
   points, its path, and the forearm line EE → elbow swept along every segment (every
   ``sweep_step_m`` of the hand's motion) are checked against the grown obstacles
   (CHECK-COLLISION-ELBOW).

A failed elbow check re-runs the MP planners on the same hand path with other forearm
poses (up to ``mp_attempts`` times); a failed MP planner, or the last failed elbow check,
replans from the top with a fresh EE tree, up to ``max_replans`` times, and the result
says why. Bad input (NaN, inconsistent boxes, start in collision, goal outside the
workspace) gives a failed result at once.

Budgets are counts (RRT* iterations per call, replans per plan), never seconds, and every
random choice is seeded from the planner's ``seed`` and the call's place in the plan, so
a plan depends only on scene, start and seed: not on the machine, its load, or what was
planned before. ``wall_cap_s`` is a safety net; a plan it ends says so (``wall_capped``).

By default (``MultiPointConfig.real_arm``) the plan is held to the arm it commands
(REALISE, not in the thesis), which the points above cannot promise (the forearm between
straight-line via points shrinks, the upper arm is never checked):

0. **goal postures**, sampled once per plan: IK from the stored posture samples whose hand
   is nearest the goal, every link's capsule clear of the boxes grown by ``margin_m +
   arm_clearance_m`` (or by ``margin_m`` alone, motions then checked 4x finer, where no
   posture has the slack). None: GOAL_UNREACHABLE, with the IK runs made as evidence.
   As each is found, the **shortcut** is tried: the straight joint motion to it, or
   through a posture ``approach_m`` above the goal; clear, it is the plan.
1. otherwise the hand's RRT* path as above, its **elbow from the arm's kinematics**: IK at
   every hand via point, the joints pulled towards the start-goal joint line; then, if
   that fails, steps 2-3 and IK with the elbow pulled towards FIND-ELBOW's.

Every joint motion between via points keeps the upper arm, forearm and hand capsules off
the boxes (checked every ``motion_step_rad``; a colliding one is split at the midpoint);
the plan carries ``q_rad`` and its points are their forward kinematics. ``real_arm=False``
gives the thesis' plan of points, kept as the benchmark's baseline and the tests' oracle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from pps_bt.planning.arm_model import (
    MOTION_STEP_RAD,
    POSTURE_POOL,
    ArmModel,
    arm_model,
    iter_restart_postures,
)
from pps_bt.planning.control_points import ArmGeometry, ControlPoints, control_points
from pps_bt.planning.cost import path_cost
from pps_bt.planning.errors import SceneError
from pps_bt.planning.ompl_rrtstar import AABB, PointPlanResult, PointProblem, PointRRTStar, Region
from pps_bt.planning.scene import Scene, segment_hits_aabb
from pps_bt.planning.status import PlanStatus
from pps_bt.planning.workspace import Workspace, estimate_workspace

__all__ = ["MultiPointConfig", "MultiPointPlan", "MultiPointPlanner"]

FloatArray = npt.NDArray[np.float64]
P3 = tuple[float, float, float]


@dataclass(frozen=True)
class MultiPointConfig:
    """Settings of Algorithm 3.

    Attributes:
        modular_iterations: RRT* iterations of each modular call, refinement included
            (the thesis limits each call to 0.1 s; this budget is about that on one core).
        max_replans: replans from the top before the plan gives up (TIMEOUT).
        wall_cap_s: safety net: a plan also stops after this wall time [s], reported in
            :attr:`MultiPointPlan.wall_capped` (the counts above normally end it first).
        margin_m: obstacles grown by this for every control point (arm radius) [m].
        dilation_m: extra growth of obstacles near EE via points for the MP planners [m].
        mp_band: MP within ``(1 ± mp_band)`` × EE–MP distance of the EE segment.
        mp_attempts: MP/elbow attempts per EE path before replanning from the top.
        sweep_step_m: spacing of forearm checks along each segment of the hand [m].
        refine_ratio: RRT* refines its first solution for this multiple of the iterations
            it took to find it.
        min_refine_iterations: RRT* refines at least this many iterations.
        range_m: RRT* extension step [m]; None lets OMPL choose.
        arm_clearance_m: the real arm's capsules (radius ``margin_m``) are checked against
            the obstacles grown by this much more [m], slack for a controller that tracks
            the plan a few millimetres off.
        ik_tolerance_m: a via point counts as reachable when IK puts the hand this close [m].
        motion_step_rad: resolution of the joint-motion checks between via points [rad].
        max_subdivisions: a joint motion between two via points that collides is split at
            the midpoints of the hand and elbow segments, recursively, this many times.
        goal_postures: arm postures at the goal (hand on the goal, links clear) sampled
            once per plan; the plan ends in one of them.
        approach_m: height above the goal of the shortcut's approach posture [m].
        goal_ik_seeds: IK runs looking for them, from the stored postures nearest the goal
            (:meth:`ArmModel.postures_at`).
        goal_raise_m: where no posture reaches the goal box's centre with every link clear,
            the hand's goal is raised by these heights in turn [m] (kept inside the goal
            box: the target reached from above); none found is GOAL_UNREACHABLE.
        real_arm: hold the plan to the real arm (REALISE, on by default): goal postures,
            IK at every via point, the links' capsules checked along the joint motion
            between them; the plan carries ``q_rad``. False gives the thesis' Cartesian
            plan of points only, which the arm may not be able to follow: it is kept as
            the benchmark's baseline and a test oracle, not for the robot.
    """

    modular_iterations: int = 1000
    max_replans: int = 8
    wall_cap_s: float = 30.0
    margin_m: float = 0.03
    dilation_m: float = 0.02
    mp_band: float = 0.35
    mp_attempts: int = 2
    sweep_step_m: float = 0.02
    refine_ratio: float = 2.0
    min_refine_iterations: int = 20
    range_m: float | None = None
    arm_clearance_m: float = 0.005
    ik_tolerance_m: float = 0.005
    motion_step_rad: float = MOTION_STEP_RAD
    max_subdivisions: int = 3
    goal_postures: int = 4
    approach_m: float = 0.1
    goal_ik_seeds: int = 24
    goal_raise_m: tuple[float, ...] = (0.02, 0.04, 0.06)
    real_arm: bool = True

    def __post_init__(self) -> None:
        for name in ("wall_cap_s", "sweep_step_m", "ik_tolerance_m", "motion_step_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise SceneError(f"{name}={v} must be a positive finite number")
        for name in ("margin_m", "dilation_m", "refine_ratio", "arm_clearance_m", "approach_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise SceneError(f"{name}={v} must be >= 0")
        if not all(math.isfinite(h) and h > 0.0 for h in self.goal_raise_m):
            raise SceneError(f"goal_raise_m={self.goal_raise_m} must hold positive heights [m]")
        if not 0.0 < self.mp_band < 1.0:
            raise SceneError(f"mp_band={self.mp_band} must lie in (0, 1)")
        for name in ("mp_attempts", "goal_postures", "goal_ik_seeds", "modular_iterations"):
            if getattr(self, name) < 1:
                raise SceneError(f"{name}={getattr(self, name)} must be >= 1")
        for name in ("max_replans", "min_refine_iterations", "max_subdivisions"):
            if getattr(self, name) < 0:
                raise SceneError(f"{name}={getattr(self, name)} must be >= 0")


class _GoalPostures(NamedTuple):
    """What the goal-posture search gave: postures (for the Cartesian search), the link
    model they hold to, the IK runs made, and the shortcut's joint path if one was clear."""

    q_goals: list[FloatArray]
    links: _Links
    runs: int
    plan: FloatArray | None
    wall_capped: bool = False


class _Links(NamedTuple):
    """How a plan holds the arm's links: the boxes grown for the capsules and the joint
    resolution of its motion checks [rad]."""

    boxes: tuple[AABB, ...]
    step_rad: float


_EMPTY = np.zeros((0, 3))
_EMPTY.flags.writeable = False
_EMPTY_Q = np.zeros((0, 0))
_EMPTY_Q.flags.writeable = False


@dataclass(frozen=True)
class MultiPointPlan:
    """A plan for hand, forearm midpoint and elbow, or the reason there is none.

    Attributes:
        status: how planning ended.
        message: why it failed (empty on success).
        hand_m: hand via points, shape (N, 3) [m] ((0, 3) on failure).
        mp_m: forearm midpoint via points, shape (N, 3) [m].
        elbow_m: elbow via points, shape (N, 3) [m].
        plan_time_s: wall time of the whole call [s].
        plan_cpu_s: CPU time of the planning thread in the call [s]: its cost apart from
            waiting for the cores of a loaded machine.
        replans: how many times planning restarted from the top.
        modular_calls: RRT* calls made (EE and MP).
        wall_capped: the safety-net wall time (``MultiPointConfig.wall_cap_s``) ended the
            plan, so it depends on the machine's speed (never on a normal plan).
        goal_raise_m: how far above the goal box's centre the hand's goal was raised [m]
            (0 unless no arm posture reaches the centre with its links clear).
        q_rad: the arm's joint angles at every via point, shape (N, dof) [rad]; the plan
            moves linearly in joint space between them, and ``hand_m``, ``mp_m`` and
            ``elbow_m`` are their forward kinematics.
        hand_path_m: the hand along that joint path, every ``motion_step_rad``, (M, 3) [m].
        elbow_path_m: the elbow along it, (M, 3) [m].
    """

    status: PlanStatus
    message: str
    hand_m: FloatArray = field(default_factory=lambda: _EMPTY)
    mp_m: FloatArray = field(default_factory=lambda: _EMPTY)
    elbow_m: FloatArray = field(default_factory=lambda: _EMPTY)
    plan_time_s: float = 0.0
    plan_cpu_s: float = 0.0
    replans: int = 0
    modular_calls: int = 0
    wall_capped: bool = False
    goal_raise_m: float = 0.0
    q_rad: FloatArray = field(default_factory=lambda: _EMPTY_Q)
    hand_path_m: FloatArray = field(default_factory=lambda: _EMPTY)
    elbow_path_m: FloatArray = field(default_factory=lambda: _EMPTY)

    def __post_init__(self) -> None:
        shapes = set()
        for name in ("hand_m", "mp_m", "elbow_m", "hand_path_m", "elbow_path_m"):
            arr = np.array(getattr(self, name), dtype=float).reshape(-1, 3)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
            if name in ("hand_m", "mp_m", "elbow_m"):
                shapes.add(arr.shape)
        if len(shapes) != 1:
            raise SceneError(f"control point paths differ in length: {sorted(shapes)}")
        q = np.array(self.q_rad, dtype=float)
        q = q.reshape(len(q), -1) if q.size else np.zeros((0, 0))
        if len(q) and len(q) != len(self.hand_m):
            raise SceneError(f"{len(q)} joint via points for {len(self.hand_m)} via points")
        q.flags.writeable = False
        object.__setattr__(self, "q_rad", q)

    @property
    def success(self) -> bool:
        """Whether the plan holds collision-free paths for all control points."""
        return self.status is PlanStatus.SOLVED

    @property
    def via_points(self) -> dict[str, FloatArray]:
        """``{"hand", "mp", "elbow"} -> (N, 3)`` via points [m]."""
        return {"hand": self.hand_m, "mp": self.mp_m, "elbow": self.elbow_m}

    @property
    def cost_hand_m(self) -> float:
        """Eq. 5.3 for the hand [m], along the arm's joint path when the plan has one."""
        return path_cost(self.hand_path_m if len(self.hand_path_m) else self.hand_m)

    @property
    def cost_elbow_m(self) -> float:
        """Eq. 5.3 for the elbow [m], along the arm's joint path when the plan has one."""
        return path_cost(self.elbow_path_m if len(self.elbow_path_m) else self.elbow_m)


def _failed(status: PlanStatus, msg: str, t0: float, replans: int, calls: int,
            wall_capped: bool = False) -> MultiPointPlan:
    """A plan that did not succeed, timed from ``t0`` (perf_counter) [s]."""
    return MultiPointPlan(status, msg, plan_time_s=time.perf_counter() - t0, replans=replans,
                          modular_calls=calls, wall_capped=wall_capped)


class MultiPointPlanner:
    """Algorithm 3 for one arm.

    Args:
        workspace: the reachable sets (ESTIMATE-WORKSPACE); built or read from the cache
            if None.
        config: settings.
        arm: control point kinematics; the shared one for the workspace's arm if None.
        seed: seed of every random choice of a plan: the forearm poses on retries and each
            RRT* call's OMPL generators (seeded from it and the call's place in the plan), so
            the same scene, start and seed give the same plan.
    """

    def __init__(
        self,
        workspace: Workspace | None = None,
        config: MultiPointConfig = MultiPointConfig(),  # noqa: B008 - frozen value
        arm: ControlPoints | None = None,
        seed: int = 0,
    ) -> None:
        self.workspace = workspace if workspace is not None else estimate_workspace()
        self.config = config
        self.arm = (
            arm
            if arm is not None
            else control_points(self.workspace.side, self.workspace.with_torso)
        )
        self.geometry: ArmGeometry = self.arm.geometry
        self.model: ArmModel = arm_model(self.arm.side, self.arm.with_torso)
        self._hand_region = self.workspace.membership("hand")
        self._mp_region = self.workspace.membership("mp")
        self._lo, self._hi = self.workspace.bounds_m
        self._rrt = PointRRTStar(
            range_m=config.range_m,
            refine_ratio=config.refine_ratio,
            min_refine_iterations=config.min_refine_iterations,
            wall_cap_s=config.wall_cap_s,
        )
        self._directions = _sphere_directions(400)
        if config.real_arm:
            self.model.posture_samples  # noqa: B018 - built here, not in the first plan
        self.seed = int(seed)
        self._rng = np.random.default_rng(seed)
        self._ompl_calls = 0  # RRT* calls in the current plan: each one's OMPL seed
        self._wall_deadline = math.inf  # the current plan's safety-net wall time

    # ------------------------------------------------------------------ entry points

    def plan(
        self, scene: Scene, q_start: Sequence[float] | FloatArray | None = None
    ) -> MultiPointPlan:
        """Plan from joint configuration ``q_start`` [rad] (the arm's home if None).

        UPDATE-MANIPULATOR-POSE places hand, midpoint and elbow with forward kinematics.
        """
        t0 = time.perf_counter()
        q = self.arm.home() if q_start is None else np.asarray(q_start, dtype=float)
        if q.shape != (self.arm.dof,) or not np.all(np.isfinite(q)):
            return MultiPointPlan(
                PlanStatus.INVALID_INPUT,
                f"q_start must be {self.arm.dof} finite joint angles "
                f"{self.arm.joint_names} [rad], got {np.asarray(q).tolist()}",
                plan_time_s=time.perf_counter() - t0,
            )
        p = self.arm.positions(q)
        return self.plan_from_points(scene, p, t0=t0, q_start=q)

    def plan_from_points(
        self,
        scene: Scene,
        start_m: Mapping[str, Sequence[float] | FloatArray],
        t0: float | None = None,
        q_start: FloatArray | None = None,
    ) -> MultiPointPlan:
        """Plan from given start positions ``{"hand", "mp", "elbow"} -> (3,)`` [m].

        An optional ``"shoulder"`` entry (3,) [m] lets PICK-VIAPOINT prefer elbow positions
        the upper arm can reach; :meth:`plan` passes it from forward kinematics. The arm's
        start posture is ``q_start`` [rad], or found by IK for the start hand and elbow.
        """
        t0 = time.perf_counter() if t0 is None else t0
        c0 = time.thread_time()
        try:
            plan = self._plan(scene, start_m, t0, q_start)
        except SceneError as exc:  # malformed start values reach here
            plan = MultiPointPlan(
                PlanStatus.INVALID_INPUT, str(exc), plan_time_s=time.perf_counter() - t0
            )
        return replace(plan, plan_cpu_s=time.thread_time() - c0)

    # ------------------------------------------------------------------ Algorithm 3

    def _plan(
        self,
        scene: Scene,
        start_m: Mapping[str, Sequence[float] | FloatArray],
        t0: float,
        q_start: FloatArray | None = None,
    ) -> MultiPointPlan:
        cfg = self.config
        # every random choice of this plan starts from the planner's seed
        self._rng = np.random.default_rng(self.seed)
        self._ompl_calls = 0
        self._wall_deadline = t0 + cfg.wall_cap_s

        def fail(status: PlanStatus, msg: str, replans: int = 0, calls: int = 0) -> MultiPointPlan:
            return _failed(status, msg, t0, replans, calls)

        if not isinstance(scene, Scene):
            return fail(
                PlanStatus.INVALID_INPUT, f"scene must be a Scene, got {type(scene).__name__}"
            )
        start: dict[str, P3] = {}
        for name in ("hand", "mp", "elbow"):
            if name not in start_m:
                return fail(PlanStatus.INVALID_INPUT, f"start position of {name!r} missing")
            v = np.asarray(start_m[name], dtype=float).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                return fail(
                    PlanStatus.INVALID_INPUT,
                    f"start position of {name!r} must be 3 finite metres, got {v.tolist()}",
                )
            start[name] = (float(v[0]), float(v[1]), float(v[2]))
        shoulder = start_m.get("shoulder")
        p_shoulder = None if shoulder is None else np.asarray(shoulder, dtype=float).reshape(3)
        pair = scene.overlapping_pair()
        if pair is not None:
            return fail(
                PlanStatus.INVALID_INPUT,
                f"boxes {pair[0]!r} and {pair[1]!r} overlap: solid objects cannot share "
                "volume; fix the perception or merge them into one box",
            )
        boxes = tuple(scene.aabbs(cfg.margin_m))
        for name, p in start.items():
            for b, box in zip(boxes, scene.obstacles, strict=True):
                if _inside(p, b):
                    return fail(
                        PlanStatus.START_IN_COLLISION,
                        f"start {name} {np.round(p, 3).tolist()} m is within {cfg.margin_m} m "
                        f"of obstacle {box.name!r}; move the arm clear first",
                    )
        for b, box in zip(boxes, scene.obstacles, strict=True):
            if segment_hits_aabb(start["hand"], start["elbow"], b):
                return fail(
                    PlanStatus.START_IN_COLLISION,
                    f"start forearm (hand to elbow) passes within {cfg.margin_m} m of "
                    f"obstacle {box.name!r}; move the arm clear first",
                )
        goal = tuple(float(v) for v in scene.goal.centre_m)
        if not self._hand_region(*goal):
            return fail(
                PlanStatus.GOAL_UNREACHABLE,
                f"goal {np.round(goal, 3).tolist()} m is outside the {self.workspace.side} "
                f"hand's workspace (bounds {np.round(self._lo, 2).tolist()} .. "
                f"{np.round(self._hi, 2).tolist()} m); move the target closer",
            )
        ee_problem = PointProblem(self._lo, self._hi, boxes, self._hand_region)
        if not ee_problem.valid(*goal):
            return fail(
                PlanStatus.GOAL_UNREACHABLE,
                f"goal {np.round(goal, 3).tolist()} m is within {cfg.margin_m} m of an obstacle",
            )
        if not ee_problem.valid(*start["hand"]):
            return fail(
                PlanStatus.START_IN_COLLISION,
                f"start hand {np.round(start['hand'], 3).tolist()} m is outside its workspace",
            )
        if not cfg.real_arm:
            return self._search(scene, start, goal, boxes, ee_problem, p_shoulder, t0,
                                None, None, ())
        if q_start is None:
            sol = self.model.solve(start["hand"], self.model.home(), start["elbow"])
            if sol.hand_error_m > cfg.ik_tolerance_m:
                return fail(
                    PlanStatus.INVALID_INPUT,
                    f"no arm posture puts the hand at the start {np.round(start['hand'], 3)} m "
                    f"(IK {100 * sol.hand_error_m:.1f} cm off); pass q_start",
                )
            q0 = sol.q
        else:
            q0 = np.asarray(q_start, dtype=float)
        if not self.model.capsules_clear(q0, boxes):
            return fail(
                PlanStatus.START_IN_COLLISION,
                f"the arm's links at the start pass within {cfg.margin_m} m of an obstacle; "
                "move the arm clear first",
            )
        # goal postures, sampled once per plan: the joint line to one of them (or through a
        # posture above the goal) is the shortcut, tried as each is found; every realised
        # hand path ends in one. Where no posture puts the hand on the goal box's centre
        # with every link clear, the hand's goal rises inside the goal box (the target
        # reached from above, as the thesis' tabletop scenes allow)
        runs = 0
        for raise_m in (0.0, *cfg.goal_raise_m):
            g = (goal[0], goal[1], goal[2] + raise_m)
            if raise_m and not (g[2] < scene.goal.upper_m[2] and ee_problem.valid(*g)):
                continue
            found = self._goal_postures(scene, q0, g, boxes, thorough=not raise_m)
            runs += found.runs
            if found.wall_capped:
                return _failed(
                    PlanStatus.TIMEOUT,
                    f"the {cfg.wall_cap_s} s wall-time cap (a safety net) fired in the search "
                    f"for goal postures after {runs} IK runs; the machine is too slow or "
                    "loaded", t0, 0, 0, wall_capped=True)
            if found.plan is not None:
                return self._solved(found.plan, t0, 0, 0, raise_m)
            if found.q_goals:
                return self._search(scene, start, g, boxes, ee_problem, p_shoulder, t0,
                                    q0, found.links, found.q_goals, raise_m)
        return fail(
            PlanStatus.GOAL_UNREACHABLE,
            f"no arm posture puts the hand at the goal {np.round(goal, 3).tolist()} m, or up "
            f"to {max(cfg.goal_raise_m, default=0.0):.2f} m above it, with upper arm, forearm "
            f"and hand {cfg.margin_m} m clear of the obstacles ({runs} IK runs from the "
            "stored postures nearest the goal and from random restarts); move the target or "
            "the clutter",
        )

    def _goal_postures(self, scene: Scene, q0: FloatArray, goal: P3,
                       boxes: tuple[AABB, ...], thorough: bool = True) -> _GoalPostures:
        """Goal postures for the hand at ``goal`` [m], trying the shortcut to each found.

        The links keep ``arm_clearance_m`` of slack where start and goal allow it, else only
        their radius (what the independent check asks), checked then at a quarter of
        ``motion_step_rad`` (the check's own resolution): first IK from the stored samples
        nearest the goal, then (``thorough``: the goal box's centre) from a wider pool,
        then random restarts.
        """
        cfg = self.config
        q_goals: list[FloatArray] = []
        runs = 0
        slack = tuple(scene.aabbs(cfg.margin_m + cfg.arm_clearance_m))
        n = cfg.goal_ik_seeds
        tiers: tuple[tuple[tuple[AABB, ...], int, int, int], ...] = (
                 (slack, 8 * n, n, 0), (boxes, 8 * n, n, 0),  # the nearest samples first
                 (slack, POSTURE_POOL, 4 * n, n), (boxes, POSTURE_POOL, 4 * n, n),
                 (boxes, 0, 2 * n, 0))  # last, random restarts
        links = _Links(boxes, 0.25 * cfg.motion_step_rad)
        if not thorough:
            tiers = tiers[:2]
        for arm_boxes, pool, n_runs, skip in tiers:
            if not self.model.capsules_clear(q0, arm_boxes):
                continue
            links = _Links(arm_boxes, cfg.motion_step_rad if arm_boxes is slack
                           else 0.25 * cfg.motion_step_rad)
            found = (self.model.iter_postures_at(goal, arm_boxes, n_runs, cfg.ik_tolerance_m,
                                                 pool, skip) if pool else
                     iter_restart_postures(self.model, goal, arm_boxes, q0, n_runs,
                                           tolerance_m=cfg.ik_tolerance_m))
            for q_goal in found:
                runs += 1
                if time.perf_counter() >= self._wall_deadline:
                    return _GoalPostures(q_goals, links, runs, None, wall_capped=True)
                if q_goal is None or any(float(np.max(np.abs(q_goal - o))) < 0.1
                                         for o in q_goals):
                    continue
                qs = self._shortcut(q0, q_goal, np.asarray(goal), links)
                if qs is not None:
                    return _GoalPostures(q_goals, links, runs, qs)
                q_goals.append(q_goal)
                if len(q_goals) >= cfg.goal_postures:
                    break
            if q_goals:
                break
        return _GoalPostures(q_goals, links, runs, None)

    def _search(
        self,
        scene: Scene,
        start: dict[str, P3],
        goal: tuple[float, ...],
        boxes: tuple[AABB, ...],
        ee_problem: PointProblem,
        p_shoulder: FloatArray | None,
        t0: float,
        q0: FloatArray | None,
        links: _Links | None,
        q_goals: Sequence[FloatArray],
        raise_m: float = 0.0,
    ) -> MultiPointPlan:
        """The planning loop of Algorithm 3 (with REALISE when ``q0`` is given)."""
        cfg = self.config

        calls = 0
        attempts = 0
        reason = "no attempt made"
        for replans in range(cfg.max_replans + 1):
            if time.perf_counter() >= self._wall_deadline:
                return _failed(
                    PlanStatus.TIMEOUT,
                    f"the {cfg.wall_cap_s} s wall-time cap (a safety net) fired after "
                    f"{replans} replans (last failure: {reason}); the machine is too slow "
                    "or loaded, or the budgets too large",
                    t0, replans, calls, wall_capped=True,
                )
            ee = self._plan_point(ee_problem, start["hand"], goal,
                                  straight_first=replans == 0, taut=replans == 0)
            calls += 1
            if ee.wall_capped:
                return _failed(PlanStatus.TIMEOUT, f"hand: {ee.message}", t0, replans, calls,
                               wall_capped=True)
            if not ee.success or ee.path is None:
                reason = f"hand: {ee.message}"
                if ee.status in (PlanStatus.TIMEOUT, PlanStatus.PLANNER_ERROR):
                    continue
                return _failed(ee.status, reason, t0, replans, calls)
            waypoints: list[P3] = [
                (float(w[0]), float(w[1]), float(w[2])) for w in ee.path.points_m
            ]
            if q0 is not None and links is not None:
                # the elbow from the arm's kinematics: IK along the hand path, the joints
                # pulled towards the line from the start to a goal posture
                for q_goal in q_goals:
                    qs, why = self._realise_kinematic(np.array(waypoints), q0, q_goal, links)
                    if qs is not None:
                        return self._solved(qs, t0, replans, calls, raise_m)
                    reason = why
            dilated = self._dilate(scene, waypoints, start["mp"])
            for _ in range(cfg.mp_attempts):
                hand, mp, why, n = self._plan_mp(
                    waypoints, start["mp"], dilated, boxes, attempts, p_shoulder
                )
                attempts += 1
                calls += n
                if hand is None or mp is None:
                    reason = why
                    break
                elbow = self.geometry.elbow_from(hand, mp)
                ok, why = self._check_elbow(hand, mp, elbow, boxes)
                if ok and q0 is None:
                    return MultiPointPlan(
                        PlanStatus.SOLVED,
                        "",
                        hand,
                        mp,
                        elbow,
                        plan_time_s=time.perf_counter() - t0,
                        replans=replans,
                        modular_calls=calls,
                    )
                if ok and q0 is not None and links is not None:
                    qs, why = self._realise(hand, elbow, q0, links, q_goals[0])
                    if qs is not None:
                        return self._solved(qs, t0, replans, calls, raise_m)
                reason = why
        capped = time.perf_counter() >= self._wall_deadline
        return _failed(
            PlanStatus.TIMEOUT,
            f"no collision-free plan after {cfg.max_replans} replans (last failure: {reason})"
            + (f"; the {cfg.wall_cap_s} s wall-time cap (a safety net) fired" if capped else ""),
            t0, cfg.max_replans, calls, wall_capped=capped,
        )

    def _plan_point(self, problem: PointProblem, start: Sequence[float] | FloatArray,
                    goal: Sequence[float] | FloatArray,
                    straight_first: bool = True, taut: bool = True) -> PointPlanResult:
        """One modular RRT* call: its budget, its seed (the planner's and the call's place
        in the plan), and the plan's wall-time cap as its own."""
        self._ompl_calls += 1
        return self._rrt.plan(
            problem, start, goal, self.config.modular_iterations,
            straight_first=straight_first, taut=taut,
            seed=self.seed * 1_000_003 + self._ompl_calls,
            wall_cap_s=max(self._wall_deadline - time.perf_counter(), 1e-3),
        )

    def _shortcut(
        self, q0: FloatArray, q_goal: FloatArray, goal: FloatArray, links: _Links
    ) -> FloatArray | None:
        """The joint line to ``q_goal``, or through a posture above the goal, if clear.

        The posture above puts the hand ``approach_m`` over the goal with the joints pulled
        towards ``q_goal`` (the arm comes down onto the target, as it reaches into clutter).
        """
        model, cfg = self.model, self.config
        if model.motion_clear(q0, q_goal, links.boxes, links.step_rad):
            return np.stack([q0, q_goal])
        above = goal + np.array([0.0, 0.0, cfg.approach_m])
        sol = model.solve(above, q_goal, q_ref=q_goal, tolerance_m=0.5 * cfg.ik_tolerance_m)
        if sol.hand_error_m > cfg.ik_tolerance_m or not model.capsules_clear(sol.q, links.boxes):
            return None
        if (model.motion_clear(sol.q, q_goal, links.boxes, links.step_rad)
                and model.motion_clear(q0, sol.q, links.boxes, links.step_rad)):
            return np.stack([q0, sol.q, q_goal])
        return None

    def _realise_kinematic(
        self, hand: FloatArray, q0: FloatArray, q_goal: FloatArray, links: _Links
    ) -> tuple[FloatArray | None, str]:
        """The arm's joint path along the hand via points, its elbow from the kinematics.

        Every inner hand via point gets a posture by IK from the previous one, with the
        joints pulled (in the hand's null space) towards the start-goal joint line at the
        same fraction of the hand's path; the last is ``q_goal``. Joint motions that
        collide are split at the hand segment's midpoint, up to ``max_subdivisions`` times.
        """
        lengths = np.linalg.norm(np.diff(hand, axis=0), axis=1)
        total = max(float(lengths.sum()), 1e-9)
        frac = np.concatenate([[0.0], np.cumsum(lengths) / total])
        qs: list[FloatArray] = [q0]
        for k in range(1, len(hand)):
            seg = self._realise_span(qs[-1], hand[k - 1], hand[k], frac[k - 1], frac[k], q0,
                                     q_goal, links, self.config.max_subdivisions,
                                     k == len(hand) - 1)
            if isinstance(seg, str):
                return None, f"arm on segment {k - 1}: {seg}"
            qs.extend(seg)
        return np.array(qs), ""

    def _realise_span(
        self,
        q_a: FloatArray,
        h_a: FloatArray,
        h_b: FloatArray,
        s_a: float,
        s_b: float,
        q0: FloatArray,
        q_goal: FloatArray,
        links: _Links,
        depth: int,
        last: bool,
    ) -> list[FloatArray] | str:
        cfg, model = self.config, self.model
        if last:
            q_b = q_goal
        else:
            sol = model.solve(h_b, q_a, q_ref=q0 + s_b * (q_goal - q0),
                              tolerance_m=0.5 * cfg.ik_tolerance_m)
            if sol.hand_error_m > cfg.ik_tolerance_m:
                return (f"hand via point {np.round(h_b, 3).tolist()} m unreachable "
                        f"(IK {100 * sol.hand_error_m:.1f} cm off)")
            if not model.capsules_clear(sol.q, links.boxes):
                return (f"the arm's posture at hand via point {np.round(h_b, 3).tolist()} m "
                        "hits an obstacle")
            q_b = sol.q
        if model.motion_clear(q_a, q_b, links.boxes, links.step_rad):
            return [q_b]
        if depth <= 0:
            return "the links' capsules hit an obstacle between via points"
        h_m, s_m = 0.5 * (h_a + h_b), 0.5 * (s_a + s_b)
        first = self._realise_span(q_a, h_a, h_m, s_a, s_m, q0, q_goal, links, depth - 1, False)
        if isinstance(first, str):
            return first
        second = self._realise_span(first[-1], h_m, h_b, s_m, s_b, q0, q_goal, links, depth - 1,
                                    last)
        if isinstance(second, str):
            return second
        return first + second

    def _realise(
        self,
        hand: FloatArray,
        elbow: FloatArray,
        q0: FloatArray,
        links: _Links,
        q_goal: FloatArray | None = None,
    ) -> tuple[FloatArray | None, str]:
        """The arm's joint path through the Cartesian via points, or why there is none.

        REALISE (not in the thesis): every via point gets an arm posture by IK (hand on its
        via point within ``ik_tolerance_m``, elbow as near its via point as the arm allows,
        seeded by the previous posture), and every straight joint motion between two
        postures must keep the upper arm, forearm and hand capsules off the obstacles. A
        motion that collides is split at the midpoints of the hand and elbow segments
        (which the Cartesian planner checked) up to ``max_subdivisions`` times.
        """
        cfg = self.config
        qs: list[FloatArray] = [q0]
        for k in range(1, len(hand)):
            seg = self._realise_segment(
                qs[-1], hand[k - 1], elbow[k - 1], hand[k], elbow[k], links, cfg.max_subdivisions,
                q_goal if k == len(hand) - 1 else None,
            )
            if isinstance(seg, str):
                return None, f"arm on segment {k - 1}: {seg}"
            qs.extend(seg)
        return np.array(qs), ""

    def _realise_segment(
        self,
        q_a: FloatArray,
        h_a: FloatArray,
        e_a: FloatArray,
        h_b: FloatArray,
        e_b: FloatArray,
        links: _Links,
        depth: int,
        q_end: FloatArray | None = None,
    ) -> list[FloatArray] | str:
        cfg, model = self.config, self.model
        shoulder = model.points(q_a)[0]
        q_b: FloatArray | None = None
        why = ""
        for angle in _SWIVELS_RAD:
            target = e_b if angle == 0.0 else _swivel(e_b, shoulder, h_b, angle)
            sol = model.solve(h_b, q_a, target)
            if sol.hand_error_m > cfg.ik_tolerance_m:
                why = (
                    f"hand via point {np.round(h_b, 3).tolist()} m unreachable "
                    f"(IK {100 * sol.hand_error_m:.1f} cm off)"
                )
                continue
            if not model.capsules_clear(sol.q, links.boxes):
                why = f"every arm posture found at hand via point {np.round(h_b, 3).tolist()} " \
                      "m hits an obstacle"
                continue
            q_b = sol.q
            break
        if q_b is None and q_end is not None:
            q_b = q_end  # the goal posture found beforehand
        if q_b is None:
            return why
        if model.motion_clear(q_a, q_b, links.boxes, links.step_rad):
            return [q_b]
        if depth <= 0:
            return "the links' capsules hit an obstacle between via points"
        h_m, e_m = 0.5 * (h_a + h_b), 0.5 * (e_a + e_b)
        first = self._realise_segment(q_a, h_a, e_a, h_m, e_m, links, depth - 1)
        if isinstance(first, str):
            return first
        second = self._realise_segment(first[-1], h_m, e_m, h_b, e_b, links, depth - 1, q_end)
        if isinstance(second, str):
            return second
        return first + second

    def _solved(self, qs: FloatArray, t0: float, replans: int, calls: int,
                raise_m: float = 0.0) -> MultiPointPlan:
        pts = np.array([self.model.points(q) for q in qs])
        dense = self.model.dense_points(qs, self.config.motion_step_rad)
        return MultiPointPlan(
            PlanStatus.SOLVED,
            "",
            pts[:, 3],
            0.5 * (pts[:, 1] + pts[:, 2]),
            pts[:, 1],
            plan_time_s=time.perf_counter() - t0,
            replans=replans,
            modular_calls=calls,
            goal_raise_m=raise_m,
            q_rad=qs,
            hand_path_m=dense[:, 3],
            elbow_path_m=dense[:, 1],
        )

    def _dilate(self, scene: Scene, waypoints: list[P3], mp_start: P3) -> tuple[AABB, ...]:
        """DILATE-OBSTACLE: grow boxes near any EE via point for the MP planners.

        A box is never dilated over the midpoint's start (which would make the local
        planners' start invalid): its dilation stops 1 mm short of it.
        """
        cfg = self.config
        reach = self.geometry.ee_to_mp_m + cfg.margin_m
        out = []
        for box in scene.obstacles:
            near = min(box.signed_distance(w) for w in waypoints) < reach
            extra = cfg.dilation_m if near else 0.0
            extra = max(0.0, min(extra, box.signed_distance(mp_start) - cfg.margin_m - 1e-3))
            grow = cfg.margin_m + extra
            lo, hi = box.lower_m - grow, box.upper_m + grow
            out.append(
                (float(lo[0]), float(lo[1]), float(lo[2]), float(hi[0]), float(hi[1]), float(hi[2]))
            )
        return tuple(out)

    def _plan_mp(
        self,
        waypoints: list[P3],
        mp_start: P3,
        boxes: tuple[AABB, ...],
        margin_boxes: tuple[AABB, ...],
        explore: int = 0,
        p_shoulder: FloatArray | None = None,
    ) -> tuple[FloatArray | None, FloatArray | None, str, int]:
        """Local MP plans for every EE segment, with PAD-VIAPOINT; returns (hand, mp, why, calls).

        ``boxes`` are the dilated obstacles, ``margin_boxes`` the obstacles grown by the
        margin only; ``explore`` > 0 (a retry) randomises the choice of forearm poses.
        """
        cfg, geo = self.config, self.geometry
        d = geo.ee_to_mp_m
        lo_band, hi_band = d * (1.0 - cfg.mp_band), d * (1.0 + cfg.mp_band)
        hand_out: list[P3] = [waypoints[0]]
        mp_out: list[P3] = [mp_start]
        s_mp = mp_start
        calls = 0
        for i in range(len(waypoints) - 1):
            a, b = waypoints[i], waypoints[i + 1]
            g_mp = self._pick_mp_goal(a, s_mp, b, boxes, margin_boxes, explore, p_shoulder)
            if g_mp is None:
                return (
                    None,
                    None,
                    f"no free forearm pose at hand via point {np.round(b, 3).tolist()}",
                    calls,
                )
            margin = hi_band + 0.02
            pts = np.array([a, b, s_mp, g_mp])
            lo = np.maximum(pts.min(0) - margin, self._lo)
            hi = np.minimum(pts.max(0) + margin, self._hi)

            def region(
                x: float,
                y: float,
                z: float,
                a: P3 = a,
                b: P3 = b,
                mp_region: Region = self._mp_region,
            ) -> bool:
                # some hand point on the segment a-b is at an admissible EE-MP distance
                p = (x, y, z)
                if _point_segment_distance(p, a, b) > hi_band:
                    return False
                if max(math.dist(p, a), math.dist(p, b)) < lo_band:
                    return False
                return mp_region(x, y, z)

            local = PointProblem(lo, hi, boxes, region, region_step_m=0.01)
            r = self._plan_point(local, s_mp, g_mp, taut=False)
            calls += int(r.used_sampling)
            if not r.success or r.path is None:
                return None, None, f"forearm midpoint on segment {i}: {r.message}", calls
            mp_pts = r.path.points_m
            if len(mp_pts) > 2:  # PAD-VIAPOINT: as many hand points on the hand segment
                hand_out.extend(_pad(a, b, mp_pts[1:-1], d))
            hand_out.append(b)
            mp_out.extend(tuple(map(float, p)) for p in mp_pts[1:])  # type: ignore[misc]
            s_mp = g_mp
        return np.array(hand_out), np.array(mp_out), "", calls

    def _pick_mp_goal(
        self,
        a: P3,
        mp_a: P3,
        b: P3,
        boxes: tuple[AABB, ...],
        margin_boxes: tuple[AABB, ...],
        explore: int,
        p_shoulder: FloatArray | None = None,
    ) -> P3 | None:
        """PICK-VIAPOINT: the MP goal for hand via point ``b``.

        Forearm directions are ranked by how far the elbow would move from its previous
        position plus how far it would leave the sphere the upper arm allows around the
        shoulder (so the pose stays one the arm can take); the best free one wins (on
        retries, ``explore`` > 0, with random noise so another pose gets tried). Free: MP
        and elbow outside the dilated boxes and inside their workspace bounds, the forearm
        line hand → elbow and the upper arm (start shoulder → elbow) outside the margin boxes.
        """
        geo = self.geometry
        dirs = self._directions
        eb_prev = np.asarray(a) + geo.ee_to_elbow_m * _unit(np.subtract(mp_a, a))
        ebs = np.asarray(b) + geo.ee_to_elbow_m * dirs
        score = np.linalg.norm(ebs - eb_prev, axis=1)
        if p_shoulder is not None:
            score += 2.0 * np.abs(np.linalg.norm(ebs - p_shoulder, axis=1) - geo.upper_arm_m)
        if explore:
            score = score + self._rng.normal(0.0, 0.05, size=score.shape)
        sh = None if p_shoulder is None else (
            float(p_shoulder[0]), float(p_shoulder[1]), float(p_shoulder[2]))
        for idx in np.argsort(score):
            u = dirs[idx]
            mp = (
                b[0] + geo.ee_to_mp_m * u[0],
                b[1] + geo.ee_to_mp_m * u[1],
                b[2] + geo.ee_to_mp_m * u[2],
            )
            eb = (float(ebs[idx, 0]), float(ebs[idx, 1]), float(ebs[idx, 2]))
            if not self._mp_region(*mp) or not _within(eb, self._lo, self._hi):
                continue
            if any(_inside(mp, box) or _inside(eb, box) for box in boxes):
                continue
            if any(segment_hits_aabb(b, eb, box) for box in margin_boxes):
                continue
            if sh is not None and any(segment_hits_aabb(sh, eb, box) for box in margin_boxes):
                continue  # the upper arm (shoulder at its start) would cross an obstacle
            return mp
        return None

    def _check_elbow(
        self, hand: FloatArray, mp: FloatArray, elbow: FloatArray, boxes: tuple[AABB, ...]
    ) -> tuple[bool, str]:
        """CHECK-COLLISION-ELBOW, plus the forearm line swept along every segment."""
        cfg, geo = self.config, self.geometry
        d = np.linalg.norm(mp - hand, axis=1)
        lo_b, hi_b = geo.ee_to_mp_m * (1 - cfg.mp_band), geo.ee_to_mp_m * (1 + cfg.mp_band)
        if np.any(d < lo_b - 1e-9) or np.any(d > hi_b + 1e-9):
            k = int(np.argmax(np.abs(d - geo.ee_to_mp_m)))
            return (
                False,
                f"forearm length off at via point {k} ({d[k]:.3f} m vs {geo.ee_to_mp_m:.3f} m)",
            )
        for k, e in enumerate(elbow):
            p = (float(e[0]), float(e[1]), float(e[2]))
            if not _within(p, self._lo, self._hi) or any(_inside(p, bx) for bx in boxes):
                return False, f"elbow via point {k} {np.round(p, 3).tolist()} m collides"
        for k in range(len(hand) - 1):
            length = float(np.linalg.norm(hand[k + 1] - hand[k]))
            length = max(length, float(np.linalg.norm(elbow[k + 1] - elbow[k])))
            n = max(1, int(math.ceil(length / cfg.sweep_step_m)))
            for j in range(n + 1):
                s = j / n
                h = hand[k] + s * (hand[k + 1] - hand[k])
                e = elbow[k] + s * (elbow[k + 1] - elbow[k])
                ht = (float(h[0]), float(h[1]), float(h[2]))
                et = (float(e[0]), float(e[1]), float(e[2]))
                if any(segment_hits_aabb(ht, et, bx) for bx in boxes):
                    return False, f"forearm collides on segment {k} at s={s:.2f}"
            a = tuple(map(float, elbow[k]))
            b = tuple(map(float, elbow[k + 1]))
            if any(segment_hits_aabb(a, b, bx) for bx in boxes):  # type: ignore[arg-type]
                return False, f"elbow path segment {k} collides"
        return True, ""


_SWIVELS_RAD = (0.0, 0.35, -0.35, 0.7, -0.7, 1.05, -1.05)
"""Elbow targets tried at a via point: the planned elbow, then swung about the
shoulder-hand axis by these angles [rad] (the arm's redundancy) when the posture collides."""


def _swivel(elbow: FloatArray, shoulder: FloatArray, hand: FloatArray, angle: float) -> FloatArray:
    """``elbow`` rotated by ``angle`` [rad] about the axis shoulder → hand (Rodrigues)."""
    k = _unit(np.asarray(hand - shoulder, dtype=float))
    v = np.asarray(elbow - shoulder, dtype=float)
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(shoulder + v * c + np.cross(k, v) * s + k * float(k @ v) * (1.0 - c))


def _pad(a: P3, b: P3, mp_inner: FloatArray, d: float) -> list[P3]:
    """Hand points on segment ``a → b``, in order, each at the distance nearest ``d`` to its MP."""
    ts = np.linspace(0.0, 1.0, 101)
    line = np.asarray(a) + ts[:, None] * (np.asarray(b) - np.asarray(a))
    out: list[P3] = []
    lo = 0
    for mp in mp_inner:
        err = np.abs(np.linalg.norm(line[lo:] - mp, axis=1) - d)
        j = lo + int(np.argmin(err))
        out.append((float(line[j, 0]), float(line[j, 1]), float(line[j, 2])))
        lo = j
    return out


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])


def _inside(p: P3, b: AABB) -> bool:
    return b[0] <= p[0] <= b[3] and b[1] <= p[1] <= b[4] and b[2] <= p[2] <= b[5]


def _within(p: P3, lo: FloatArray, hi: FloatArray) -> bool:
    return bool(lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2])


def _point_segment_distance(p: P3, a: P3, b: P3) -> float:
    ab = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    ap = (p[0] - a[0], p[1] - a[1], p[2] - a[2])
    den = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]
    t = (
        0.0
        if den < 1e-18
        else max(0.0, min(1.0, (ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / den))
    )
    dx, dy, dz = ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def _sphere_directions(n: int) -> FloatArray:
    """``n`` unit vectors spread evenly on the sphere (Fibonacci lattice), shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
