"""The reactive path of one arm: read the robot, bound by PPS and touch, command, every period.

:class:`ReactiveArm` is what every skill moves an arm through (DESIGN.md §5: skills command
the robot only through the reactive controller, so the PPS and touch bound every motion).
One :meth:`ReactiveArm.step` is one control period over a
:class:`~pps_bt.robot.RobotBackend`:

1. read the joint positions, the link poses and the skin pressures from the backend;
2. take this period's stimuli (the people and objects of an OPC through
   :func:`pps_bt.pps.stimuli_from_opc`, a callable, or a fixed list), leaving out the ones
   a skill asked to ignore (the object it is about to grasp);
3. evaluate the peripersonal space on the link poses and merge pressed taxels into tactile
   super-contacts (:class:`pps_bt.pps.PeripersonalSpace`);
4. solve one step of the :class:`~pps_bt.control.ReactiveController` towards the current
   target sampled at the backend's time;
5. send the position references with ``backend.set_joint_references``.

It never calls ``backend.step()`` and never waits for anything: the runtime owns the
clock. The whole contract with a runtime is::

    arm = ReactiveArm(backend, ArmConfig(side="right"), stimuli=opc)
    skill = ReachSkill({"right": arm}, opc=opc)
    skill.start(goal)
    while True:                                  # every 20 ms of backend time
        arm.step()                               # the reactive path, always, even idle
        status = skill.step(Observation.from_backend(backend))
        backend.step()
        if status.done:
            break

(the arm is stepped every period whether or not a skill runs; with no target it holds the
hand where it was). Skills set the target: :meth:`ReactiveArm.hold` (stay where the hand is),
:meth:`ReactiveArm.hold_pose` (a fixed pose), :meth:`ReactiveArm.move_to` (a minimum-jerk
straight line, :class:`~pps_bt.skills.cartesian_line.CartesianLine`) or
:meth:`ReactiveArm.follow` (any :class:`~pps_bt.control.targets.Target`, e.g. a
planner path as :class:`~pps_bt.control.targets.PlannerPathTarget`). They read the
arm's :attr:`ReactiveArm.state` (:class:`ArmState`): measured hand pose, tracking and goal
errors, the controller's status, the number of PPS and touch points that shaped the step,
and whether tracking has stalled.

Frames and units: poses are (4, 4) in the robot root frame [m]; the hand frame is the
iCub's ``{r,l}_hand_dh_frame`` (:meth:`RobotBackend.hand_pose`); times are the backend's
clock [s].
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import weakref
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.control.controller import (
    ControlCommand,
    ControllerConfig,
    ControlStatus,
    ReactiveController,
)
from pps_bt.control.errors import ControlError
from pps_bt.control.targets import StaticTarget, Target, TargetSample
from pps_bt.pps import PeripersonalSpace, SkinLayout, Stimulus, stimuli_from_opc
from pps_bt.robot import Side
from pps_bt.skills.cartesian_line import CartesianLine, check_pose
from pps_bt.skills.skill import SkillGoalError

__all__ = ["ArmConfig", "ArmState", "ReactiveArm", "StimulusSource", "rotation_angle",
           "shared_stimuli"]

StimulusSource = Callable[[], Sequence[Stimulus]] | Sequence[Stimulus] | Any | None
"""Where the arm's stimuli come from each period: an OPC-like store (``agents()`` and
``objects()``, read with :func:`pps_bt.pps.stimuli_from_opc`), a callable returning
stimuli, a fixed sequence, or None (no visual PPS; touch stays active)."""


@dataclass(frozen=True)
class ArmConfig:
    """Settings of a :class:`ReactiveArm`.

    Attributes:
        side: the arm, ``"right"`` or ``"left"``.
        with_torso: move the torso too (10 DoF). Only one arm should own the torso.
        controller: other :class:`ControllerConfig` fields (its ``side`` and ``with_torso``
            are taken from here); None: the published defaults.
        pps_threshold: activation above which taxels make PPS points (Eq. 3.3).
        fingertips: give the PPS the fingertip receptive fields too.
        stall_window_s: time over which progress towards the goal is judged [s].
        stall_progress_m: the hand must come at least this much closer to the goal per
            window [m], or tracking has stalled.
        stall_error_m: a hand further than this from its moving reference [m] counts as
            not keeping up (stall judged while the path still runs).
        settled_m: a hand this close to the goal position [m] is never stalled.
        default_agent_valence: θ given to OPC agents without a valence.
        settle_gain_per_s: gain of the outer loop that removes the steady hand error the
            position servos leave under gravity [1/s]: once a target's timed part is over,
            the reference handed to the controller moves by this share per second of the
            measured hand's error; 0 turns it off.
        max_settle_offset_m: bound of that correction [m].
    """

    side: Side = "right"
    with_torso: bool = True
    controller: ControllerConfig | None = None
    pps_threshold: float = 0.1
    fingertips: bool = True
    stall_window_s: float = 1.0
    stall_progress_m: float = 0.005
    stall_error_m: float = 0.04
    settled_m: float = 0.01
    default_agent_valence: float | None = 0.0
    settle_gain_per_s: float = 4.0
    max_settle_offset_m: float = 0.06

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise SkillGoalError(f"arm side {self.side!r} unknown: use 'right' or 'left'")
        for name in ("pps_threshold", "stall_window_s", "stall_progress_m", "stall_error_m",
                     "settled_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise SkillGoalError(f"ArmConfig.{name} must be finite and > 0, got {v}")

    def controller_config(self) -> ControllerConfig:
        """The controller's settings for this arm."""
        base = self.controller if self.controller is not None else ControllerConfig()
        return dataclasses.replace(base, side=self.side, with_torso=self.with_torso)


