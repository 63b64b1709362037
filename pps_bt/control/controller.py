"""The reactive reaching-with-avoidance controller (thesis §3.2.4, §4.2.5, §5.2.4) on mink.

Every control period :math:`T_S` the controller reads the joint positions, the target and
the PPS / tactile points and

1. builds Eq. (3.2) as a QP with mink: a frame task for the hand (gain 1: the one-step-ahead
   error), a light posture task that settles the redundant DoFs, position limits, velocity
   limits, the PPS-reshaped velocity bounds (:class:`~pps_bt.control.pps_limit.PPSLimit`,
   Eq. 4.4) and the tolerance bands of Eq. (5.2)
   (:class:`~pps_bt.control.multi_target.ToleranceBandLimit`);
2. solves it with DAQP through qpsolvers; if infeasible, retries without the bands
   (avoidance has priority over the extra targets), and if still infeasible or the solver
   fails, answers with a controlled stop (:func:`~pps_bt.control.safe_stop.safe_stop_velocity`);
3. smooths the velocities with a minimum-jerk filter, clips them back into the step's bounds
   and integrates them into position references for the position-direct servos.

Without tolerance bands (the usual period) steps 1-2 take a hand-written fast path with the
same problem and solution (``ControllerConfig.fast_step``, tested against mink to 1e-10):
the QP assembled in one compiled call (:class:`~pps_bt.control.fast_step.FastProblemBuilder`)
and solved by DAQP on preallocated arrays (:class:`~pps_bt.control.problem.BoxQPSolver`);
mink's tasks and limits remain the reference and the path for problems with bands.

It controls one arm, with or without the torso (7 or 10 DoF, :class:`ControllerConfig`);
the other joints are read but held. The iCub URDF's velocity limits (50000 rad/s) are not
physical; the bound used is the published one, ±25 deg/s (thesis §3.2.4).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import mink
import mujoco
import numpy as np

from pps_bt.arrays import readonly as _ro
from pps_bt.control.control_model import CONTROL_POINTS, control_model, point_position, point_sites
from pps_bt.control.errors import (
    ControllerConfigError,
    TargetError,
    UnknownFrameError,
    UnreachableTargetError,
)
from pps_bt.control.fast_step import FastProblemBuilder, compose_q, supports
from pps_bt.control.integrator import PositionIntegrator
from pps_bt.control.min_jerk import MinJerkFilter
from pps_bt.control.multi_target import ToleranceBandLimit
from pps_bt.control.pps_limit import (
    AVOIDANCE_RULES,
    AvoidancePoint,
    AvoidanceRule,
    PPSLimit,
    VelocityBounds,
)
from pps_bt.control.problem import (
    BoxQPSolver,
    ControlProblem,
    QPResult,
    build_problem,
    check_solver,
    limit_box,
    solve_qp,
)
from pps_bt.control.safe_stop import safe_stop_velocity
from pps_bt.control.targets import TargetSample
from pps_bt.robot import Side, arm_joint_names

__all__ = ["ControllerConfig", "ControlStatus", "ControlCommand", "ReactiveController"]

ControlStatus = Literal["ok", "bands_relaxed", "safe_stop"]


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of :class:`ReactiveController` (defaults: the thesis' published values).

    Attributes:
        side: arm to control, ``"right"`` or ``"left"``.
        with_torso: control the 3 torso joints too (10 DoF) or hold them (7 DoF).
        dt: control period :math:`T_S` [s] (thesis: 20 ms).
        max_joint_speed: nominal bound :math:`V_U = -V_L` [rad/s] (thesis: 25 deg/s; the
            URDF's 50000 is not a real limit).
        avoidance_speed: :math:`V_C` [rad/s] of Eq. (3.4) under the published rule
            (react-control: 50 deg/s).
        avoidance_rule: ``"published"`` (Eq. 3.4 as in react-control) or ``"normalised"``
            (the same direction scaled so the point retreats at ``retreat_speed`` x K a,
            see :mod:`pps_bt.control.pps_limit`).
        retreat_speed: :math:`V_C` [m/s] of the normalised rule: the speed at which a PPS
            point recedes along its normal at K a = 1.
        visual_gain: :math:`K` of Eq. (4.4) for visual PPS points (0.5).
        tactile_gain: :math:`K` for tactile super-contacts (1.5, 3x visual).
        task_gain: share of the hand error one step asks to remove, in (0, 1]. 1 is Eq.
            (3.2)'s dead-beat one-step-ahead error; with the minimum-jerk filter in the
            loop that oscillates, so the reference of each step is the target approached
            by this share (0.3: settles in 0.3 s, circle lag 2.6 mm, see docs/control.md).
        position_cost: weight of the hand position error [1/m].
        orientation_cost: weight of the hand orientation error [1/rad].
        posture_cost: weight pulling every joint toward the reset posture [1/rad]; small,
            it only picks among equally good solutions of the redundant arm.
        damping: mink Levenberg-Marquardt damping on the step: regularises singularities
            and damps null-space motion (at 1e-6 the minimum-jerk filter and the redundant
            DoFs sustained a 3 deg/s ripple on the circle; 1e-3 removes it).
        position_limit_gain: fraction of the distance to a joint limit one step may cover.
        min_jerk_time_s: trajectory time of the minimum-jerk filter [s]; None: no filter.
        stop_deceleration: speed change per second of a safe stop [rad/s²].
        max_tracking_lag: reference-measurement gap that re-synchronises the integrator [rad].
        solver: qpsolvers solver name.
        fast_step: assemble the band-free QP in one compiled call
            (:class:`~pps_bt.control.fast_step.FastProblemBuilder`, the same problem as
            mink's tasks and limits, tested to 1e-10) and solve it with DAQP on
            preallocated arrays (:class:`~pps_bt.control.problem.BoxQPSolver`); False: the
            mink assembly every period (the reference). Problems with tolerance bands always
            take mink's generic path.
    """

    side: Side = "right"
    with_torso: bool = False
    dt: float = 0.02
    max_joint_speed: float = float(np.deg2rad(25.0))
    avoidance_speed: float = float(np.deg2rad(50.0))
    avoidance_rule: AvoidanceRule = "normalised"
    retreat_speed: float = 3.0
    visual_gain: float = 0.5
    tactile_gain: float = 1.5
    task_gain: float = 0.3
    position_cost: float = 1.0
    orientation_cost: float = 0.1
    posture_cost: float = 1e-2
    damping: float = 1e-3
    position_limit_gain: float = 0.95
    min_jerk_time_s: float | None = 0.1
    stop_deceleration: float = float(np.deg2rad(250.0))
    max_tracking_lag: float = float(np.deg2rad(10.0))
    solver: str = "daqp"
    fast_step: bool = True

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ControllerConfigError(f"side {self.side!r} unknown: use 'right' or 'left'")
        positive = ("dt", "max_joint_speed", "stop_deceleration", "max_tracking_lag")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControllerConfigError(f"{name} must be finite and > 0, got {v}")
        if self.avoidance_rule not in AVOIDANCE_RULES:
            raise ControllerConfigError(f"avoidance_rule {self.avoidance_rule!r} unknown: "
                                        f"use one of {list(AVOIDANCE_RULES)}")
        nonneg = ("avoidance_speed", "retreat_speed", "visual_gain", "tactile_gain",
                  "position_cost", "orientation_cost", "posture_cost", "damping")
        for name in nonneg:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ControllerConfigError(f"{name} must be finite and >= 0, got {v}")
        if not 0 < self.task_gain <= 1:
            raise ControllerConfigError(f"task_gain must be in (0, 1], got {self.task_gain}")
        if not 0 < self.position_limit_gain <= 1:
            raise ControllerConfigError(
                f"position_limit_gain must be in (0, 1], got {self.position_limit_gain}")
        check_solver(self.solver)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The controlled joints, torso first when ``with_torso``."""
        return arm_joint_names(self.side, with_torso=self.with_torso)




@dataclass(frozen=True)
class ControlCommand:
    """What one control period sends to the robot, and why.

    Attributes:
        joint_names: the controlled joints.
        q_ref: (n,) position references for the position-direct servos [rad].
        qdot: (n,) commanded velocity (filtered, inside ``[lower, upper]``) [rad/s].
        qdot_solution: (n,) the QP's solution (or the safe stop) before the filter [rad/s].
        lower: (n,) velocity lower bounds of the step (PPS-reshaped) [rad/s].
        upper: (n,) velocity upper bounds of the step [rad/s].
        status: ``"ok"``, ``"bands_relaxed"`` (the Eq. 5.2 bands were dropped to stay
            feasible) or ``"safe_stop"`` (no feasible step: controlled stop).
        message: why, when the status is not ``"ok"``.
        hand_error_m: distance of the hand from its reference [m], on the model at the
            step's configuration (the servo reference; the robot's hand may lag it).
        band_errors_m: distance of each banded point from its reference [m].
        active_points: number of PPS / tactile points that shaped the bounds.
    """

    joint_names: tuple[str, ...]
    q_ref: np.ndarray = field(repr=False)
    qdot: np.ndarray = field(repr=False)
    qdot_solution: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    status: ControlStatus
    message: str
    hand_error_m: float
    band_errors_m: Mapping[str, float]
    active_points: int

    def __post_init__(self) -> None:
        for name in ("q_ref", "qdot", "qdot_solution", "lower", "upper"):
            object.__setattr__(self, name, _ro(getattr(self, name)))

    def position_targets(self) -> dict[str, float]:
        """``joint name -> q_ref`` [rad], the form the sim's servos take."""
        return {n: float(v) for n, v in zip(self.joint_names, self.q_ref, strict=True)}


