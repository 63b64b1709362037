"""The reactive reaching-with-avoidance controller (thesis §3.2.4, §4.2.5, §5.2.4).

Every control period :math:`T_S` the controller reads the joint positions, the target and
the PPS / tactile points and

1. builds Eq. (3.2) as a QP (:class:`~pps_bt.control.problem.QPBuilder`): the hand
   tracks its target (mink's frame-task residual; gain ``task_gain``), a light posture
   task settles the redundant DoFs (with soft tasks for other control points a target
   tracks, :func:`~pps_bt.control.multi_target.point_task_rows`), the joint ranges bound
   the step, the PPS and touch
   reshape the velocity bounds (:class:`~pps_bt.control.pps_limit.PPSLimit`, Eq. 4.4) and
   the tolerance bands of Eq. (5.2) add coupled rows
   (:class:`~pps_bt.control.multi_target.ToleranceBandLimit`);
2. solves it with DAQP (:class:`~pps_bt.control.problem.DaqpSolver`); if infeasible,
   retries without the bands (avoidance has priority over the extra targets), and if
   still infeasible answers with a controlled stop
   (:func:`~pps_bt.control.safe_stop.safe_stop_velocity`);
3. smooths the velocities with a minimum-jerk filter, clips them back into the step's bounds
   and integrates them into position references for the position-direct servos.

It controls one arm, with or without the torso (7 or 10 DoF, :class:`ControllerConfig`);
the other joints are held where :meth:`ReactiveController.reset` put them. The iCub URDF's
velocity limits (50000 rad/s) are not physical; the bound used is the published one,
±25 deg/s (thesis §3.2.4).
"""

from __future__ import annotations

import enum
import math
import operator
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np

from pps_bt.arrays import readonly
from pps_bt.control.control_model import (
    CONTROL_POINTS,
    control_model,
    hand_site,
    point_position,
    point_sites,
)
from pps_bt.control.errors import (
    ControllerConfigError,
    TargetError,
    UnknownFrameError,
    UnreachableTargetError,
)
from pps_bt.control.integrator import PositionIntegrator
from pps_bt.control.min_jerk import MinJerkFilter
from pps_bt.control.multi_target import ToleranceBandLimit, point_task_rows
from pps_bt.control.pps_limit import AVOIDANCE_RULES, AvoidancePoint, AvoidanceRule, PPSLimit
from pps_bt.control.problem import ControlProblem, DaqpSolver, QPBuilder
from pps_bt.control.safe_stop import safe_stop_velocity
from pps_bt.control.targets import TargetSample
from pps_bt.kernels import control as kernels
from pps_bt.kernels.point_rows import PointRows
from pps_bt.robot import Side, arm_joint_names

__all__ = ["ControlCommand", "ControlStatus", "ControllerConfig", "ReactiveController"]


