"""Grasp: fit, choose a hand pose, reach, close force-limited, lift and *feel* the verdict.

:class:`GraspSkill` picks one object (:class:`GraspGoal`: its point cloud or a fitted
superquadric, the table height, the other objects) in these phases, one control period
per :meth:`GraspSkill.step`:

1. **fit** (worker thread): :func:`pps_bt.grasping.complete_cloud` (with the goal's table
   and viewpoint: the table's points dropped, the footprint and the hidden side added),
   :func:`pps_bt.grasping.fit_superquadric` on the completed cloud and
   :func:`pps_bt.grasping.grasp_candidates` for the hands that have an arm. Like the reach
   skill's plans, the result is taken up exactly ``compute_latency_s`` of backend time
   after the request (a :class:`~pps_bt.skills.worker.Worker` job, waited for when the
   machine is slower; see :mod:`pps_bt.skills.reach`).
   The best candidates are checked with a 6-D IK (:class:`~pps_bt.skills.pose_ik.PoseIK`)
   at the grasp and the pre-grasp poses, and the solved posture's forearm (a capsule on
   its elbow-to-wrist axis) must stay out of the table, the object and the obstacles.
   A cloud that is unusable (too few or non-finite points, two objects, a flat or a
   degenerate cloud) fails BAD_INPUT; a cloud whose every pose is out of reach fails
   UNREACHABLE; no collision-free pose fails NO_GRASP.
2. **pre-grasp**: a :class:`~pps_bt.skills.reach.ReachSkill` to the candidate's pre-grasp
   pose (planned around the OPC's other objects when they are in the way).
3. **approach**: a slow straight line to the grasp pose; touch on the palm and the
   fingertips no longer pushes the arm away (it is expected), touch on the forearm still
   does, and forearm pressure above ``collision_pressure`` ends the attempt COLLIDED.
4. **close**: the closure command ramps up until the fingers stop (the curl of
   :class:`~pps_bt.skills.hand_sense.HandSense` no longer grows) or the palm saturates; then
   it stays at the closure reached plus ``squeeze``: the force is bounded by how far the
   command leads the fingers. Fingers that curl fully closed on nothing: MISSED.
5. **lift** ``lift_m`` (10 cm) and **hold** ``hold_s`` (1 s): the fingers must stay
   stopped short (something still between them) throughout; curl reaching the empty level
   means the object left the hand: SLIPPED.

6. **look** (only with a ``locate`` source): the eyes turn to the object in the hand for
   ``look_s`` and :func:`pps_bt.grasping.locate_in_hand` registers the fitted shape to
   the points seen of it there: :attr:`GraspOutcome.T_hand_object` is then where the
   object really sits in the hand (it turns and slides while the fingers wrap it and
   while it is lifted), not where the fit on the table put it; ``in_hand_shift_m`` says
   how far that was. Without a view (no points, a failed registration) the fit's pose
   stays and ``in_hand_source`` says ``"fit"``.

The verdict comes from the robot's own sensors only (finger curl, palm pressure); the
simulator's ground truth checks it in tests and benches. A failed attempt opens the hand,
backs off to the pre-grasp pose and tries the next candidate (``max_attempts`` in all,
skipping candidates that grip like a failed one: palm within 2 cm and fingers within 45
degrees); the last attempt's verdict is the skill's failure reason.

A grip the fingers hold only just short of an empty hand's curl (the fingertips on an
edge) is no grip to carry: after the squeeze it is given up before the lift, and one that
slides there during the lift or the hold is put back where it was picked (lowered until it
touches down) before the next candidate; the verdict is ``weak`` (SLIPPED).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.errors import PPSBTError
from pps_bt.robot import Side
from pps_bt.skills.arm import ReactiveArm
from pps_bt.skills.hand_sense import HandFeel, HandSense
from pps_bt.skills.reach import ReachConfig, ReachGoal, ReachSkill, arms_by_side
from pps_bt.skills.skill import (
    FailureReason,
    Observation,
    SkillBase,
    SkillGoalError,
    SkillResult,
    SkillStatus,
)
from pps_bt.skills.worker import Job, JobStatus, Worker

__all__ = ["GraspConfig", "GraspGoal", "GraspOutcome", "GraspSkill", "Locate", "check_cloud",
           "locate_seen", "look_at"]

Locate = Callable[[str, np.ndarray], "np.ndarray | None"]
"""``locate(object_name, p_root_guess) -> (N, 3) points or None``: the points the eyes
see now of the object expected near ``p_root_guess`` (3,), root frame [m] (perception's
view of it; None when it is not seen)."""


@dataclass(frozen=True)
class GraspGoal:
    """What to pick.

    Attributes:
        object_name: the object (its OPC name: not an obstacle for the reach, not a PPS
            stimulus for the approach).
        points: (N, 3) the object's points, root frame [m]; or None with ``superquadric``.
        superquadric: an already fitted :class:`pps_bt.grasping.Superquadric`, or None.
        table_z_m: height of the table top the object stands on [m], or None.
        obstacles: the other objects as :class:`pps_bt.grasping.ObstacleBox`.
        viewpoint: (3,) camera position when the cloud is one side seen [m], or None.
        lift_m: lift after closing [m] (10 cm).
        hold_s: hold in the air before the verdict [s] (1 s).
        time_limit_s: fail TIMEOUT after this long [s].
    """

    object_name: str
    points: np.ndarray | None = None
    superquadric: Any = None
    table_z_m: float | None = None
    obstacles: tuple[Any, ...] = ()
    viewpoint: tuple[float, float, float] | None = None
    lift_m: float = 0.10
    hold_s: float = 1.0
    time_limit_s: float = 60.0

    def __post_init__(self) -> None:
        if not isinstance(self.object_name, str) or not self.object_name:
            raise SkillGoalError("GraspGoal.object_name must be a non-empty string")
        if self.points is None and self.superquadric is None:
            raise SkillGoalError("GraspGoal needs the object's points or a superquadric")
        if self.points is not None:  # kept as given: a bad cloud is a FAILED result
            object.__setattr__(self, "points", readonly(np.array(self.points, dtype=float)))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for name in ("lift_m", "hold_s", "time_limit_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise SkillGoalError(f"GraspGoal.{name} must be finite and >= 0, got {v}")


@dataclass(frozen=True)
class GraspOutcome:
    """How the grasp went (the :attr:`SkillResult.value`).

    Attributes:
        verdict: ``"held"``, ``"slipped"``, ``"weak"`` (a fingertip grip given up),
            ``"missed"``, ``"collided"`` or ``"none"`` (no attempt reached the object).
        side: the hand of the last attempt (None if none was made).
        attempts: candidates tried.
        candidate: the last :class:`pps_bt.grasping.GraspCandidate` tried, or None.
        superquadric: the fitted object model, or None.
        fit_rms_m: the fit's RMS radial distance [m] (nan when a superquadric was given).
        closure: the hand closure command at the end, [0, 1].
        curl: the finger curl at the end, [0, 1].
        T_hand_object: (4, 4) the object model's pose in the hand frame at the grasp [m]
            (what a place skill needs), or None.
        reach_s: backend time spent reaching the pre-grasp and grasp poses [s].
        in_hand_source: where ``T_hand_object`` comes from: ``"seen"`` (the object located
            in the hand after the lift) or ``"fit"`` (the fit on the table, at the grip).
        in_hand_shift_m: how far the seen object's centre lies from where the fit put it
            in the hand [m] (nan unless seen).
        in_hand_turn_rad: and its turn [rad] (nan unless seen).
    """

    verdict: str
    side: Side | None
    attempts: int
    candidate: Any
    superquadric: Any
    fit_rms_m: float
    closure: float
    curl: float
    T_hand_object: np.ndarray | None = field(default=None, repr=False)
    reach_s: float = 0.0
    in_hand_source: str = "fit"
    in_hand_shift_m: float = float("nan")
    in_hand_turn_rad: float = float("nan")


@dataclass(frozen=True)
class GraspConfig:
    """Settings of :class:`GraspSkill`.

    Attributes:
        max_attempts: candidates tried before the skill fails.
        compute_latency_s: backend time between the fit request and its use [s].
        compute_wall_timeout_s: how long a step waits for a grasp search still busy at its
            latency [s of wall time] before it counts as failed.
        approach_speed_m_s: peak speed of the approach line [m/s].
        approach_overshoot_m: the approach aims this far past the grasp pose along the
            palm's normal [m], and stops early where the palm is pressed (the fitted
            surface is a few millimetres off; a palm on the object wraps it better).
        lift_speed_m_s: peak speed of the lift [m/s].
        close_rate_per_s: closure command increase per second while closing.
        stop_curl_rate_per_s: fingers flexing slower than this have stopped [1/s].
        squeeze: closure added to the stopped closure: the grip force margin.
        settle_s: after the squeeze the lift waits at most this long [s] for the fingers
            to stop again for 0.15 s (0.3 s: the waits of 1.2 s and a firmer close, palm
            saturation ignored below closure 0.7 and squeeze 0.3, pushed the round props,
            ladybug and duck, out towards the fingertips in trials).
        open_s: a failed attempt opens the hand over this long while it backs out [s].
        empty_margin: after the close, a curl this close to an empty hand's at the
            commanded closure means the object is gone [0, 1].
        weak_margin: a curl closer than this to an empty hand's after the squeeze is a
            fingertip grip: the attempt is given up before the lift (verdict ``weak``,
            SLIPPED) and the next candidate tried [0, 1]. A palm grip on the props stops
            0.3-0.6 short; a fingertip grip 0.1-0.15.
        palm_saturation: palm pressure that stops the closing once the closure is over
            ``saturation_closure`` [0, 1].
        saturation_closure: below this closure a saturated palm does not stop the closing
            [0, 1] (0: it always does).
        weak_palm_pressure: a grip with the palm pressed over this is never a fingertip
            grip [0, 1].
        weak_curl: nor is one whose fingers curl less than this (a light closure stops
            near an empty hand's curl on any object) [0, 1].
        collision_pressure: forearm pressure that ends an approach COLLIDED [0, 1].
        cluster_gap_m: points further apart than this belong to different objects [m].
        ik_checks: best candidates checked with :class:`~pps_bt.skills.pose_ik.PoseIK`.
        ik_position_m: IK position error that still counts as reachable [m].
        ik_orientation_rad: IK orientation error that still counts as reachable [rad].
        forearm_radius_m: the forearm as a capsule of this radius about its axis (elbow
            to wrist) in the IK check [m] (the iCub's forearm: 2.5-3 cm).
        forearm_margin_m: the IK postures' forearm keeps this far from the table top, the
            object's model and the obstacle boxes [m].
        look_s: with a ``locate`` source, how long the eyes turn to the held object
            before it is located [s].
        max_seen_rms_m: a view of the held object the fitted shape fits worse than this
            (RMS radial distance) is not used [m].
        reach: the settings of the pre-grasp reach.
        sense: the hand's sensing constants.
        seed: seed of the fit's subsample.
    """

    max_attempts: int = 3
    compute_latency_s: float = 0.3
    compute_wall_timeout_s: float = 20.0
    approach_speed_m_s: float = 0.05
    approach_overshoot_m: float = 0.015
    lift_speed_m_s: float = 0.08
    close_rate_per_s: float = 1.2
    stop_curl_rate_per_s: float = 0.05
    squeeze: float = 0.25
    settle_s: float = 0.3
    open_s: float = 0.6
    empty_margin: float = 0.05
    weak_margin: float = 0.15
    palm_saturation: float = 0.95
    saturation_closure: float = 0.0
    weak_palm_pressure: float = 0.3
    weak_curl: float = 0.8
    collision_pressure: float = 0.5
    cluster_gap_m: float = 0.045
    ik_checks: int = 40
    ik_position_m: float = 0.005
    ik_orientation_rad: float = 0.1
    forearm_radius_m: float = 0.025
    forearm_margin_m: float = 0.0
    look_s: float = 0.5
    max_seen_rms_m: float = 0.006
    reach: ReachConfig = field(default_factory=ReachConfig)
    sense: HandSense = field(default_factory=HandSense)
    seed: int = 0


def check_cloud(points: np.ndarray, gap_m: float = 0.045) -> str:
    """Why a cloud cannot be one graspable object, or ``""`` when it can.

    Checks: an (N, 3) array; at least :data:`pps_bt.grasping.MIN_POINTS` finite rows; one
    connected piece (points closer than ``gap_m`` [m] linked; a second piece with at least
    10 % of the points means two objects).
    """
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from pps_bt.grasping import MIN_POINTS

    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        return f"points must be (N, 3), got {P.shape}"
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < MIN_POINTS:
        return f"{len(P)} finite points, at least {MIN_POINTS} needed"
    if len(P) > 2000:
        P = P[np.random.default_rng(0).choice(len(P), 2000, replace=False)]
    pairs = cKDTree(P).query_pairs(gap_m, output_type="ndarray")
    import scipy.sparse as sp

    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                          shape=(len(P), len(P)))
    n, labels = connected_components(graph, directed=False)
    sizes = np.sort(np.bincount(labels))[::-1]
    if n > 1 and sizes[1] >= 0.1 * len(P):
        return (f"the points form {int(np.sum(sizes >= 0.1 * len(P)))} separate pieces "
                f"(more than {gap_m * 100:.1f} cm apart): more than one object")
    return ""


def look_at(backend: Any, p_root: Any) -> None:
    """Turn the eyes to ``p_root`` (3,) [m] (None: release the neck) where the backend
    has eyes; a backend without them is left as it is (the ``locate`` source then sees
    what it can)."""
    try:
        backend.set_gaze(None if p_root is None else np.asarray(p_root, dtype=float))
    except PPSBTError:
        pass


def locate_seen(locate: Locate, name: Any, guess: Any, max_rms_m: float) -> Any:
    """The shape ``guess`` (a :class:`~pps_bt.grasping.Superquadric`, root frame)
    registered by :func:`pps_bt.grasping.locate_in_hand` to what ``locate`` sees of
    ``name`` near its centre: the :class:`~pps_bt.grasping.InHandEstimate`, or None when
    nothing is seen, the registration fails or it fits worse than ``max_rms_m`` [m]."""
    from pps_bt.grasping import GraspingError, locate_in_hand

    seen = locate(name, np.asarray(guess.center))
    if seen is None:
        return None
    try:
        est = locate_in_hand(guess, seen)
    except GraspingError:
        return None
    return est if est.rms_m <= max_rms_m else None


def _same_grasp(T_a: np.ndarray, T_b: np.ndarray, near_m: float = 0.02,
                angle_rad: float = 0.8) -> bool:
    """Two hand poses (4, 4) [m] that grip alike: palms within ``near_m`` and fingers
    (hand x) within ``angle_rad`` of each other (a grasp turned 90 degrees about the
    approach closes across the other axis of the object: not the same)."""
    if np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) >= near_m:
        return False
    return bool(float(np.dot(T_a[:3, 0], T_b[:3, 0])) > np.cos(angle_rad))


class GraspSkill(SkillBase[GraspOutcome]):
    """Pick an object (see the module docstring).

    Args:
        arms: the arm, or ``side -> arm`` (candidates are made for these hands only).
        opc: obstacles for the pre-grasp reach (see :class:`ReachSkill`), or None.
        config: the skill's settings.
        reachable: ``(side, T_root_hand) -> bool`` for the grasp search; None: the
            default forward-kinematics bounds.
        locate: what the eyes see of the held object (:data:`Locate`), or None: the
            object's pose in the hand is then the fit's at the grip.
    """

    name = "grasp"

    def __init__(self, arms: ReactiveArm | Mapping[str, ReactiveArm], opc: Any = None,
                 config: GraspConfig | None = None, reachable: Any = None,
                 locate: Locate | None = None) -> None:
        super().__init__()
        self.locate = locate
        self.arms = arms_by_side(arms)
        self.opc = opc
        self.config = config if config is not None else GraspConfig()
        self.reachable = reachable
        self._reach = ReachSkill(self.arms, opc, self.config.reach)
        self._ik: dict[str, Any] = {}
        self._worker: Worker | None = None
        self._job: Job[Any] | None = None
        self._goal: GraspGoal | None = None
        self._side: Side | None = None

    @property
    def phase(self) -> str:
        """The current phase (``fit``, ``pregrasp``, ``approach``, ``close``, ``squeeze``,
        ``lift``, ``hold``, ``look``, ``putback``, ``retreat``, ``done``)."""
        return self._phase

    @property
    def side(self) -> Side | None:
        """The hand in use (None before a candidate is chosen)."""
        return self._side

    def start(self, goal: GraspGoal) -> None:
        """Begin a grasp: the fit starts in the worker now."""
        self._check_goal(goal, GraspGoal)
        self._goal = goal
        any_arm = next(iter(self.arms.values()))
        self._backend = any_arm.backend
        self._t_start = float(self._backend.time)
        self._status = SkillStatus.RUNNING
        self._result = None
        self._candidates: list[Any] = []
        self._failed: list[np.ndarray] = []  # hand poses (4, 4) of the failed attempts
        self._attempts = 0
        self._verdict = "none"
        self._reason: FailureReason | None = None
        self._why = ""
        self._sq: Any = goal.superquadric
        self._fit_rms = float("nan")
        self._closure = 0.0
        self._feel = HandFeel(0.0, 0.0)
        self._candidate: Any = None
        self._side = None
        self._T_hand_object: np.ndarray | None = None
        self._T_grip = np.eye(4)  # the hand pose of the grip, before the lift
        self._open_from = 0.0  # the closure a failed attempt opens from
        self._last_curl = 0.0
        self._stopped_s = 0.0
        self._why_weak = ""
        self._reach_s = 0.0
        self._in_hand = ("fit", float("nan"), float("nan"))
        if self._worker is None:
            backend = self._backend
            self._worker = Worker(lambda: float(backend.time), threads=1)
        elif self._job is not None:
            self._job.cancel()
        q = self._backend.joint_positions()
        self._job = self._worker.submit(lambda: self._compute(goal, q),
                                        self.config.compute_latency_s, "grasp search",
                                        self.config.compute_wall_timeout_s)
        self._enter("fit")

    def cancel(self) -> None:
        """Hold the arm where it is (the hand keeps its closure) and end CANCELLED."""
        if self._status is not SkillStatus.RUNNING:
            return
        self._reach.cancel()
        if self._job is not None:
            self._job.cancel()
            self._job = None
        if self._side is not None:
            self.arms[self._side].hold()
        self._finish(SkillStatus.CANCELLED, None, "cancelled")

    # -- the worker --------------------------------------------------------------------
    def _compute(self, goal: GraspGoal, q_seed: Mapping[str, float]
                 ) -> tuple[str, FailureReason | None, Any, float, Any]:
        from pps_bt.grasping import (
            GraspingError,
            complete_cloud,
            fit_superquadric,
            grasp_candidates,
        )

        sq, rms = goal.superquadric, float("nan")
        if sq is None:
            assert goal.points is not None
            why = check_cloud(goal.points, self.config.cluster_gap_m)
            if why:
                return why, FailureReason.BAD_INPUT, None, rms, None
            try:
                P = goal.points
                if goal.table_z_m is not None or goal.viewpoint is not None:
                    # the table and the hidden side from the scene, not guessed by the fit
                    P = complete_cloud(P, table_z_m=goal.table_z_m, viewpoint=goal.viewpoint,
                                       seed=self.config.seed).points
                fit = fit_superquadric(P, seed=self.config.seed)
            except PPSBTError as e:  # the grasping errors and a bad table or viewpoint
                return f"cannot fit the cloud: {e}", FailureReason.BAD_INPUT, None, rms, None
            sq, rms = fit.superquadric, fit.rms_radial_m
        try:
            sides: tuple[Side, ...] = tuple(a.side for a in self.arms.values())
            gs = grasp_candidates(sq, sides=sides, table_z_m=goal.table_z_m,
                                  obstacles=goal.obstacles, reachable=self.reachable)
        except GraspingError as e:
            return f"no grasp search: {e}", FailureReason.BAD_INPUT, sq, rms, None
        if not gs.candidates:
            from pps_bt.grasping import default_reach

            at = np.eye(4)
            at[:3, 3] = sq.center
            far = not any(default_reach(a.side)(a.side, at) for a in self.arms.values())
            return gs.reason, (FailureReason.UNREACHABLE if far else FailureReason.NO_GRASP), \
                sq, rms, None
        feasible = self._pose_feasible(gs.candidates, q_seed, sq, goal.table_z_m,
                                       goal.obstacles)
        if not feasible:
            return (f"none of the {min(len(gs.candidates), self.config.ik_checks)} best of "
                    f"{len(gs.candidates)} grasp poses is reachable with its orientation "
                    f"and the forearm clear of the table and the objects",
                    FailureReason.UNREACHABLE, sq, rms, None)
        return "", None, sq, rms, feasible

    def _forearm_clear(self, ik: Any, sq: Any, table_z_m: float | None,
                       obstacles: Sequence[Any]) -> bool:
        """The forearm of an IK posture (a capsule of ``forearm_radius_m`` on its axis)
        keeps ``forearm_margin_m`` from the table top, the object and the obstacle boxes:
        a grasp search that keeps only the hand clear leaves postures whose forearm lies
        on the table or on the object (COLLIDED on the approach)."""
        if ik.forearm_m is None:
            return True
        cfg = self.config
        A, B = ik.forearm_m
        P = A + np.linspace(0.0, 1.0, 8)[:, None] * (B - A)
        need = cfg.forearm_radius_m + cfg.forearm_margin_m
        if table_z_m is not None and float(P[:, 2].min()) < table_z_m + need:
            return False
        if sq is not None:
            d = P - np.asarray(sq.center)
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                surf = np.linalg.norm(sq.surface_along(d) - np.asarray(sq.center), axis=1)
            if float(np.min(np.linalg.norm(d, axis=1) - surf)) < need:
                return False
        return all(float(box.signed_distance(P).min()) >= need for box in obstacles)

    def _pose_feasible(self, candidates: Sequence[Any], q_seed: Mapping[str, float],
                       sq: Any = None, table_z_m: float | None = None,
                       obstacles: Sequence[Any] = ()) -> list[Any]:
        """The candidates whose grasp and pre-grasp poses pass :class:`PoseIK` with the
        forearm clear (:meth:`_forearm_clear`), best first (at most ``ik_checks`` tried,
        enough kept for every attempt)."""
        from pps_bt.skills.pose_ik import PoseIK

        cfg = self.config
        for side, arm in self.arms.items():
            if side not in self._ik:
                self._ik[side] = PoseIK(arm.side, arm.config.with_torso)
        out: list[Any] = []
        for c in candidates[:cfg.ik_checks]:
            if any(_same_grasp(c.T_root_hand, o.T_root_hand) for o in out):
                continue  # a retry should close along another axis or elsewhere
            ik = self._ik[c.side]
            a = ik.solve(c.T_root_pregrasp, q_seed)
            if not a.within(cfg.ik_position_m, cfg.ik_orientation_rad) \
                    or not self._forearm_clear(a, sq, table_z_m, obstacles):
                continue
            b = ik.solve(c.T_root_hand, a.q)
            if b.within(cfg.ik_position_m, cfg.ik_orientation_rad) \
                    and self._forearm_clear(b, sq, table_z_m, obstacles):
                out.append(c)
                if len(out) >= 2 * cfg.max_attempts:
                    break
        return out

    # -- the periods -------------------------------------------------------------------
    def _enter(self, phase: str) -> None:
        self._phase = phase
        self._t_phase = float(self._backend.time)

    def step(self, obs: Observation) -> SkillStatus:
        """One period of the grasp (never blocks)."""
        if self._status is not SkillStatus.RUNNING or self._goal is None:
            return self._status
        t = float(obs.time)
        goal = self._goal
        if t - self._t_start > goal.time_limit_s:
            self._reach.cancel()
            if self._side is not None:
                self.arms[self._side].hold()
            return self._fail(FailureReason.TIMEOUT, f"not done after {goal.time_limit_s} s "
                              f"(phase {self._phase})")
        if self._side is not None:
            arm = self.arms[self._side]
            sense = dataclasses.replace(self.config.sense, side=self._side)
            self._feel = sense.feel(arm.hand_pose, self._backend.link_poses(), obs.skin)
        status: SkillStatus = getattr(self, f"_step_{self._phase}")(t)
        return status

    def _step_fit(self, t: float) -> SkillStatus:
        job = self._job
        assert job is not None
        status = job.poll(t)
        if status is JobStatus.RUNNING:
            return self._status
        self._job = None
        if status is not JobStatus.DONE:
            return self._fail(FailureReason.NO_GRASP, f"the grasp search failed: {job.error}")
        why, reason, sq, rms, feasible = job.value
        self._sq, self._fit_rms = sq, rms
        if reason is not None:
            return self._fail(reason, why)
        self._candidates = list(feasible)
        return self._next_candidate()

    def _next_candidate(self) -> SkillStatus:
        cfg = self.config
        while self._candidates:
            c = self._candidates.pop(0)
            if any(_same_grasp(c.T_root_hand, f) for f in self._failed):
                continue
            if self._attempts >= cfg.max_attempts:
                break
            self._attempts += 1
            self._candidate, self._side = c, c.side
            arm = self.arms[c.side]
            arm.ignore_stimuli((self._goal.object_name,) if self._goal else ())
            arm.exempt_touch(())
            self._backend.set_hand_closure(c.side, 0.0)
            self._closure = 0.0
            self._reach.start(ReachGoal(c.side, c.T_root_pregrasp, position_tolerance_m=0.015,
                                        orientation_tolerance_rad=0.3, time_limit_s=15.0,
                                        target_object=self._goal.object_name
                                        if self._goal else None))
            self._t_reach0 = float(self._backend.time)
            self._enter("pregrasp")
            return self._status
        reason = self._reason or FailureReason.NO_GRASP
        return self._fail(reason, self._why or "no candidate left to try")

    def _attempt_failed(self, verdict: str, reason: FailureReason, why: str) -> SkillStatus:
        self._verdict, self._reason, self._why = verdict, reason, why
        if self._candidate is not None:
            self._failed.append(np.asarray(self._candidate.T_root_hand))
        assert self._side is not None
        arm = self.arms[self._side]
        self._open_from = self._closure  # opened over open_s in the retreat: fingers that
        # snap open flick a light or tall object off the table
        arm.exempt_touch(("hand", "fingertips"))
        # back out along the approach while the fingers open (straight up, the opening
        # fingers would flick the object aside), then the next pre-grasp reach
        back = arm.hand_pose
        palm = back[:3, 2] if self._side == "right" else -back[:3, 2]
        back[:3, 3] += -0.06 * palm + (0.0, 0.0, 0.02)
        arm.move_to(back, 0.08)
        self._enter("retreat")
        return self._status

    def _step_retreat(self, t: float) -> SkillStatus:
        assert self._side is not None
        self._closure = self._open_from * max(0.0, 1.0 - (t - self._t_phase)
                                              / self.config.open_s)
        self._backend.set_hand_closure(self._side, self._closure)
        state = self.arms[self._side].state
        if state is not None and ((state.path_done and self._closure == 0.0)
                                  or t - self._t_phase > 4.0):
            self._backend.set_hand_closure(self._side, 0.0)
            self._closure = 0.0
            self.arms[self._side].exempt_touch(())
            if self._attempts >= self.config.max_attempts:
                return self._fail(self._reason or FailureReason.NO_GRASP,
                                  f"{self._attempts} attempts; last: {self._why}")
            return self._next_candidate()
        return self._status

    def _step_pregrasp(self, t: float) -> SkillStatus:
        st = self._reach.step(Observation(t, {}))
        if st is SkillStatus.RUNNING:
            return self._status
        r = self._reach.result
        assert r is not None and self._side is not None
        if not r.ok:
            self._verdict, self._reason = "none", r.reason
            self._why = f"pre-grasp reach: {r.message}"
            if self._candidate is not None:
                self._failed.append(np.asarray(self._candidate.T_root_hand))
            if self._attempts >= self.config.max_attempts:
                return self._fail(r.reason or FailureReason.STALLED, self._why)
            return self._next_candidate()
        arm = self.arms[self._side]
        arm.exempt_touch(("hand", "fingertips"))
        T = np.array(self._candidate.T_root_hand)
        palm = T[:3, 2] if self._side == "right" else -T[:3, 2]  # where the palm faces
        T[:3, 3] += self.config.approach_overshoot_m * palm
        arm.move_to(T, self.config.approach_speed_m_s)
        self._enter("approach")
        return self._status

    def _step_approach(self, t: float) -> SkillStatus:
        assert self._side is not None
        state = self.arms[self._side].state
        if state is None:
            return self._status
        fore = max((v for k, v in self._backend.skin_pressures().items()
                    if k.startswith(self._side[0] + "_forearm")), default=0.0)
        if fore > self.config.collision_pressure:
            return self._attempt_failed("collided", FailureReason.COLLIDED,
                                        f"forearm pressure {fore:.2f} during the approach")
        settled = state.path_done and (state.goal_error_m < 0.01
                                       or t - self._t_phase > 1.0 + self._line_s())
        if settled or self._feel.palm_pressure > 0.3:
            self._reach_s += t - self._t_reach0
            self._last_curl = self._feel.curl
            self._stopped_s = 0.0
            self._enter("close")
        return self._status

    def _empty(self) -> bool:
        """Nothing between the fingers: the curl is within ``empty_margin`` of what an
        empty hand reaches at the closure commanded (:func:`pps_bt.skills.handover.
        empty_curl`; a grip held at 0.75 curls to 0.85 on nothing), or past
        :attr:`HandSense.empty_curl`."""
        from pps_bt.skills.handover import empty_curl

        top = min(self.config.sense.empty_curl,
                  empty_curl(self._closure) - self.config.empty_margin)
        return self._feel.curl >= top

    def _margin(self) -> float:
        """How far the curl is short of an empty hand's at the closure commanded."""
        from pps_bt.skills.handover import empty_curl

        return empty_curl(self._closure) - self._feel.curl

    def _weak(self) -> bool:
        """The fingers stopped only just short of an empty hand's curl: they hold the
        object by the fingertips (an edge or the far side of a surface the fit put too
        near), a grip that lifts it and loses it on the way or while waiting; a small
        part pressed into the palm (the duck's neck) curls them as far and holds."""
        return (self._feel.curl >= self.config.weak_curl
                and self._margin() < self.config.weak_margin
                and self._feel.palm_pressure < self.config.weak_palm_pressure)

    def _line_s(self) -> float:
        assert self._side is not None
        tgt = self.arms[self._side].target
        return float(getattr(tgt, "duration_s", 0.0))

    def _track_stop(self, armed: bool = True) -> None:
        """Count how long the fingers have flexed slower than ``stop_curl_rate_per_s``
        (``_stopped_s`` [s]; reset while not ``armed``)."""
        dt = float(self._backend.control_dt)
        rate = (self._feel.curl - self._last_curl) / dt
        self._last_curl = self._feel.curl
        self._stopped_s = self._stopped_s + dt if (rate < self.config.stop_curl_rate_per_s
                                                   and armed) else 0.0

    def _step_close(self, t: float) -> SkillStatus:
        cfg = self.config
        assert self._side is not None
        dt = float(self._backend.control_dt)
        curl = self._feel.curl
        self._track_stop(armed=self._closure > 0.2)
        saturated = (self._feel.palm_pressure >= cfg.palm_saturation
                     and self._closure > cfg.saturation_closure)
        if curl >= cfg.sense.empty_curl:
            return self._attempt_failed("missed", FailureReason.MISSED,
                                        f"fingers closed on nothing (curl {curl:.2f})")
        if self._closure >= 1.0 or self._stopped_s >= 0.1 or saturated:
            self._closure = min(1.0, self._closure + cfg.squeeze)
            self._backend.set_hand_closure(self._side, self._closure)
            self._grip_curl = curl
            self._stopped_s = 0.0
            self._enter("squeeze")
            return self._status
        self._closure = min(1.0, self._closure + cfg.close_rate_per_s * dt)
        self._backend.set_hand_closure(self._side, self._closure)
        return self._status

    def _step_squeeze(self, t: float) -> SkillStatus:
        assert self._side is not None
        self._track_stop()
        # the fingers wrap the object while the table still holds it: lifted half-wrapped
        # it turns in the grip and sits elsewhere in the hand than the fit said
        if t - self._t_phase < 0.3 or (self._stopped_s < 0.15
                                       and t - self._t_phase < self.config.settle_s):
            return self._status
        if self._empty():
            return self._attempt_failed("missed", FailureReason.MISSED,
                                        f"fingers closed on nothing (curl {self._feel.curl:.2f})")
        if self._weak():  # fingertips on an edge: it would hold the lift and drop later
            return self._attempt_failed("weak", FailureReason.SLIPPED,
                                        f"a fingertip grip (curl {self._feel.curl:.2f}, "
                                        f"{self._margin():.2f} short of an empty hand's)")
        arm = self.arms[self._side]
        T_hand = arm.hand_pose
        if self._sq is not None:
            self._T_hand_object = readonly(np.linalg.inv(T_hand) @ self._sq.T_root_sq)
        self._T_grip = T_hand
        up = T_hand.copy()
        up[2, 3] += self._goal.lift_m if self._goal else 0.1
        arm.move_to(up, self.config.lift_speed_m_s)
        self._enter("lift")
        return self._status

    def _put_back(self, during: str) -> SkillStatus:
        """The grip slid to the fingertips while lifted: lower the object back to where
        it was picked (not dropped from the air), then open and try the next candidate."""
        assert self._side is not None
        self._why_weak = (f"the grip slid to the fingertips during the {during} (curl "
                          f"{self._feel.curl:.2f}, {self._margin():.2f} short of an empty "
                          f"hand's): put back")
        T = self._T_grip.copy()
        T[2, 3] += 0.005
        self.arms[self._side].move_to(T, self.config.lift_speed_m_s)
        self._enter("putback")
        return self._status

    def _step_putback(self, t: float) -> SkillStatus:
        assert self._side is not None
        state = self.arms[self._side].state
        down = state is not None and (state.T_root_hand[2, 3] < self._T_grip[2, 3] + 0.03
                                      and state.tracking_error_m > 0.015)  # touched down
        if state is not None and (state.path_done or down or self._empty()):
            return self._attempt_failed("weak", FailureReason.SLIPPED, self._why_weak)
        return self._status

    def _step_lift(self, t: float) -> SkillStatus:
        assert self._side is not None
        if self._empty():
            return self._attempt_failed("slipped", FailureReason.SLIPPED,
                                        f"the fingers closed during the lift "
                                        f"(curl {self._feel.curl:.2f})")
        if self._weak():
            return self._put_back("lift")
        state = self.arms[self._side].state
        if state is not None and state.path_done:
            self._enter("hold")
        return self._status

    def _step_hold(self, t: float) -> SkillStatus:
        assert self._goal is not None
        if self._empty():
            return self._attempt_failed("slipped", FailureReason.SLIPPED,
                                        f"the fingers closed during the hold "
                                        f"(curl {self._feel.curl:.2f})")
        if self._weak():
            return self._put_back("hold")
        if t - self._t_phase >= self._goal.hold_s:
            self._verdict = "held"
            if self.locate is not None and self._T_hand_object is not None:
                look_at(self._backend, self._predicted_object().center)
                self._enter("look")
                return self._status
            return self._held()
        return self._status

    def _predicted_object(self) -> Any:
        """The fitted shape where the grip says it is now (root frame)."""
        from pps_bt.grasping import Superquadric

        assert self._side is not None and self._T_hand_object is not None
        T = self.arms[self._side].hand_pose @ self._T_hand_object
        return Superquadric.from_pose(self._sq.sizes, self._sq.exponents, T)

    def _step_look(self, t: float) -> SkillStatus:
        """The eyes on the held object: locate it in the hand (see the module docstring)."""
        if self._empty():
            look_at(self._backend, None)
            return self._attempt_failed("slipped", FailureReason.SLIPPED,
                                        f"the fingers closed while looking at the object "
                                        f"(curl {self._feel.curl:.2f})")
        if t - self._t_phase < self.config.look_s:
            return self._status
        assert self._goal is not None and self.locate is not None and self._side is not None
        est = locate_seen(self.locate, self._goal.object_name, self._predicted_object(),
                          self.config.max_seen_rms_m)
        look_at(self._backend, None)
        if est is not None:
            T_hand = self.arms[self._side].hand_pose
            self._T_hand_object = readonly(np.linalg.inv(T_hand)
                                           @ est.superquadric.T_root_sq)
            self._in_hand = ("seen", est.shift_m, est.turn_rad)
        return self._held()

    def _held(self) -> SkillStatus:
        assert self._goal is not None
        seen = (f"; seen in the hand {self._in_hand[1] * 1e3:.0f} mm from the fit's pose"
                if self._in_hand[0] == "seen" else "")
        return self._finish(SkillStatus.SUCCEEDED, None,
                            f"held after a {self._goal.lift_m * 100:.0f} cm lift and "
                            f"{self._goal.hold_s:.1f} s: curl {self._feel.curl:.2f}, "
                            f"palm {self._feel.palm_pressure:.2f}{seen}")

    def grip_ok(self, obs: Observation) -> bool:
        """Whether the hand of the last grasp still holds something now (a query a tree
        polls while it carries the object): the fingers stopped short of an empty hand's
        curl at the grip's closure, from the robot's own sensors. False before a grasp
        has chosen a hand."""
        from pps_bt.skills.handover import grips

        if self._side is None:
            return False
        sense = dataclasses.replace(self.config.sense, side=self._side)
        feel = sense.feel(self.arms[self._side].hand_pose, self._backend.link_poses(),
                          obs.skin)
        return grips(feel, sense, self._closure if self._closure > 0 else None)

    # -- endings -----------------------------------------------------------------------
    def _fail(self, reason: FailureReason, message: str) -> SkillStatus:
        return self._finish(SkillStatus.FAILED, reason, message)

    def _finish(self, status: SkillStatus, reason: FailureReason | None,
                message: str) -> SkillStatus:
        self._status = status
        self._phase = "done"
        out = GraspOutcome(self._verdict, self._side, self._attempts, self._candidate, self._sq,
                           self._fit_rms, self._closure, self._feel.curl, self._T_hand_object,
                           self._reach_s, *self._in_hand)
        self._result = SkillResult(status, reason, message, self._t_start,
                                   float(self._backend.time), out)
        return status