def _toward_feasible(v_ok: np.ndarray, v: np.ndarray, G: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The point of the segment ``v_ok → v`` closest to ``v`` that meets ``G x <= h``.

    ``v_ok`` meets the rows (the QP's solution); both ends lie in the step's box, so the
    whole segment does. Returns ``v`` itself when it already meets the rows.
    """
    gv = G @ v
    if (gv <= h + 1e-12).all():
        return v
    g_ok = G @ v_ok
    d = gv - g_ok
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(d > 1e-15, (h - g_ok) / d, np.inf)
    a = float(np.clip(alpha.min(), 0.0, 1.0))
    return np.asarray(v_ok + a * (v - v_ok))


class ReactiveController:
    """Reaching with whole-arm avoidance, one QP per control period.

    Args:
        config: the settings.

    Example:
        >>> ctrl = ReactiveController(ControllerConfig(with_torso=True))  # doctest: +SKIP
        >>> ctrl.reset(q)                                # joint name -> [rad]
        >>> cmd = ctrl.step(q, target.sample(t), pps_points)
        >>> world.set_position_targets(cmd.position_targets())
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = cfg = config if config is not None else ControllerConfig()
        self.model = control_model()
        self.configuration = mink.Configuration(self.model)
        self.joint_names: tuple[str, ...] = cfg.joint_names
        self.dofs = np.array([self.model.joint(n).dofadr[0] for n in self.joint_names], dtype=int)
        self._qpos = np.array([self.model.joint(n).qposadr[0] for n in self.joint_names], dtype=int)
        jids = [self.model.joint(n).id for n in self.joint_names]
        self.q_lower = _ro(self.model.jnt_range[jids, 0])
        self.q_upper = _ro(self.model.jnt_range[jids, 1])
        self.max_speed = _ro(np.full(len(self.joint_names), cfg.max_joint_speed))
        self._all_joints = {self.model.joint(i).name: int(self.model.jnt_qposadr[i])
                            for i in range(self.model.njnt)}
        self.hand_site = f"{cfg.side[0]}_hand"
        self.hand_task = mink.FrameTask(self.hand_site, "site", cfg.position_cost,
                                        cfg.orientation_cost, gain=cfg.task_gain)
        self.posture_task = mink.PostureTask(self.model, cost=cfg.posture_cost)
        self.position_limit = mink.ConfigurationLimit(self.model, gain=cfg.position_limit_gain)
        self.velocity_limit = mink.VelocityLimit(
            self.model, {n: cfg.max_joint_speed for n in self.joint_names})
        self.pps_limit = PPSLimit(
            self.model, self.joint_names, cfg.max_joint_speed,
            cfg.retreat_speed if cfg.avoidance_rule == "normalised" else cfg.avoidance_speed,
            cfg.visual_gain, cfg.tactile_gain, cfg.avoidance_rule,
            range_gain=cfg.position_limit_gain, dt=cfg.dt)
        mask = np.zeros(self.model.nv, dtype=bool)
        mask[self.dofs] = True
        self.band_limit = ToleranceBandLimit(self.model, cfg.side, mask)
        # fixed parts of the problem for _assemble_without_bands (the tasks' costs and the
        # limits are set here once; only targets change afterwards)
        self._posture_W = (self.posture_task.cost[:, None] * np.eye(self.model.nv))[:, self.dofs]
        self._posture_W.setflags(write=False)
        self._no_rows = np.zeros((0, len(self.dofs)))
        self._no_h = np.zeros(0)
        self._no_rows.setflags(write=False)
        self._no_h.setflags(write=False)
        v_box = limit_box(self.velocity_limit, self.configuration, cfg.dt, self.dofs)
        if v_box is None or not np.array_equal(v_box[1], self.pps_limit.v_upper):
            raise ControllerConfigError(  # pragma: no cover - both come from max_joint_speed
                "the velocity limit and the PPS limit's nominal box differ")
        if not (self.model.jnt_type[self.model.dof_jntid[self.dofs]]
                == mujoco.mjtJoint.mjJNT_HINGE).all():  # pragma: no cover - iCub: hinges
            raise ControllerConfigError("the controlled joints must all be hinges")
        self._hand_sites = point_sites(self.model, cfg.side, "hand")
        self._orientation_cost = cfg.orientation_cost
        self._target_pose = np.zeros(7)
        self.filter = (MinJerkFilter(len(self.dofs), cfg.dt, cfg.min_jerk_time_s)
                       if cfg.min_jerk_time_s is not None else None)
        self.integrator = PositionIntegrator(self.q_lower, self.q_upper, cfg.dt,
                                             cfg.max_tracking_lag)
        self.reach_m, self._reach_origin_joint = self._reach()
        self._reach_origin_id = self.model.joint(self._reach_origin_joint).id
        self._last = np.zeros(len(self.dofs))
        self._body_ids: dict[tuple[str, ...], np.ndarray] = {}
        self._fast = (FastProblemBuilder(self.configuration, self.hand_task, self.posture_task,
                                         self.position_limit, self.dofs, self.joint_names,
                                         cfg.dt, cfg.damping)
                      if cfg.fast_step and supports(self.model, self.dofs) else None)
        self._box_solver = (BoxQPSolver(len(self.dofs))
                            if cfg.fast_step and cfg.solver == "daqp" else None)
        self._controlled = operator.itemgetter(*self.joint_names)
        self._xanchor = self.configuration.data.xanchor  # views fetched once
        self._site_xmat = self.configuration.data.site_xmat
        self._no_reference = np.zeros(0)
        self._q_keys: tuple[str, ...] | None = None  # _full_q's index of the last names
        self._q_missing: list[str] = list(self.joint_names)  # controlled joints not named
        self._q_adr = np.zeros(0, dtype=int)
        self._q_get: Callable[[Mapping[str, float]], Any] | None = None
        self._q = self.model.qpos0.copy()
        self._held = self._q.copy()
        self.configuration.update(self._q)
        self.posture_task.set_target(self._q)

    # -- state -------------------------------------------------------------------------
    def _full_q(self, q: Mapping[str, float], held: np.ndarray | None = None) -> np.ndarray:
        """Full model configuration from ``q``; with ``held``, only controlled joints are read."""
        full: np.ndarray
        if held is None:
            keys = tuple(q)
            if keys != self._q_keys:  # a loop passes the same names every period
                known = [name for name in keys if name in self._all_joints]
                self._q_adr = np.array([self._all_joints[name] for name in known], dtype=int)
                self._q_get = operator.itemgetter(*known) if known else None
                self._q_missing = [n for n in self.joint_names if n not in keys]
                self._q_keys = keys
            full = self._q.copy()  # finite: every configuration kept was checked
            values = None
            if self._q_get is not None:
                values = self._q_get(q)
                full[self._q_adr] = values
            missing = self._q_missing
        else:
            full = held.copy()
            for name, adr in zip(self.joint_names, self._qpos, strict=True):
                if name in q:
                    full[adr] = float(q[name])
            missing = [n for n in self.joint_names if n not in q]
            values = None
        if missing:
            raise TargetError(f"joint positions lack the controlled joints {missing}")
        try:  # the new values only (a sum of Python floats), else one reduction
            finite = math.isfinite(sum(values))  # type: ignore[arg-type]
        except TypeError:
            finite = math.isfinite(float(full.sum()))
        if not finite:  # the names only on error
            bad = [n for n, a in self._all_joints.items() if not np.isfinite(full[a])]
            raise TargetError(f"joint positions are not finite for {bad}")
        return full

    def reset(self, q: Mapping[str, float], posture: Mapping[str, float] | None = None) -> None:
        """Start from joint positions ``q`` (name -> [rad]); the posture task holds ``posture``.

        Args:
            q: current joint positions; names the model lacks (fingers) are ignored.
            posture: preferred posture for the redundant DoFs; defaults to ``q``.
        """
        self._q = self._full_q(q)
        self._held = self._q.copy()
        self.configuration.update(self._q)
        self.posture_task.set_target(self._full_q(posture) if posture is not None else self._q)
        self.integrator.reset(self._q[self._qpos])
        self._measured = self._q[self._qpos].copy()
        if self.filter is not None:
            self.filter.reset()
        self._last = np.zeros(len(self.dofs))

    def kinematics(self, q: Mapping[str, float]) -> mujoco.MjData:
        """Forward kinematics at the measured joint positions, e.g. to pose the skin for PPS.

        Args:
            q: joint positions, name -> [rad]: every joint of the model it names (the
                others keep their last values); it must hold the controlled joints.

        Returns:
            The configuration's ``MjData`` at ``q`` (``xpos`` / ``xmat`` per body, root
            frame): what :meth:`PeripersonalSpace.evaluate_frames` reads. A :meth:`build`
            at the same configuration reuses these kinematics.

        Raises:
            TargetError: a controlled joint is missing or a position is not finite.
        """
        self.configuration.update(self._full_q(q))
        return self.configuration.data

    @property
    def q(self) -> np.ndarray:
        """Positions of the controlled joints at the last update [rad], shape (n,)."""
        return np.array(self._q[self._qpos], dtype=float)

    def hand_position(self) -> np.ndarray:
        """Hand control point in the root frame at the last update [m], shape (3,)."""
        return point_position(self.configuration.data, self._hand_sites)

    def point_position(self, point: str) -> np.ndarray:
        """A control point (``hand``, ``mp``, ``elbow``) at the last update [m], shape (3,)."""
        return point_position(self.configuration.data,
                              point_sites(self.model, self.config.side, point))

    def link_poses(
        self, links: Sequence[str] = ("r_hand", "r_forearm", "l_hand", "l_forearm")
    ) -> dict[str, np.ndarray]:
        """Poses ``T_root_link`` (4, 4) of links at the last update [m] (what PPS needs)."""
        data = self.configuration.data
        ids = self._body_ids.get(tuple(links))
        if ids is None:
            ids = self._body_ids[tuple(links)] = np.array(
                [self.model.body(name).id for name in links], dtype=int)
        T = np.zeros((len(ids), 4, 4))
        T[:, :3, :3] = data.xmat[ids].reshape(-1, 3, 3)
        T[:, :3, 3] = data.xpos[ids]
        T[:, 3, 3] = 1.0
        return dict(zip(links, T, strict=True))

    def _reach(self) -> tuple[float, str]:
        """Upper bound of the hand's distance from the first controlled joint [m]."""
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        anchors = [data.xanchor[self.model.joint(n).id].copy() for n in self.joint_names]
        anchors.append(data.site_xpos[self._hand_sites[0]].copy())
        steps = np.diff(np.array(anchors), axis=0)
        total = float(np.linalg.norm(steps, axis=1).sum())
        return total, self.joint_names[0]

    def check_target(self, target: TargetSample) -> None:
        """Raise if the sample is unusable: unknown point names or out of reach.

        Raises:
            UnknownFrameError: a banded point is not a control point of the arm.
            UnreachableTargetError: the hand target is farther from the first controlled
                joint than the sum of the arm's link lengths.
        """
        for name in list(target.points) + list(target.band_radius_m):
            if name not in CONTROL_POINTS or name == "hand":
                raise UnknownFrameError(name, "band control point",
                                        [p for p in CONTROL_POINTS if p != "hand"])
        origin = self.configuration.data.xanchor[self._reach_origin_id]
        dist = float(np.linalg.norm(target.p_root_hand - origin))
        if dist > self.reach_m:
            raise UnreachableTargetError(
                f"hand target {np.round(target.p_root_hand, 3).tolist()} m is {dist:.3f} m from "
                f"{self._reach_origin_joint}, beyond the arm's reach of {self.reach_m:.3f} m; "
                "move it closer (or enable the torso)")

    # -- the step --------------------------------------------------------------------------
    def _hand_target_pose(self, target: TargetSample) -> np.ndarray:
        """The hand task's orientation cost for ``target`` (0 when it has no orientation)
        and its pose written into ``self._target_pose`` (``wxyz_xyz``, root frame; the
        hand's current orientation when the target has none), returned."""
        R = target.R_root_hand
        orientation_cost = 0.0 if R is None else self.config.orientation_cost
        if orientation_cost != self._orientation_cost:
            self.hand_task.set_orientation_cost(orientation_cost)
            self._orientation_cost = orientation_cost
        wxyz_xyz = self._target_pose
        if R is None:
            mujoco.mju_mat2Quat(wxyz_xyz[:4], self._site_xmat[self._hand_sites[0]])
        else:
            mujoco.mju_mat2Quat(wxyz_xyz[:4], np.ascontiguousarray(R).ravel())
        wxyz_xyz[4:] = target.p_root_hand
        return wxyz_xyz

    def _set_target(self, target: TargetSample) -> None:
        self.check_target(target)
        self.hand_task.set_target(mink.SE3(wxyz_xyz=self._hand_target_pose(target)))
        self.band_limit.set_bands(target.points, target.band_radius_m)

    def build(
        self,
        q: Mapping[str, float],
        target: TargetSample,
        points: Sequence[AvoidancePoint] = (),
    ) -> tuple[ControlProblem, VelocityBounds]:
        """Update the state and assemble this period's QP (without solving it).

        The step is computed at the integrator's reference for the controlled joints (the
        servo's ideal plant) while it stays within ``max_tracking_lag`` of the measurement,
        and with every other joint held at its :meth:`reset` value. Both choices keep the
        loop off the servos' compliance: closed through the measured position of a held,
        compliant torso, the simulated arm oscillated and diverged.

        Args:
            q: joint positions, name -> [rad] (all controlled joints; others are ignored).
            target: this period's references.
            points: PPS loci and tactile super-contacts (``pps_bt.pps.PPSPoint``).

        Returns:
            The problem and the PPS-reshaped velocity bounds of the controlled joints.
        """
        if (self._fast is not None and not target.points and not target.band_radius_m
                and not self.band_limit.bands):
            return self._build_fast(q, target, points)
        self._q = self._full_q(q, self._held)
        self._measured = self._q[self._qpos].copy()
        ref = self.integrator.reference
        if ref is not None and np.max(np.abs(ref - self._measured)) <= self.config.max_tracking_lag:
            # the servo's reference, not its lagging measurement: a loop closed around the
            # servo's lag oscillates (seen in sim); the integrator resyncs past max_lag
            self._q[self._qpos] = ref
        self.configuration.update(self._q)
        self._set_target(target)
        self.pps_limit.set_points(points)
        if self.band_limit.bands:
            problem = build_problem(
                self.configuration, [self.hand_task, self.posture_task],
                [self.position_limit, self.velocity_limit, self.pps_limit, self.band_limit],
                self.dofs, self.joint_names, self.config.dt, self.config.damping)
        elif self._fast is not None:
            pps = self.pps_limit.bounds(self.configuration.data)
            problem = self._fast.build(self._target_pose, pps.lower, pps.upper)
        else:
            problem = self._assemble_without_bands()
        return problem, self.pps_limit.last_bounds

    def _assemble_without_bands(self) -> ControlProblem:
        """:func:`build_problem` of this controller's tasks and limits when no band is set,
        written out for them: the same numbers (tested to 1e-12) in a third of the array
        calls. The hand task's residual is mink's; the posture task's Jacobian (its cost
        times the identity) is fixed, so only its error is computed (mink's, too); the
        velocity limit's box is the PPS limit's nominal box, so the step's box is the
        position limits' box intersected with the PPS bounds."""
        cfg = self.config
        conf = self.configuration
        dofs = self.dofs
        W_h, b_h, mu_h = self.hand_task.compute_qp_residual(conf)
        posture = self.posture_task
        b_p = posture.cost * (-posture.gain * posture.compute_error(conf))
        mu = float(cfg.damping) + mu_h + posture.lm_damping * float(b_p @ b_p)
        n_h = W_h.shape[0]
        W = np.empty((n_h + self._posture_W.shape[0], len(dofs)))
        W[:n_h] = W_h[:, dofs]
        W[n_h:] = self._posture_W
        W *= cfg.dt
        box = limit_box(self.position_limit, conf, cfg.dt, dofs)
        assert box is not None  # hinge joints only (checked at construction)
        pps = self.pps_limit.bounds(conf.data)
        lower = np.maximum(box[0], pps.lower)
        upper = np.minimum(box[1], pps.upper)
        return ControlProblem(self.joint_names, float(cfg.dt), W, np.concatenate([b_h, b_p]),
                              mu * cfg.dt * cfg.dt, lower, upper, self._no_rows, self._no_h)

    def _build_fast(self, q: Mapping[str, float], target: TargetSample,
                    points: Sequence[AvoidancePoint]) -> tuple[ControlProblem, VelocityBounds]:
        """:meth:`build` for a target without bands, with the compiled assembly
        (:class:`~pps_bt.control.fast_step.FastProblemBuilder`): the same state update,
        target checks, hand and posture targets and PPS bounds as the mink path, written
        with a handful of calls (one compiled for the configuration, one for the QP)."""
        assert self._fast is not None
        try:
            measured = np.array(self._controlled(q), dtype=float)
        except KeyError:
            missing = [n for n in self.joint_names if n not in q]
            raise TargetError(f"joint positions lack the controlled joints {missing}") from None
        except (TypeError, ValueError):
            measured = np.array([float(q[n]) for n in self.joint_names])  # as _full_q
        ref = self.integrator.reference
        full = np.empty(self._held.shape[0])
        data = self.configuration.data
        code = compose_q(self._held, self._qpos, measured,
                         self._no_reference if ref is None else ref,
                         self.config.max_tracking_lag, data.qpos, full)
        if code < 0:
            self._full_q(q, self._held)  # raises the error naming the joints
        self._q = full
        self._measured = measured
        if code:  # else the data's kinematics are this configuration's already
            self.configuration.update(full)
        # _set_target without bands: reach check, orientation cost, hand target
        p = target.p_root_hand
        if math.dist(p.tolist(), self._xanchor[self._reach_origin_id].tolist()) > self.reach_m:
            self.check_target(target)  # raises with the message
        wxyz_xyz = self._hand_target_pose(target)
        task_target = self.hand_task.transform_target_to_world
        if task_target is None or task_target.wxyz_xyz is not wxyz_xyz:
            # set_target copies: from then on its copy is written in place (the same as
            # set_target every period, without building two SE3 objects)
            self.hand_task.set_target(mink.SE3(wxyz_xyz=wxyz_xyz))
            task_target = self.hand_task.transform_target_to_world
            assert task_target is not None
            self._target_pose = wxyz_xyz = task_target.wxyz_xyz
        pps = self.pps_limit.set_points_and_bounds(points, data)
        return self._fast.build(wxyz_xyz, pps.lower, pps.upper), pps

    def solve(self, problem: ControlProblem) -> tuple[np.ndarray, ControlStatus, str]:
        """Solve a built problem, falling back to no bands, then to a safe stop.

        Returns:
            ``(velocity (n,) [rad/s], status, message)``; the velocity is always finite.
        """
        result: QPResult = (
            self._box_solver.solve(problem)
            if self._box_solver is not None and not problem.G.shape[0]
            and problem.n == self._box_solver.n
            else solve_qp(problem, self.config.solver))
        if result.found and result.velocity is not None:
            return result.velocity, "ok", ""
        message = result.message
        if problem.G.shape[0]:
            relaxed = solve_qp(problem.without_coupled_rows(), self.config.solver)
            if relaxed.found and relaxed.velocity is not None:
                return relaxed.velocity, "bands_relaxed", f"{message}; tolerance bands dropped"
        q = self.q
        dt = self.config.dt
        gain = self.config.position_limit_gain
        stop = safe_stop_velocity(
            self._last, problem.lower, problem.upper,
            gain * (self.q_lower - q) / dt, gain * (self.q_upper - q) / dt,
            self.max_speed, self.config.stop_deceleration, dt)
        return stop, "safe_stop", message

    def step(
        self,
        q: Mapping[str, float],
        target: TargetSample,
        points: Sequence[AvoidancePoint] = (),
    ) -> ControlCommand:
        """One control period: build, solve, filter, integrate.

        Args:
            q: measured joint positions, name -> [rad].
            target: this period's references (``target.sample(t)``).
            points: the PPS loci and tactile super-contacts of the arm, in the root frame.

        Returns:
            The command for the servos; never None, never NaN.

        Raises:
            TargetError: NaN joint positions or a malformed target.
            UnknownFrameError: a target names a control point the arm does not have.
            UnreachableTargetError: the hand target is out of the arm's reach.
        """
        problem, bounds = self.build(q, target, points)
        v_sol, status, message = self.solve(problem)
        lower = np.minimum(problem.lower, problem.upper)
        upper = problem.upper
        if status == "safe_stop":
            lower = np.minimum(lower, v_sol)
            upper = np.maximum(upper, v_sol)
        if self.filter is not None:
            self.filter.step(v_sol)
            v_cmd = self.filter.clamp(lower, upper)
            if status == "ok" and problem.G.shape[0]:
                v_band = _toward_feasible(v_sol, v_cmd, problem.G, problem.h)
                if v_band is not v_cmd:
                    self.filter.override(v_band)
                    v_cmd = v_band
        else:
            v_cmd = np.clip(v_sol, lower, upper)
        if not np.isfinite(v_cmd).all():  # pragma: no cover - guarded upstream
            v_cmd = np.zeros_like(v_cmd)
        self._last = v_cmd
        q_ref = self.integrator.step(v_cmd, self._measured)
        hand_err = float(np.linalg.norm(self.hand_position() - target.p_root_hand))
        return ControlCommand(
            self.joint_names, q_ref, v_cmd, v_sol, bounds.lower, bounds.upper, status, message,
            hand_err, self.band_limit.errors(self.configuration.data), len(self.pps_limit.points))