@dataclass(frozen=True)
class ArmState:
    """The arm after one :meth:`ReactiveArm.step`.

    Attributes:
        time: backend time of the period [s].
        T_root_hand: (4, 4) measured hand pose, root frame [m].
        p_reference: (3,) the hand reference of the period [m].
        tracking_error_m: measured hand to its reference [m].
        goal_error_m: measured hand to the target's final position [m].
        goal_angle_rad: angle between measured and final hand orientation [rad].
        path_done: the target's timed part is over (a static target always is).
        status: how the controller's period ended (None before the first step).
        message: the controller's reason for a non-OK status, or why no step was made.
        active_points: PPS and touch points that shaped the step's bounds.
        touch_max: highest pressure on this arm's skin (palm and forearm) [0, 1].
        stalled: tracking stopped progressing (see :class:`ArmConfig`).
    """

    time: float
    T_root_hand: np.ndarray = field(repr=False)
    p_reference: np.ndarray = field(repr=False)
    tracking_error_m: float
    goal_error_m: float
    goal_angle_rad: float
    path_done: bool
    status: ControlStatus | None
    message: str
    active_points: int
    touch_max: float
    stalled: bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_root_hand", readonly(self.T_root_hand))
        object.__setattr__(self, "p_reference", readonly(self.p_reference))


