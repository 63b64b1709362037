"""Reach: bring one hand to a pose, straight when the way is clear, planned when not.

:class:`ReachSkill` moves a :class:`~pps_bt.skills.arm.ReactiveArm` (PPS and touch bound
every period of it) to a :class:`ReachGoal`:

* **Reachability** first: a goal outside the arm's workspace (:func:`pps_bt.grasping.
  default_reach`, forward-kinematics bounds) fails UNREACHABLE at the first step, with the
  arm held where it was.
* **Clear way**: when the segment from the hand to the goal keeps ``hand_clearance_m``
  from every OPC object (the reached object and the table excepted), the hand follows a
  minimum-jerk straight line (:class:`~pps_bt.skills.cartesian_line.CartesianLine`).
* **Obstacles in the way**: the multiple-Cartesian-point planner
  (:class:`pps_bt.planning.MultiPointPlanner`, Algorithm 3) plans in a worker thread on
  the OPC's scene; the arm holds meanwhile. The plan is timed by
  :func:`pps_bt.planning.trajectory_from_plan` and tracked as a
  :class:`~pps_bt.control.targets.PlannerPathTarget` (elbow and forearm midpoint in their
  bands), then a short line brings the hand onto the exact goal pose.
* **Re-planning**: when tracking stalls (:attr:`ArmState.stalled`) or an OPC object moves
  by more than ``scene_change_m`` (or a new one appears), the skill re-checks the way and
  plans again, up to ``max_attempts`` motions in all; then it fails STALLED (or NO_PLAN when
  the planner found nothing). Past ``goal.time_limit_s`` it fails TIMEOUT.

**When a plan becomes visible (the determinism rule).** Plans run in a
:class:`~pps_bt.skills.worker.Worker`: a plan requested at backend time :math:`t_r` is
taken up at the first step with backend time :math:`\\ge t_r +` ``plan_latency_s``,
never earlier however fast the worker was, and never later: a worker still busy then is
waited for (wall time passes, backend time does not), up to ``plan_wall_timeout_s``, after
which the plan counts as NO_PLAN. With a seeded planner the skill's decisions depend on
backend time only, whatever the machine's speed.
"""

from __future__ import annotations

import types
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.control.targets import PlannerPathTarget
from pps_bt.robot import Side
from pps_bt.skills.arm import ReactiveArm
from pps_bt.skills.cartesian_line import check_pose
from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    SkillBase,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)
from pps_bt.skills.worker import Job, JobStatus, Worker

__all__ = ["ReachConfig", "ReachGoal", "ReachOutcome", "ReachSkill", "arms_by_side"]

_GOAL_NAME = "__reach_goal__"