class ControlStatus(enum.Enum):
    """How a control period ended; every status comes with a usable command."""

    OK = "ok"
    """The QP was solved with every constraint."""
    BANDS_RELAXED = "bands_relaxed"
    """The Eq. 5.2 tolerance bands were dropped to stay feasible."""
    SAFE_STOP = "safe_stop"
    """No feasible step: a controlled stop within the bounds that can still be met."""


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
            loop that oscillates, so each step approaches the target by this share (0.3:
            settles in 0.3 s).
        position_cost: weight of the hand position error [1/m].
        orientation_cost: weight of the hand orientation error [1/rad].
        posture_cost: weight pulling every joint toward the reset posture [1/rad]; small,
            it only picks among equally good solutions of the redundant arm.
        damping: Levenberg-Marquardt damping on the step: regularises singularities and
            damps null-space motion.
        position_limit_gain: fraction of the distance to a joint limit one step may cover.
        min_jerk_time_s: trajectory time of the minimum-jerk filter [s]; None: no filter.
        stop_deceleration: speed change per second of a safe stop [rad/s²].
        max_tracking_lag: reference-measurement gap that re-synchronises the integrator [rad].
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

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ControllerConfigError(f"side {self.side!r} unknown: use 'right' or 'left'")
        for name in ("dt", "max_joint_speed", "stop_deceleration", "max_tracking_lag"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControllerConfigError(f"{name} must be finite and > 0, got {v}")
        if self.avoidance_rule not in AVOIDANCE_RULES:
            raise ControllerConfigError(f"avoidance_rule {self.avoidance_rule!r} unknown: "
                                        f"use one of {list(AVOIDANCE_RULES)}")
        for name in ("avoidance_speed", "retreat_speed", "visual_gain", "tactile_gain",
                     "position_cost", "orientation_cost", "posture_cost", "damping"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ControllerConfigError(f"{name} must be finite and >= 0, got {v}")
        if not 0 < self.task_gain <= 1:
            raise ControllerConfigError(f"task_gain must be in (0, 1], got {self.task_gain}")
        if not 0 < self.position_limit_gain <= 1:
            raise ControllerConfigError(
                f"position_limit_gain must be in (0, 1], got {self.position_limit_gain}")
        if self.min_jerk_time_s is not None and not (
                np.isfinite(self.min_jerk_time_s) and self.min_jerk_time_s > 0):
            raise ControllerConfigError(
                f"min_jerk_time_s must be > 0 [s] or None, got {self.min_jerk_time_s}")

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The controlled joints, torso first when ``with_torso``."""
        return arm_joint_names(self.side, with_torso=self.with_torso)

    @property
    def chain_joint_names(self) -> tuple[str, ...]:
        """The joints between the root and the hand: the torso and the arm, controlled or
        held; :meth:`ReactiveController.reset` needs them all."""
        return arm_joint_names(self.side, with_torso=True)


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
        status: how the period ended (:class:`ControlStatus`).
        message: why, when the status is not ``OK``.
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
            object.__setattr__(self, name, readonly(getattr(self, name)))

    def joint_references(self) -> dict[str, float]:
        """``joint name -> q_ref`` [rad]: what a backend's ``set_joint_references`` takes."""
        return dict(zip(self.joint_names, self.q_ref.tolist(), strict=True))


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
        config: the settings (defaults: the right arm, 7 DoF, the thesis' values).

    Example:
        >>> from pps_bt.control import ReactiveController, StaticTarget
        >>> from pps_bt.robot import arm_joint_names
        >>> ctrl = ReactiveController()
        >>> q = dict.fromkeys(arm_joint_names("right", with_torso=True), 0.0)
        >>> q.update(r_shoulder_pitch=-0.5, r_shoulder_roll=0.35, r_elbow=1.2)
        >>> ctrl.reset(q)                      # joint name -> [rad], torso and arm
        >>> target = StaticTarget(ctrl.hand_position() + [0.0, 0.0, 0.05])
        >>> for k in range(100):               # 2 s of 20 ms periods, ideal servos
        ...     cmd = ctrl.step(q, target.sample(0.02 * k))
        ...     q.update(cmd.joint_references())
        >>> round(cmd.hand_error_m, 3)
        0.0
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = cfg = config if config is not None else ControllerConfig()
        self.model = model = control_model()
        self.configuration = mink.Configuration(model)
        self.joint_names: tuple[str, ...] = cfg.joint_names
        self.dofs = np.array([model.joint(n).dofadr[0] for n in self.joint_names], dtype=int)
        self._qpos = np.array([model.joint(n).qposadr[0] for n in self.joint_names], dtype=int)
        jids = [model.joint(n).id for n in self.joint_names]
        self.q_lower = readonly(model.jnt_range[jids, 0])
        self.q_upper = readonly(model.jnt_range[jids, 1])
        self.max_speed = readonly(np.full(len(self.joint_names), cfg.max_joint_speed))
        self._all_joints = {model.joint(i).name: int(model.jnt_qposadr[i])
                            for i in range(model.njnt)}
        self.hand_site = hand_site(cfg.side)
        """The site of the hand frame (the URDF's ``{r,l}_hand_dh_frame``)."""
        self._hand_site_id = model.site(self.hand_site).id
        self._builder = QPBuilder(model, self.joint_names, self.hand_site, cfg.dt, cfg.task_gain,
                                  cfg.position_cost, cfg.orientation_cost, cfg.posture_cost,
                                  cfg.position_limit_gain, cfg.damping)
        self._solver = DaqpSolver(len(self.joint_names))
        self.pps_limit = PPSLimit(
            model, self.joint_names, cfg.max_joint_speed,
            cfg.retreat_speed if cfg.avoidance_rule == "normalised" else cfg.avoidance_speed,
            cfg.visual_gain, cfg.tactile_gain, cfg.avoidance_rule,
            range_gain=cfg.position_limit_gain, dt=cfg.dt)
        mask = np.zeros(model.nv, dtype=bool)
        mask[self.dofs] = True
        self.band_limit = ToleranceBandLimit(model, cfg.side, mask)
        self.filter = (MinJerkFilter(len(self.dofs), cfg.dt, cfg.min_jerk_time_s)
                       if cfg.min_jerk_time_s is not None else None)
        self.integrator = PositionIntegrator(self.q_lower, self.q_upper, cfg.dt,
                                             cfg.max_tracking_lag)
        self._reach_origin = model.joint(self.joint_names[0]).id
        self.reach_m = self._reach()
        """Upper bound of the hand's distance from the first controlled joint [m]."""
        self._target_pose = np.zeros(7)
        self._last = np.zeros(len(self.dofs))
        self._held = model.qpos0.copy()
        self._posture = model.qpos0.copy()
        self._measured = self._held[self._qpos].copy()
        self._reset_done = False
        self._get_controlled = operator.itemgetter(*self.joint_names)
        self._qadr = readonly(self._qpos)
        self._full = self._held.copy()
        self._no_reference = readonly(np.zeros(0))
        self.configuration.update(self._held)

    # -- state -------------------------------------------------------------------------
    def reset(self, q: Mapping[str, float], posture: Mapping[str, float] | None = None) -> None:
        """Start from joint positions ``q``; the posture task then holds ``posture``.

        Args:
            q: joint positions, name -> [rad]. Every joint of the chain from the root to
                the hand (:attr:`ControllerConfig.chain_joint_names`: torso and arm) must
                be there, the held ones too, since they place the hand; other joints of
                the model (neck, other arm) keep their previous values (0 at first);
                names the model lacks (fingers, legs) are ignored.
            posture: preferred posture for the redundant DoFs (same names); defaults to ``q``.

        Raises:
            TargetError: a chain joint is missing or a position is not finite.
        """
        full = self._full_q(q, "q")
        self._held = full
        self._posture = self._full_q(posture, "posture") if posture is not None else full.copy()
        self.configuration.update(full)
        self._measured = full[self._qpos].copy()
        self.integrator.reset(self._measured)
        if self.filter is not None:
            self.filter.reset()
        self._last = np.zeros(len(self.dofs))
        self._reset_done = True

    def _full_q(self, q: Mapping[str, float], what: str) -> np.ndarray:
        """The model's configuration with ``q``'s values on top of the held one."""
        missing = [n for n in self.config.chain_joint_names if n not in q]
        if missing:
            raise TargetError(
                f"{what} lacks the joints {missing} of the chain from the root to the hand: "
                f"give every joint of {list(self.config.chain_joint_names)} [rad] (held joints "
                "too: they place the hand)")
        full: np.ndarray = np.array(self._held, dtype=float)
        for name, value in q.items():
            adr = self._all_joints.get(name)
            if adr is not None:
                full[adr] = float(value)
        if not np.isfinite(full).all():
            bad = [n for n, a in self._all_joints.items() if not np.isfinite(full[a])]
            raise TargetError(f"{what} is not finite for {bad}")
        return full

    def kinematics(self, q: Mapping[str, float]) -> mujoco.MjData:
        """Forward kinematics with the controlled joints at ``q``, e.g. to pose the skin for PPS.

        Args:
            q: joint positions, name -> [rad]: the controlled joints (others are held).

        Returns:
            The controller's ``MjData`` at that configuration (``xpos`` / ``xmat`` per
            body, root frame): what :meth:`PeripersonalSpace.evaluate_frames` reads.

        Raises:
            TargetError: a controlled joint is missing or a position is not finite.
        """
        self._update(q, None)
        return self.configuration.data

    def _update(self, q: Mapping[str, float], reference: np.ndarray | None) -> np.ndarray:
        """Kinematics with the controlled joints at ``reference`` (when within the lag of
        ``q``'s) or at ``q``'s, the others held; returns ``q``'s controlled joints."""
        try:
            measured = np.array(self._get_controlled(q), dtype=float)
        except (KeyError, TypeError, ValueError):
            measured = self._controlled(q)  # raises naming the joints
        data = self.configuration.data
        code = kernels.configuration(self._held, self._qadr, measured,
                                     self._no_reference if reference is None else reference,
                                     self.config.max_tracking_lag, data.qpos, self._full)
        if code < 0:
            self._controlled(q)  # raises naming the joints
        if code:
            self.configuration.update(self._full)
        return measured

    def _controlled(self, q: Mapping[str, float]) -> np.ndarray:
        try:
            measured = np.array([q[n] for n in self.joint_names], dtype=float)
        except KeyError:
            missing = [n for n in self.joint_names if n not in q]
            raise TargetError(f"joint positions lack the controlled joints {missing}") from None
        if not np.isfinite(measured).all():
            bad = [n for n, v in zip(self.joint_names, measured, strict=True)
                   if not np.isfinite(v)]
            raise TargetError(f"joint positions are not finite for {bad}")
        return measured

    @property
    def q(self) -> np.ndarray:
        """Positions of the controlled joints at the last update [rad], shape (n,)."""
        return np.array(self.configuration.data.qpos[self._qpos], dtype=float)

    def hand_pose(self) -> np.ndarray:
        """``T_root_hand`` (4, 4) of the hand frame (``{r,l}_hand_dh_frame``) at the last
        update, root frame [m]."""
        data = self.configuration.data
        T = np.eye(4)
        T[:3, :3] = data.site_xmat[self._hand_site_id].reshape(3, 3)
        T[:3, 3] = data.site_xpos[self._hand_site_id]
        return T

    def hand_position(self) -> np.ndarray:
        """Hand control point in the root frame at the last update [m], shape (3,)."""
        return np.array(self.configuration.data.site_xpos[self._hand_site_id])

    def point_position(self, point: str) -> np.ndarray:
        """A control point (``hand``, ``mp``, ``elbow``) at the last update [m], shape (3,)."""
        return point_position(self.configuration.data,
                              point_sites(self.model, self.config.side, point))

    def link_poses(self, links: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Poses ``T_root_link`` (4, 4) of links at the last update [m] (what PPS needs).

        Args:
            links: body names; default: both hands and forearms.

        Raises:
            UnknownFrameError: a link the model does not have.
        """
        names = ("r_hand", "r_forearm", "l_hand", "l_forearm") if links is None else links
        data = self.configuration.data
        out = {}
        for name in names:
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid < 0:
                raise UnknownFrameError(name, "link", [self.model.body(i).name
                                                       for i in range(1, self.model.nbody)])
            T = np.eye(4)
            T[:3, :3] = data.xmat[bid].reshape(3, 3)
            T[:3, 3] = data.xpos[bid]
            out[name] = T
        return out

    def _reach(self) -> float:
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        anchors = [data.xanchor[self.model.joint(n).id].copy() for n in self.joint_names]
        anchors.append(data.site_xpos[self._hand_site_id].copy())
        return float(np.linalg.norm(np.diff(np.array(anchors), axis=0), axis=1).sum())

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
        origin = self.configuration.data.xanchor[self._reach_origin]
        dist = math.dist(target.p_root_hand.tolist(), origin.tolist())
        if dist > self.reach_m:
            raise UnreachableTargetError(
                f"hand target {np.round(target.p_root_hand, 3).tolist()} m is {dist:.3f} m from "
                f"{self.joint_names[0]}, beyond the arm's reach of {self.reach_m:.3f} m; "
                "move it closer (or enable the torso)")

    # -- the step --------------------------------------------------------------------------
    def build(
        self,
        q: Mapping[str, float],
        target: TargetSample,
        points: Iterable[AvoidancePoint] | PointRows = (),
    ) -> ControlProblem:
        """Update the state and assemble this period's QP (without solving it).

        The step is computed at the integrator's reference for the controlled joints (the
        servo's ideal plant) while it stays within ``max_tracking_lag`` of the measurement,
        and with every other joint held at its :meth:`reset` value. Both choices keep the
        loop off the servos' compliance: closed through the measured position of a held,
        compliant torso, the simulated arm oscillated and diverged.

        Args:
            q: joint positions, name -> [rad] (all controlled joints; others are ignored).
            target: this period's references.
            points: PPS loci and tactile super-contacts (``pps_bt.pps.PPSPoint`` values,
                or the packed ``PPSPoints`` an evaluation returns).

        Returns:
            The problem; the PPS-reshaped bounds are ``self.pps_limit.last_bounds``.

        Raises:
            TargetError: :meth:`reset` was not called, or ``q`` or the target is unusable.
        """
        if not self._reset_done:
            raise TargetError("call reset(q) with the joint positions before the first step")
        self._measured = self._update(q, self.integrator.reference)
        self.check_target(target)
        self.band_limit.set_bands(target.points, target.band_radius_m)
        data = self.configuration.data
        R = target.R_root_hand
        pose = self._target_pose
        mujoco.mju_mat2Quat(pose[:4], data.site_xmat[self._hand_site_id] if R is None
                            else np.ascontiguousarray(R, dtype=float).ravel())
        pose[4:] = target.p_root_hand
        self.pps_limit.set_points(points)
        pps = self.pps_limit.bounds(data)
        problem = self._builder.build(data, pose, R is not None, self._posture, pps.lower,
                                      pps.upper)
        if target.track_cost:
            W, b = point_task_rows(self.model, data, self.config.side, target.points,
                                   target.track_cost, self.dofs, self.config.dt,
                                   self.config.task_gain)
            if len(b):
                problem = problem.with_tasks(W, b)
        if self.band_limit.bands:
            rows = self.band_limit.compute_qp_inequalities(self.configuration, self.config.dt)
            assert rows.G is not None and rows.h is not None
            problem = problem.with_rows(rows.G[:, self.dofs] * self.config.dt, rows.h)
        return problem

    def solve(self, problem: ControlProblem) -> tuple[np.ndarray, ControlStatus, str]:
        """Solve a built problem, falling back to no bands, then to a safe stop.

        Returns:
            ``(velocity (n,) [rad/s], status, message)``; the velocity is always finite.
        """
        result = self._solver.solve(problem)
        if result.found and result.velocity is not None:
            return result.velocity, ControlStatus.OK, ""
        message = result.message
        if problem.G.shape[0]:
            relaxed = self._solver.solve(problem.without_coupled_rows())
            if relaxed.found and relaxed.velocity is not None:
                return (relaxed.velocity, ControlStatus.BANDS_RELAXED,
                        f"{message}; tolerance bands dropped")
        q, dt, gain = self.q, self.config.dt, self.config.position_limit_gain
        stop = safe_stop_velocity(
            self._last, problem.lower, problem.upper,
            gain * (self.q_lower - q) / dt, gain * (self.q_upper - q) / dt,
            self.max_speed, self.config.stop_deceleration, dt)
        return stop, ControlStatus.SAFE_STOP, message

    def step(
        self,
        q: Mapping[str, float],
        target: TargetSample,
        points: Iterable[AvoidancePoint] | PointRows = (),
    ) -> ControlCommand:
        """One control period: build, solve, filter, integrate.

        Args:
            q: measured joint positions, name -> [rad].
            target: this period's references (``target.sample(t)``).
            points: the PPS loci and tactile super-contacts of the arm, root frame.

        Returns:
            The command for the servos; never None, never NaN.

        Raises:
            TargetError: NaN joint positions or a malformed target.
            UnknownFrameError: a target names a control point the arm does not have.
            UnreachableTargetError: the hand target is out of the arm's reach.
        """
        problem = self.build(q, target, points)
        bounds = self.pps_limit.last_bounds
        v_sol, status, message = self.solve(problem)
        lower = np.minimum(problem.lower, problem.upper)
        upper = problem.upper
        if status is ControlStatus.SAFE_STOP:
            lower = np.minimum(lower, v_sol)
            upper = np.maximum(upper, v_sol)
        if self.filter is not None:
            self.filter.step(v_sol)
            v_cmd = self.filter.clamp(lower, upper)
            if status is ControlStatus.OK and problem.G.shape[0]:
                v_band = _toward_feasible(v_sol, v_cmd, problem.G, problem.h)
                if v_band is not v_cmd:
                    self.filter.override(v_band)
                    v_cmd = v_band
        else:
            v_cmd = np.clip(v_sol, lower, upper)
        self._last = v_cmd
        q_ref = self.integrator.step(v_cmd, self._measured)
        for fresh in (v_cmd, q_ref):  # arrays of this step only: frozen, not copied again
            if fresh.base is None:
                fresh.setflags(write=False)
        hand_err = math.dist(self.hand_position().tolist(), target.p_root_hand.tolist())
        return ControlCommand(
            self.joint_names, q_ref, v_cmd, v_sol, bounds.lower, bounds.upper, status, message,
            hand_err, self.band_limit.errors(self.configuration.data), self.pps_limit.n_points)