class ReactiveArm:
    """One arm's reactive path over a robot backend (see the module docstring).

    Args:
        backend: a :class:`pps_bt.robot.RobotBackend`.
        config: the arm's settings.
        stimuli: where the PPS stimuli come from (:data:`StimulusSource`).
        pps: the peripersonal space to evaluate; None builds the default one.
        controller: the controller to drive; None builds one from ``config`` (~0.1 s).
    """

    def __init__(self, backend: Any, config: ArmConfig | None = None,
                 stimuli: StimulusSource = None, pps: PeripersonalSpace | None = None,
                 controller: ReactiveController | None = None) -> None:
        self.backend = backend
        self.config = cfg = config if config is not None else ArmConfig()
        self.side: Side = cfg.side
        self.controller = (controller if controller is not None
                           else ReactiveController(cfg.controller_config()))
        if self.controller.config.side != cfg.side:
            raise SkillGoalError(f"controller drives the {self.controller.config.side} arm, "
                                 f"the arm config the {cfg.side} one")
        self.pps = pps if pps is not None else _default_pps(cfg.pps_threshold, cfg.fingertips)
        self.stimuli: StimulusSource = stimuli
        self._ignored: frozenset[str] = frozenset()
        self._touch_exempt: frozenset[str] = frozenset()
        self._prefix = "r_" if cfg.side == "right" else "l_"
        self._taxel_keys: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())
        self.reset()

    # -- lifecycle ---------------------------------------------------------------------
    def reset(self) -> None:
        """Re-read the robot, hold the hand where it is, forget the stall history."""
        q = self.backend.joint_positions()
        self.controller.reset(q)
        self._target: Target = StaticTarget(*_split(self.backend.hand_pose(self.side)))
        self._t0 = float(self.backend.time)
        self._duration = 0.0
        self._T_goal = np.array(self.backend.hand_pose(self.side), dtype=float)
        self._p_goal = self._T_goal[:3, 3].tolist()
        self._history: collections.deque[tuple[float, float]] = collections.deque()
        self._command: ControlCommand | None = None
        self.last_points: tuple[Any, ...] = ()
        """The PPS and touch points (:class:`~pps_bt.pps.PPSPoint`, robot root frame)
        that shaped the last step's bounds: what a bag records on ``/pps/activations``."""
        self._state: ArmState | None = None
        self._offset = np.zeros(3)

    # -- targets -----------------------------------------------------------------------
    def hold(self) -> None:
        """Hold the hand at its measured pose (what a cancel does)."""
        self.hold_pose(self.backend.hand_pose(self.side))

    def hold_pose(self, T_root_hand: np.ndarray, orientation: bool = True) -> None:
        """Track a fixed hand pose (4, 4) [m]; ``orientation`` False tracks position only."""
        T = check_pose(T_root_hand, "hold pose")
        p, R = _split(T)
        self.follow(StaticTarget(p, R if orientation else None), 0.0, T)

    def move_to(self, T_root_hand: np.ndarray, peak_speed_m_s: float = 0.15,
                peak_rate_rad_s: float = 0.8, orientation: bool = True) -> CartesianLine:
        """Move the hand on a minimum-jerk straight line from its measured pose to
        ``T_root_hand`` (4, 4) [m]; returns the line (its ``duration_s`` [s])."""
        line = CartesianLine.timed(self.backend.hand_pose(self.side), T_root_hand,
                                   peak_speed_m_s, peak_rate_rad_s, orientation=orientation)
        self.follow(line, line.duration_s, line.T_goal)
        return line

    def follow(self, target: Target, duration_s: float, T_goal: np.ndarray) -> None:
        """Track ``target`` sampled at (backend time − now) [s].

        Args:
            target: any controller target (a planner path, a line, a static pose).
            duration_s: when its timed part ends [s] (0 for a static target).
            T_goal: (4, 4) where it ends [m]: the goal the stall test and
                :attr:`ArmState.goal_error_m` measure against.
        """
        self._target = target
        self._t0 = float(self.backend.time)
        if self._far(T_goal):
            self._offset = np.zeros(3)
        self._duration = max(float(duration_s), 0.0)
        self._T_goal = np.array(check_pose(T_goal, "target goal"))
        self._p_goal = self._T_goal[:3, 3].tolist()
        self._history.clear()

    def _far(self, T_goal: np.ndarray) -> bool:
        """A goal far from the last one starts the settle correction afresh (the servos'
        sag depends on the posture)."""
        return bool(np.linalg.norm(np.asarray(T_goal)[:3, 3] - self._T_goal[:3, 3]) > 0.1)

    def ignore_stimuli(self, names: Collection[str] = ()) -> None:
        """Leave these stimuli (by name, e.g. the object to grasp) out of the PPS."""
        self._ignored = frozenset(names)

    def exempt_touch(self, parts: Collection[str] = ()) -> None:
        """Let contact on these body parts (``"hand"``, ``"fingertips"``, ``"forearm"``)
        happen without avoidance: the palm and fingers while grasping. The rest of the
        skin still pushes back."""
        self._touch_exempt = frozenset(parts)

    # -- state -------------------------------------------------------------------------
    @property
    def target(self) -> Target:
        """The target the arm tracks."""
        return self._target

    @property
    def T_goal(self) -> np.ndarray:
        """(4, 4) where the current target ends [m]."""
        return readonly(self._T_goal)

    @property
    def state(self) -> ArmState | None:
        """The state after the last :meth:`step` (None before the first)."""
        return self._state

    @property
    def last_command(self) -> ControlCommand | None:
        """The controller's last command (None before the first step or after a refused
        target)."""
        return self._command

    @property
    def hand_pose(self) -> np.ndarray:
        """(4, 4) measured hand pose now [m]."""
        return np.array(self.backend.hand_pose(self.side), dtype=float)

    # -- the period --------------------------------------------------------------------
    def _stimuli(self) -> Sequence[Stimulus]:
        src = self.stimuli
        if src is None:
            out: Sequence[Stimulus] = ()
        elif hasattr(src, "agents") and hasattr(src, "objects"):
            out = stimuli_from_opc(src, default_agent_valence=self.config.default_agent_valence)
        elif callable(src):
            out = src()
        else:
            out = src
        if not self._ignored:
            return out
        return [s for s in out if s.name not in self._ignored
                and s.name.split("/")[0] not in self._ignored]

    def step(self) -> ArmState:
        """One control period: read, evaluate PPS and touch, solve, command (no wait)."""
        b = self.backend
        t = float(b.time)
        q = b.joint_positions()
        pressures = b.skin_pressures()
        pps_points, touch_points = self._evaluate_pps(t, pressures)
        points = [p for p in pps_points if p.side == self.side]
        touch = [p for p in touch_points
                 if p.side == self.side and p.part not in self._touch_exempt]
        sample = self._target.sample(t - self._t0)
        ref = sample
        if self._offset.any():
            ref = TargetSample(sample.p_root_hand + self._offset, sample.R_root_hand,
                               sample.points, sample.band_radius_m)
        message = ""
        try:
            cmd: ControlCommand | None = self.controller.step(q, ref, points + touch)
        except ControlError as e:  # an unreachable or malformed target: hold instead
            message = f"target refused: {e}"
            self._target = StaticTarget(*_split(b.hand_pose(self.side)))
            cmd = None
        if cmd is not None:
            b.set_joint_references(cmd.joint_references())
            message = cmd.message
        self._command = cmd
        self.last_points = tuple(points + touch)
        T_hand = np.array(b.hand_pose(self.side), dtype=float)
        p_hand = T_hand[:3, 3].tolist()
        goal_err = math.dist(p_hand, self._p_goal)
        angle = rotation_angle(T_hand[:3, :3].T @ self._T_goal[:3, :3])
        p_sample = sample.p_root_hand
        track = math.dist(p_hand, p_sample.tolist())
        path_done = t - self._t0 >= self._duration
        if path_done and cmd is not None and self.config.settle_gain_per_s > 0:
            dt = self.controller.config.dt
            self._offset += self.config.settle_gain_per_s * dt * (p_sample - T_hand[:3, 3])
            n = math.sqrt(float(self._offset @ self._offset))  # np.linalg.norm's sum
            if n > self.config.max_settle_offset_m:
                self._offset *= self.config.max_settle_offset_m / n
        self._history.append((t, goal_err))
        stalled = self._stalled(t, goal_err, track, path_done)
        names = tuple(pressures)
        keys = self._taxel_keys
        if keys[0] != names:  # this arm's taxels among the backend's (named once)
            keys = self._taxel_keys = (names, tuple(k for k in names
                                                    if k.startswith(self._prefix)))
        touch_max = max(map(pressures.__getitem__, keys[1]), default=0.0)
        self._state = ArmState(t, T_hand, p_sample, track, goal_err,
                               angle, path_done, cmd.status if cmd else None, message,
                               cmd.active_points if cmd else 0, float(touch_max), stalled)
        return self._state

    def _evaluate_pps(self, t: float, pressures: Mapping[str, float]
                      ) -> tuple[Sequence[Any], Sequence[Any]]:
        """The PPS points and tactile super-contacts of both arms this period.

        One evaluation serves every arm of the period that holds the same
        :class:`~pps_bt.pps.PeripersonalSpace` (arms built with the default one share it)
        over the same backend at the same time with the very same stimuli (the same
        objects, as a per-period stimulus source hands out): the link poses and skin are
        then the same too, and the evaluation, a pure function of them, is the same. An
        arm that leaves a stimulus out (a grasp) evaluates its own, and so does an arm
        stepped twice in one period."""
        stimuli = self._stimuli()
        b = self.backend
        memo = _PPS_MEMO.get(self.pps)
        if memo is not None and memo[0] is not self and memo[1] is b and memo[2] == t and len(
                memo[3]) == len(stimuli) and all(x is y for x, y in zip(memo[3], stimuli,
                                                                        strict=True)):
            return memo[4], memo[5]
        pps_state = self.pps.evaluate(b.link_poses(), stimuli)
        touch = self.pps.tactile_points_skin(pps_state.skin, pressures)
        _PPS_MEMO[self.pps] = (self, b, t, tuple(stimuli), pps_state.points, touch)
        return pps_state.points, touch

    def _stalled(self, t: float, goal_err: float, track: float, path_done: bool) -> bool:
        cfg = self.config
        h = self._history
        while len(h) > 1 and h[1][0] <= t - cfg.stall_window_s:
            h.popleft()
        if t - h[0][0] < cfg.stall_window_s - 1e-9 or goal_err <= cfg.settled_m:
            return False
        if not path_done and track <= cfg.stall_error_m:
            return False  # keeping up with a path that still runs
        return h[0][1] - goal_err < cfg.stall_progress_m