@dataclass(frozen=True)
class ReachGoal:
    """Where a hand should go.

    Attributes:
        side: the arm, ``"right"`` or ``"left"``.
        T_root_hand: (4, 4) goal pose of the hand frame (``{r,l}_hand_dh_frame``), root
            frame [m].
        position_tolerance_m: success when the measured hand is this close [m].
        orientation_tolerance_rad: ... and its orientation this close [rad].
        orientation: track and check the orientation (False: position only).
        time_limit_s: fail TIMEOUT after this long [s].
        peak_speed_m_s: peak hand speed of the straight and planned motions [m/s].
        target_object: the OPC object the hand reaches for (not an obstacle), or None.
    """

    side: Side
    T_root_hand: np.ndarray
    position_tolerance_m: float = 0.01
    orientation_tolerance_rad: float = 0.2
    orientation: bool = True
    time_limit_s: float = 15.0
    peak_speed_m_s: float = 0.15
    target_object: str | None = None

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise SkillGoalError(f"reach side {self.side!r} unknown: use 'right' or 'left'")
        object.__setattr__(self, "T_root_hand", check_pose(self.T_root_hand, "reach goal"))
        for name in ("position_tolerance_m", "orientation_tolerance_rad", "time_limit_s",
                     "peak_speed_m_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise SkillGoalError(f"ReachGoal.{name} must be finite and > 0, got {v}")

    @classmethod
    def at(cls, side: Side, p_root: Iterable[float], R_root_hand: np.ndarray | None = None,
           **kwargs: Any) -> ReachGoal:
        """A goal from a position (3,) [m] and an orientation (3, 3), or position only when
        ``R_root_hand`` is None."""
        T = np.eye(4)
        try:
            T[:3, 3] = np.asarray(list(p_root), dtype=float)
            if R_root_hand is not None:
                T[:3, :3] = np.asarray(R_root_hand, dtype=float)
        except (TypeError, ValueError):
            raise SkillGoalError(f"reach goal needs a (3,) position and a (3, 3) rotation, "
                                 f"got {p_root!r}, {R_root_hand!r}") from None
        if R_root_hand is None:
            kwargs.setdefault("orientation", False)
        return cls(side, T, **kwargs)


@dataclass(frozen=True)
class ReachOutcome:
    """What a reach achieved (the :attr:`SkillResult.value`).

    Attributes:
        T_root_hand: (4, 4) measured hand pose at the end [m].
        position_error_m: distance to the goal position [m].
        orientation_error_rad: angle to the goal orientation [rad].
        planned: the last motion followed a planner path.
        motions: motions started (lines and plans).
        plans: planner calls made.
    """

    T_root_hand: np.ndarray = field(repr=False)
    position_error_m: float
    orientation_error_rad: float
    planned: bool
    motions: int
    plans: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_root_hand", readonly(self.T_root_hand))


@dataclass(frozen=True)
class ReachConfig:
    """Settings of :class:`ReachSkill`.

    Attributes:
        hand_clearance_m: the straight line must keep this far from OPC objects [m].
        max_attempts: motions (lines or plans) before STALLED / NO_PLAN.
        plan_latency_s: backend time between a plan request and its use [s].
        plan_wall_timeout_s: how long a step waits for a planner still busy at its latency
            [s of wall time] before the plan counts as failed.
        scene_change_m: an OPC object moving this far re-plans [m].
        goal_box_m: edge of the planner's goal box around the goal position [m].
        table: the table as a planner box, or None (then only the OPC's objects).
        planner_seed: seed of the planner.
    """

    hand_clearance_m: float = 0.04
    max_attempts: int = 3
    plan_latency_s: float = 0.5
    plan_wall_timeout_s: float = 20.0
    scene_change_m: float = 0.03
    goal_box_m: float = 0.06
    table: Any = None
    planner_seed: int = 0


def arms_by_side(arms: ReactiveArm | Mapping[str, ReactiveArm]) -> dict[str, ReactiveArm]:
    """``side -> arm`` from one arm or a mapping of them."""
    if isinstance(arms, ReactiveArm):
        return {arms.side: arms}
    out = dict(arms)
    for side, arm in out.items():
        if not isinstance(arm, ReactiveArm) or arm.side != side:
            raise SkillGoalError(f"arms[{side!r}] must be the ReactiveArm of that side")
    return out


class ReachSkill(SkillBase[ReachOutcome]):
    """Reach a hand pose (see the module docstring).

    Args:
        arms: the arm, or ``side -> arm`` for both.
        opc: where obstacles come from (``objects()`` with name, position, dimensions,
            orientation, present); None: no obstacles known, every reach is a line.
        config: the skill's settings.
        planners: ``side -> MultiPointPlanner`` to use (built lazily in the worker if
            absent: the first build on a machine estimates the workspace, ~9 s).
    """

    name = "reach"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any = None,
                 config: ReachConfig | None = None,
                 planners: Mapping[str, Any] | None = None) -> None:
        super().__init__()
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else ReachConfig()
        self._planners: dict[str, Any] = dict(planners or {})
        self._worker: Worker | None = None
        self._job: Job[Any] | None = None
        self._goal: ReachGoal | None = None

    # -- Skill protocol ----------------------------------------------------------------
    @property
    def goal(self) -> ReachGoal | None:
        """The goal being worked on."""
        return self._goal

    def start(self, goal: ReachGoal) -> None:
        """Begin a reach (replaces one in progress); checks reachability at the first step."""
        self._check_goal(goal, ReachGoal, self.arms)
        self._drop_plan()
        self._goal = goal
        self._arm = self.arms[goal.side]
        self._t_start = float(self._arm.backend.time)
        self._status = SkillStatus.RUNNING
        self._result = None
        self._motions = self._plans = 0
        self._planned = False
        self._phase = "check"
        self._scene_seen: dict[str, np.ndarray] = {}
        self._last_plan_failed = ""

    def cancel(self) -> None:
        """Hold the hand where it is and end CANCELLED (nothing if already done)."""
        if self._status is not SkillStatus.RUNNING:
            return
        self._drop_plan()
        self._arm.hold()
        self._finish(SkillStatus.CANCELLED, None, "cancelled")

    def step(self, obs: Observation) -> SkillStatus:
        """One period of the reach (never blocks; the arm is stepped by its owner)."""
        if self._status is not SkillStatus.RUNNING or self._goal is None:
            return self._status
        goal, arm, t = self._goal, self._arm, float(obs.time)
        if self._phase == "check":
            from pps_bt.grasping import default_reach

            if not default_reach(goal.side)(goal.side, goal.T_root_hand):
                arm.hold()
                return self._fail(FailureReason.UNREACHABLE,
                                  f"goal {np.round(goal.T_root_hand[:3, 3], 3).tolist()} m is "
                                  f"outside the {goal.side} arm's workspace")
            self._next_motion(t)
            return self._status
        state = arm.state
        if state is not None and state.path_done and self._phase in ("line", "final") \
                and self._reached(state.goal_error_m, state.goal_angle_rad):
            return self._finish(SkillStatus.SUCCEEDED, None,
                                f"reached within {state.goal_error_m * 1e3:.1f} mm, "
                                f"{np.rad2deg(state.goal_angle_rad):.1f} deg")
        if t - self._t_start > goal.time_limit_s:
            self._drop_plan()
            arm.hold()
            err = state.goal_error_m if state else float("nan")
            return self._fail(FailureReason.TIMEOUT, f"not there after {goal.time_limit_s} s "
                              f"({err * 1e3:.0f} mm away)")
        if self._phase == "planning":
            return self._poll_plan(t)
        if state is None:
            return self._status
        if self._phase == "path" and state.path_done:
            self._phase = "final"
            arm.move_to(goal.T_root_hand, goal.peak_speed_m_s, orientation=goal.orientation)
            return self._status
        stalled = state.stalled or self._turn_stalled(t, state.goal_angle_rad, state.path_done)
        if stalled or self._scene_changed():
            why = "stalled" if stalled else "scene changed"
            if self._motions >= self.config.max_attempts:
                arm.hold()
                return self._fail(FailureReason.STALLED,
                                  f"{why} {state.goal_error_m * 1e3:.0f} mm from the goal after "
                                  f"{self._motions} motions")
            self._next_motion(t)
        return self._status

    def _turn_stalled(self, t: float, angle_rad: float, path_done: bool) -> bool:
        """The hand is at the goal position but its orientation stopped improving (the pose
        is out of the wrist's range there): no better by 0.02 rad in ``stall_window_s``."""
        g = self._goal
        assert g is not None
        if not (g.orientation and path_done) or angle_rad <= g.orientation_tolerance_rad:
            self._turn_best = (t, angle_rad)
            return False
        t_best, best = getattr(self, "_turn_best", (t, angle_rad))
        if angle_rad < best - 0.02:
            self._turn_best = (t, angle_rad)
            return False
        if t - t_best >= self._arm.config.stall_window_s:
            self._turn_best = (t, angle_rad)
            return True
        return False

    # -- motions -----------------------------------------------------------------------
    def _reached(self, err_m: float, angle_rad: float) -> bool:
        g = self._goal
        assert g is not None
        return err_m <= g.position_tolerance_m and (
            not g.orientation or angle_rad <= g.orientation_tolerance_rad)

    def _obstacles(self) -> list[Any]:
        if self.opc is None or self._goal is None:
            return []
        out = []
        for o in self.opc.objects():
            if getattr(o, "name", None) == self._goal.target_object:
                continue
            if getattr(o, "present", True) is False or getattr(o, "position", None) is None:
                continue
            if getattr(o, "dimensions", None) is None:
                continue
            out.append(o)
        return out

    def _snapshot(self) -> dict[str, np.ndarray]:
        return {str(o.name): np.asarray(o.position, dtype=float) for o in self._obstacles()}

    def _scene_changed(self) -> bool:
        if self.opc is None:
            return False
        now = self._snapshot()
        if set(now) - set(self._scene_seen):
            return True
        return any(float(np.linalg.norm(p - self._scene_seen[n])) > self.config.scene_change_m
                   for n, p in now.items() if n in self._scene_seen)

    def _way_is_clear(self) -> bool:
        from pps_bt.planning import scene_from_objects, segment_hits_aabb

        goal = self._goal
        assert goal is not None
        objs = self._obstacles()
        if not objs:
            return True
        stub = types.SimpleNamespace(name=_GOAL_NAME, position=goal.T_root_hand[:3, 3],
                                     dimensions=None)
        scene = scene_from_objects([*objs, stub], _GOAL_NAME)
        a = tuple(float(v) for v in self._arm.hand_pose[:3, 3])
        b = tuple(float(v) for v in goal.T_root_hand[:3, 3])
        return not any(segment_hits_aabb(a, b, box)  # type: ignore[arg-type]
                       for box in scene.aabbs(self.config.hand_clearance_m))

    def _next_motion(self, t: float) -> None:
        goal = self._goal
        assert goal is not None
        self._motions += 1
        self._scene_seen = self._snapshot()
        if self._way_is_clear():
            self._planned = False
            self._phase = "line"
            self._arm.move_to(goal.T_root_hand, goal.peak_speed_m_s, orientation=goal.orientation)
            return
        self._arm.hold()
        self._request_plan(t)

    def _request_plan(self, t: float) -> None:
        from pps_bt.planning import scene_from_objects

        goal = self._goal
        assert goal is not None
        stub = types.SimpleNamespace(name=_GOAL_NAME, position=goal.T_root_hand[:3, 3],
                                     dimensions=None)
        scene = scene_from_objects([*self._obstacles(), stub], _GOAL_NAME,
                                   goal_size_m=self.config.goal_box_m, table=self.config.table)
        ctrl = self._arm.controller
        q_all = self._arm.backend.joint_positions()
        names = ctrl.config.chain_joint_names  # torso + arm, the planner's order
        q = np.array([q_all[n] for n in names])
        if self._worker is None:
            backend = self._arm.backend
            self._worker = Worker(lambda: float(backend.time), threads=1)
        side = goal.side
        self._job = self._worker.submit(lambda: self._plan(side, scene, q),
                                        self.config.plan_latency_s, "reach plan",
                                        self.config.plan_wall_timeout_s)
        self._plans += 1
        self._phase = "planning"

    def _plan(self, side: str, scene: Any, q: np.ndarray) -> Any:
        from pps_bt.planning import ControlPoints, MultiPointPlanner

        planner = self._planners.get(side)
        if planner is None:
            planner = MultiPointPlanner(arm=ControlPoints(side),  # type: ignore[arg-type]
                                        seed=self.config.planner_seed)
            self._planners[side] = planner
        return planner.plan(scene, q)

    def _poll_plan(self, t: float) -> SkillStatus:
        from pps_bt.planning import trajectory_from_plan

        goal = self._goal
        assert goal is not None
        job = self._job
        assert job is not None
        status = job.poll(t)
        if status is JobStatus.RUNNING:
            return self._status
        self._job = None
        if status is JobStatus.DONE:
            plan = job.value
            why = plan.message
        else:  # a planner crash or a hung planner is a failed plan here
            plan = None
            why = f"planner error: {job.error}"
        if plan is None or not plan.success:
            if self._motions >= self.config.max_attempts:
                return self._fail(FailureReason.NO_PLAN, f"no plan after {self._plans} "
                                  f"tries: {why}")
            self._motions += 1
            self._request_plan(t)
            return self._status
        traj = trajectory_from_plan(plan, peak_speed_m_s=goal.peak_speed_m_s)
        R = goal.T_root_hand[:3, :3] if goal.orientation else None
        self._arm.follow(PlannerPathTarget(traj, R_root_hand=R), traj.duration_s,
                         goal.T_root_hand)
        self._planned = True
        self._phase = "path"
        return self._status

    # -- endings -----------------------------------------------------------------------
    def _drop_plan(self) -> None:
        if self._job is not None:
            self._job.cancel()
            self._job = None

    def _fail(self, reason: FailureReason, message: str) -> SkillStatus:
        return self._finish(SkillStatus.FAILED, reason, message)

    def _finish(self, status: SkillStatus, reason: FailureReason | None,
                message: str) -> SkillStatus:
        arm = self._arm
        T = arm.hand_pose
        assert self._goal is not None
        G = self._goal.T_root_hand
        from scipy.spatial.transform import Rotation

        angle = float(np.linalg.norm(Rotation.from_matrix(T[:3, :3].T @ G[:3, :3]).as_rotvec()))
        outcome = ReachOutcome(T, float(np.linalg.norm(T[:3, 3] - G[:3, 3])), angle,
                               self._planned, self._motions, self._plans)
        self._status = status
        self._result = SkillResult(status, reason, message, self._t_start,
                                   float(arm.backend.time), outcome)
        return status
