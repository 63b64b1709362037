"""C-space baselines of §5.3.3: OMPL's RRT*, PRM* and RRTConnect over the arm's joints.

The thesis ran these through MoveIt! on the full robot; here they run through OMPL's Python
bindings over the 10 joints of torso and arm (``arm_joint_names(side, with_torso=True)``,
bounds from the URDF limits), in the same process and on the same scenes as the proposed
planner.

**Collision model.** Each arm link is a capsule: upper arm (shoulder centre → elbow
centre), forearm (elbow → wrist centre) and hand (wrist → hand point), placed with
pinocchio forward kinematics; a capsule of radius r misses a box when its axis segment
misses the box grown by r (slab test, conservative at the box's edges). This is the same
inequality check, with the same radius (``margin_m``), that the proposed planner uses for
its control points and forearm line, so the comparison measures the search space, not the
collision checker. pinocchio + coal would give exact capsule–box distances at a higher
cost per call, and MuJoCo would need collision geometry that belongs to the simulation;
neither changes what the benchmark compares. Self-collisions and the torso are not
checked (the obstacles are in front of the arm).

**Goal.** The proposed planner's goal postures (:meth:`ArmModel.postures_at`: IK of the
hand to the goal box centre from the stored postures nearest it, every link clear); up
to ``max_goals`` of them form the goal region (``GoalStates``) of RRTConnect and RRT*.
PRM* gets the one nearest the start: a goal of several states deadlocks OMPL 2.0.1's PRM
when the validity checker is Python (PRM checks goals in a second thread that waits for
the interpreter lock). IK time counts as planning time and is reported apart
(``ik_time_s``).

**Resolution.** States are checked with :meth:`ArmModel.capsules_clear` (the real-arm
mode's capsules) and motions every ``MOTION_STEP_RAD`` (0.02 rad), the proposed planner's
resolution. RRT* and PRM* stop at their first solution (``first_solution_s``) and then
refine it until the time limit; the path returned is the one at the limit.

**Result.** Success means an exact path within the time limit; the hand's and elbow's
Cartesian path lengths (Eq. 5.3) are measured along the joint path interpolated every
``cost_step_rad``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pps_bt.planning.arm_model import MOTION_STEP_RAD, arm_model
from pps_bt.planning.control_points import ControlPoints, control_points
from pps_bt.planning.cost import path_cost
from pps_bt.planning.errors import SceneError, UnknownPlannerError
from pps_bt.planning.ompl_rrtstar import seed_ompl
from pps_bt.planning.scene import Scene, segment_hits_aabb
from pps_bt.planning.status import PlanStatus

__all__ = ["CSPACE_PLANNERS", "CSpacePlan", "CSpacePlanner"]

FloatArray = npt.NDArray[np.float64]

CSPACE_PLANNERS: tuple[str, ...] = ("rrtstar", "prmstar", "rrtconnect")
"""Names of the C-space planners."""

_EMPTY3 = np.zeros((0, 3))
_EMPTY3.flags.writeable = False


def _planner_factory(name: str) -> Callable[[object], object]:
    import ompl.geometric as og

    table: dict[str, Callable[[object], object]] = {
        "rrtstar": og.RRTstar,
        "prmstar": og.PRMstar,
        "rrtconnect": og.RRTConnect,
    }
    return table[name]


@dataclass(frozen=True)
class CSpacePlan:
    """Outcome of a C-space planning call.

    Attributes:
        planner: planner name.
        status: how it ended.
        message: why it failed (empty on success).
        path_q: joint path, shape (N, dof) [rad] ((0, dof) on failure).
        hand_m: hand positions along the path interpolated, shape (M, 3) [m].
        elbow_m: elbow positions along it, shape (M, 3) [m].
        plan_time_s: wall time, IK included [s].
        ik_time_s: of which goal IK [s].
        first_solution_s: wall time to the first exact solution, IK included [s] (NaN on
            failure); the asymptotically optimal planners then refine until the limit.
    """

    planner: str
    status: PlanStatus
    message: str
    path_q: FloatArray = field(default_factory=lambda: np.zeros((0, 10)))
    hand_m: FloatArray = field(default_factory=lambda: _EMPTY3)
    elbow_m: FloatArray = field(default_factory=lambda: _EMPTY3)
    plan_time_s: float = 0.0
    ik_time_s: float = 0.0
    first_solution_s: float = float("nan")

    def __post_init__(self) -> None:
        for name in ("path_q", "hand_m", "elbow_m"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def success(self) -> bool:
        """Whether a collision-free joint path was found."""
        return self.status is PlanStatus.SOLVED

    @property
    def cost_hand_m(self) -> float:
        """Eq. 5.3 for the hand along the joint path [m]."""
        return path_cost(self.hand_m)

    @property
    def cost_elbow_m(self) -> float:
        """Eq. 5.3 for the elbow along the joint path [m]."""
        return path_cost(self.elbow_m)


class CSpacePlanner:
    """One OMPL C-space planner over the arm's joints, checked against the scene's boxes.

    Args:
        name: ``"rrtstar"``, ``"prmstar"`` or ``"rrtconnect"``.
        arm: kinematics (torso + arm of the right side by default).
        margin_m: capsule radius of every link [m] (the proposed planner's margin).
        max_goals: IK goal states handed to the planner.
        simplify_s: time for OMPL's path simplifier after a solution [s] (MoveIt simplifies).
        cost_step_rad: interpolation step for measuring Cartesian path cost [rad].

    Raises:
        UnknownPlannerError: ``name`` is not one of :data:`CSPACE_PLANNERS`.
    """

    def __init__(
        self,
        name: str,
        arm: ControlPoints | None = None,
        margin_m: float = 0.03,
        max_goals: int = 5,
        simplify_s: float = 0.2,
        cost_step_rad: float = 0.02,
    ) -> None:
        if name not in CSPACE_PLANNERS:
            raise UnknownPlannerError(
                f"unknown C-space planner {name!r}; known: {list(CSPACE_PLANNERS)}"
            )
        if not (margin_m >= 0 and math.isfinite(margin_m)):
            raise SceneError(f"margin_m={margin_m} must be >= 0 [m]")
        self.name = name
        self.arm = arm if arm is not None else control_points("right", True)
        self.margin_m = margin_m
        self.max_goals = max_goals
        self.simplify_s = simplify_s
        self.cost_step_rad = cost_step_rad

    # ------------------------------------------------------------------ geometry

    def link_segments(
        self, q: Sequence[float] | FloatArray
    ) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """Capsule axes (upper arm, forearm, hand) at ``q`` [rad], as point pairs [m]."""
        p = self.arm.positions(q)
        pts = [p["shoulder"], p["elbow"], p["wrist"], p["hand"]]
        tup = [tuple(float(v) for v in x) for x in pts]
        return [(tup[0], tup[1]), (tup[1], tup[2]), (tup[2], tup[3])]

    def in_collision(
        self, q: Sequence[float] | FloatArray, boxes: Sequence[tuple[float, ...]]
    ) -> bool:
        """Whether any link capsule at ``q`` touches a box (boxes already grown by the radius)."""
        for a, b in self.link_segments(q):
            for box in boxes:
                if segment_hits_aabb(a, b, box):  # type: ignore[arg-type]
                    return True
        return False

    # ------------------------------------------------------------------ planning

    def plan(
        self,
        scene: Scene,
        q_start: Sequence[float] | FloatArray | None = None,
        time_limit_s: float = 10.0,
    ) -> CSpacePlan:
        """Plan a joint path from ``q_start`` [rad] (home if None) to a hand IK goal.

        Returns a failed result, never raises, on bad input, collisions at the start, no
        IK goal, timeout or OMPL errors.
        """
        t0 = time.perf_counter()
        arm = self.arm

        def fail(status: PlanStatus, msg: str, ik: float = 0.0) -> CSpacePlan:
            return CSpacePlan(
                self.name,
                status,
                msg,
                np.zeros((0, arm.dof)),
                plan_time_s=time.perf_counter() - t0,
                ik_time_s=ik,
            )

        if not (
            isinstance(time_limit_s, int | float)
            and math.isfinite(time_limit_s)
            and time_limit_s > 0
        ):
            return fail(PlanStatus.INVALID_INPUT, f"time_limit_s={time_limit_s!r} must be > 0 s")
        q0 = arm.home() if q_start is None else np.asarray(q_start, dtype=float).reshape(-1)
        if q0.shape != (arm.dof,) or not np.all(np.isfinite(q0)):
            return fail(PlanStatus.INVALID_INPUT, f"q_start must be {arm.dof} finite angles [rad]")
        if np.any(q0 < arm.lower - 1e-9) or np.any(q0 > arm.upper + 1e-9):
            return fail(PlanStatus.INVALID_INPUT, "q_start lies outside the URDF joint limits")
        pair = scene.overlapping_pair()
        if pair is not None:
            return fail(PlanStatus.INVALID_INPUT, f"boxes {pair[0]!r} and {pair[1]!r} overlap")
        boxes = scene.aabbs(self.margin_m)
        if self.in_collision(q0, boxes):
            return fail(PlanStatus.START_IN_COLLISION, "the arm at q_start touches an obstacle")
        goals = self._ik_goals(scene, q0, boxes)
        ik_time = time.perf_counter() - t0
        if not goals:
            return fail(
                PlanStatus.GOAL_UNREACHABLE,
                "no arm posture by IK puts the hand at the goal with every link clear",
                ik_time,
            )
        remaining = t0 + time_limit_s - time.perf_counter()
        if remaining <= 0:
            return fail(PlanStatus.TIMEOUT, "the time limit was spent on goal IK", ik_time)
        try:
            return self._solve(q0, goals, boxes, remaining, t0, ik_time)
        except Exception as exc:  # noqa: BLE001 - nothing from inside OMPL may escape
            return fail(
                PlanStatus.PLANNER_ERROR, f"OMPL failed: {type(exc).__name__}: {exc}", ik_time
            )

    def _ik_goals(
        self, scene: Scene, q0: FloatArray, boxes: Sequence[tuple[float, float, float, float,
                                                                   float, float]]
    ) -> list[FloatArray]:
        """The proposed planner's goal postures (:meth:`ArmModel.postures_at`), nearest first."""
        model = arm_model(self.arm.side, self.arm.with_torso)
        goals, _ = model.postures_at(scene.goal.centre_m, boxes, self.max_goals, q_near=q0)
        return goals

    def _solve(
        self,
        q0: FloatArray,
        goals: list[FloatArray],
        boxes: Sequence[tuple[float, ...]],
        time_left_s: float,
        t0: float,
        ik_time: float,
    ) -> CSpacePlan:
        import ompl.base as ob
        import ompl.geometric as og

        deadline = time.perf_counter() + time_left_s
        seed_ompl(0)
        arm = self.arm
        space = ob.RealVectorStateSpace(arm.dof)
        bounds = ob.RealVectorBounds(arm.dof)
        for k in range(arm.dof):
            bounds.setLow(k, float(arm.lower[k]))
            bounds.setHigh(k, float(arm.upper[k]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        dof = arm.dof
        q_buf = np.empty(dof)

        model = arm_model(arm.side, arm.with_torso)

        def valid(state: object) -> bool:
            for k in range(dof):
                q_buf[k] = state[k]  # type: ignore[index]
            return model.capsules_clear(q_buf, boxes)  # type: ignore[arg-type]

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        # the proposed planner's motion resolution: OMPL steps by L2 distance, which bounds
        # every joint's step by the same amount
        si.setStateValidityCheckingResolution(MOTION_STEP_RAD / space.getMaximumExtent())
        start = space.allocState()
        for k in range(dof):
            start[k] = float(q0[k])
        ss.setStartState(start)
        # a goal region of every IK solution found; PRM* gets the one nearest the start, as
        # OMPL's PRM deadlocks on a multi-state goal when the validity checker is Python
        ordered = sorted(goals, key=lambda g: float(np.linalg.norm(g - q0)))
        if self.name == "prmstar":
            ordered = ordered[:1]
        goal_states = ob.GoalStates(si)
        for g in ordered:
            st = space.allocState()
            for k in range(dof):
                st[k] = float(g[k])
            goal_states.addState(st)
        ss.setGoal(goal_states)
        objective = ob.PathLengthOptimizationObjective(si)
        # any path satisfies the objective first, so RRT* and PRM* return at their first
        # solution; then the threshold goes back to "never satisfied" and they refine
        objective.setCostThreshold(ob.Cost(math.inf))
        ss.setOptimizationObjective(objective)
        planner = _planner_factory(self.name)(si)
        ss.setPlanner(planner)
        ss.setup()
        ss.solve(float(time_left_s))
        first = time.perf_counter() - t0 if ss.haveExactSolutionPath() else float("nan")
        left = deadline - time.perf_counter()
        if self.name != "rrtconnect" and ss.haveExactSolutionPath() and left > 1e-3:
            objective.setCostThreshold(ob.Cost(0.0))
            ss.solve(float(left))  # RRT* / PRM* keep their graph and refine to the limit
        if not ss.haveExactSolutionPath():
            return CSpacePlan(
                self.name,
                PlanStatus.TIMEOUT,
                f"{self.name} found no joint path within the limit",
                np.zeros((0, dof)),
                plan_time_s=time.perf_counter() - t0,
                ik_time_s=ik_time,
            )
        if self.simplify_s > 0:
            ss.simplifySolution(self.simplify_s)
        path = ss.getSolutionPath()
        qs = np.array(
            [[path.getState(i)[k] for k in range(dof)] for i in range(path.getStateCount())]
        )
        plan_time = time.perf_counter() - t0
        dense = _densify(qs, self.cost_step_rad)
        hand = np.empty((len(dense), 3))
        elbow = np.empty((len(dense), 3))
        for i, q in enumerate(dense):
            p = arm.positions(q)
            hand[i] = p["hand"]
            elbow[i] = p["elbow"]
        return CSpacePlan(self.name, PlanStatus.SOLVED, "", qs, hand, elbow, plan_time, ik_time,
                          first)


def _densify(qs: FloatArray, step: float) -> FloatArray:
    out = [qs[0]]
    for a, b in zip(qs[:-1], qs[1:], strict=True):
        n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / step)))
        for j in range(1, n + 1):
            out.append(a + (b - a) * (j / n))
    return np.array(out)