_PPS_MEMO: weakref.WeakKeyDictionary[PeripersonalSpace, tuple[
    ReactiveArm, Any, float, tuple[Any, ...], Sequence[Any], Sequence[Any]]] \
    = weakref.WeakKeyDictionary()
"""The last evaluation of each peripersonal space: (the arm that made it, backend, time
[s], stimuli, PPS points, tactile points), see :meth:`ReactiveArm._evaluate_pps`."""


@functools.cache
def _default_pps(threshold: float, fingertips: bool) -> PeripersonalSpace:
    """The default peripersonal space of these settings, one per process: its state is
    its configuration, so arms share it (and so share a period's evaluation)."""
    return PeripersonalSpace(threshold=threshold, layout=SkinLayout.default(fingertips))


def shared_stimuli(stimuli: Callable[[], Sequence[Stimulus]], opc: Any
                   ) -> Callable[[], Sequence[Stimulus]]:
    """``stimuli()`` (a function of the OPC's content) computed again only after the
    OPC's content changed: one source for every arm, so both arms of a period get the
    very same stimulus objects (and share the period's PPS evaluation, see
    :meth:`ReactiveArm.step`).

    The stimuli are a function of the stored people and objects (their names, positions,
    sizes, valences, presence), not of the clock: an event whose ``changed`` fields are
    empty (a ``set`` with nothing new, which only refreshes the stamp: perception's
    "still seen", about one per entity and period) leaves them as they were, so it does
    not count. Additions, removals and real changes do.

    Args:
        stimuli: builds the stimuli from ``opc`` (e.g. a closure over
            :func:`pps_bt.pps.stimuli_from_opc`).
        opc: the store it reads (its change events are watched).
    """
    changes = [0]

    def count(event: Any) -> None:
        if event.type != "changed" or event.changed:
            changes[0] += 1

    opc.subscribe(count)
    kept: list[Any] = [None, []]

    def per_period() -> Sequence[Stimulus]:  # a list of its own for each caller
        if kept[0] != changes[0]:
            kept[0], kept[1] = changes[0], list(stimuli())
        return list(kept[1])
    return per_period


def rotation_angle(R: np.ndarray) -> float:
    """The angle of the rotation ``R`` (3, 3) [rad], in [0, pi]: the norm of its rotation
    vector, from its skew part and trace (``atan2`` keeps it exact near 0 and pi), at a
    fraction of ``Rotation.from_matrix(R).as_rotvec()``'s cost."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    return math.atan2(0.5 * math.sqrt((h - f) ** 2 + (c - g) ** 2 + (d - b) ** 2),
                      0.5 * (a + e + i - 1.0))


def _split(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    M = np.asarray(T, dtype=float)
    return M[:3, 3].copy(), M[:3, :3].copy()
