"""The controller's experiments in the simulated world (thesis §3.3.2-§3.3.4, Fig. 4.2).

Each experiment runs the :class:`~pps_bt.control.controller.ReactiveController` on the
simulated iCub (position-direct servos, 2 ms physics, 20 ms control) while the scripted
partner interferes, with visual PPS from the partner's ground-truth body parts and tactile
points from the simulated skin, and records what Fig. 3.8 shows: per body part the
distance to the partner's hand and head and the PPS activation, joint velocities inside
their adaptive bounds, and the end-effector error.

* ``static-target`` (§3.3.2): hold a static hand target while the partner's left hand and
  then the head approach; all valences 0.
* ``modulated-target`` (§3.3.3): the same with the hands attenuated (θ = −0.5, contactable,
  Eq. 4.2) and the head expanded (θ = +1). Run over many seeds it gives the safety
  figures: closest approach of the arm to the head, limits never exceeded, return to task.
* ``circle`` (§3.3.4): follow a circle (r = 5 cm, 8 s a lap) while the partner interferes
  from t = 8 s; valences as §3.3.3.
* ``tactile-push`` (Fig. 4.2): a 1 cm probe presses the top of the forearm; the skin's
  super-contact (gain 3x visual) pushes the elbow away.

* ``head-speed-sweep``: ``modulated-target`` at several head approach speeds, with and
  without avoidance on the same seeds (:func:`run_head_speed_sweep`).
* ``rule-sweep``: ``modulated-target`` under the published rule and the lever-normalised
  one at several retreat speeds, with and without the fingertip receptive fields
  (:func:`run_rule_sweep`): the ablation behind the controller's defaults.
* ``pursuit``: a fresh partner per run whose head (and left hand) pursues the arm from
  the front, the side or above at 0.05-0.3 m/s, 7 or 10 DoF (:mod:`.pursuit`).
* ``planner-tracking`` (§5.3.4): the controller tracks the multiple-Cartesian-point
  planner's trajectories for hand, forearm midpoint and elbow on seeded tabletop scenes
  (:func:`run_planner_tracking`).

The partner's motions are jittered by the seed (targets ±2 cm, speeds ±10 %, start times
±0.2 s). The head clearance is the closest distance between the robot's collision geometry
(the convex hulls of torso, chest and right-arm links, the palm box and the finger
capsules of the simulated world) and the surface of the partner's head sphere, computed
by MuJoCo (:func:`min_geom_distance`). The per-body-part distances of Fig. 3.8 are from
the skin taxels (what the PPS sees) to the surface of the partner's part sphere.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from pps_bt.control.errors import ControllerConfigError

if TYPE_CHECKING:
    from pps_bt.control.pps_limit import AvoidanceRule

__all__ = ["Scenario", "SCENARIOS", "EXPERIMENTS", "EpisodeLog", "robot_geoms",
           "min_geom_distance", "run_episode", "run_experiment", "run_head_speed_sweep",
           "run_planner_tracking", "run_rule_sweep", "RuleVariant", "RULE_VARIANTS"]

IN_FRONT_INSIDE = np.array([-1.0, -1.0, 0.0]) / np.sqrt(2.0)
"""Unit direction in front of the robot and toward its midline (where the palm faces)."""


@dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name: CLI name.
        section: where the thesis describes it.
        duration_s: simulated time of one run [s].
        hand_valence: θ of the partner's hands.
        head_valence: θ of the partner's head.
        target: ``"static"`` (hold the start pose) or ``"circle"``.
        probe: a skin probe presses the forearm (Fig. 4.2) instead of the partner moving.
        leave_s: when the partner has withdrawn; error after it measures return to task [s].
        head_speed_m_s: speed of the partner's head leaning in [m/s].
        head_hold_s: how long the head stays at its closest before leaning back [s].
        scripted: the partner plays the scripted hand-then-head motions; False: the
            caller moves it (the pursuit experiment steers it every period).
    """

    name: str
    section: str
    duration_s: float
    hand_valence: float
    head_valence: float
    target: Literal["static", "circle"] = "static"
    probe: bool = False
    leave_s: float = 17.0
    head_speed_m_s: float = 0.2
    head_hold_s: float = 2.0
    scripted: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.head_speed_m_s) and self.head_speed_m_s > 0):
            raise ControllerConfigError(
                f"head_speed_m_s={self.head_speed_m_s} must be a positive speed [m/s]")
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ControllerConfigError(f"duration_s={self.duration_s} must be > 0 [s]")

    def with_head_speed(self, speed_m_s: float, lean_distance_m: float) -> Scenario:
        """This scenario with the head leaning in at ``speed_m_s`` [m/s].

        The head stands upright again ``head_hold_s`` after it can have covered
        ``lean_distance_m`` [m] (never earlier than the 4.5 s of the default script), and
        the run lasts until 5 s after the partner has withdrawn.
        """
        scen = dataclasses.replace(self, head_speed_m_s=speed_m_s)
        lean = _lean_time_s(scen, lean_distance_m)
        leave = 2.0 + 7.0 + lean + 3.5
        return dataclasses.replace(scen, leave_s=max(self.leave_s, leave),
                                   duration_s=max(self.duration_s, leave + 5.0))


SCENARIOS: dict[str, Scenario] = {
    "static-target": Scenario("static-target", "§3.3.2", 22.0, 0.0, 0.0),
    "modulated-target": Scenario("modulated-target", "§3.3.3", 22.0, -0.5, 1.0),
    "circle": Scenario("circle", "§3.3.4", 26.0, -0.5, 1.0, target="circle", leave_s=22.0),
    "tactile-push": Scenario("tactile-push", "Fig. 4.2", 8.0, 0.0, 0.0, probe=True, leave_s=6.0),
}

EXPERIMENTS: tuple[str, ...] = (*SCENARIOS, "head-speed-sweep", "rule-sweep",
                                "planner-tracking", "pursuit")
"""Every name ``pps-bt experiment`` accepts."""

HEAD_SPEEDS_M_S: tuple[float, ...] = (0.05, 0.1, 0.2)
"""Head approach speeds of ``head-speed-sweep`` [m/s] (the default script leans at 0.2)."""

PLOT_JOINTS: tuple[str, ...] = ("r_shoulder_pitch", "r_elbow")
"""The two joints drawn in the velocity panels (Fig. 3.8 shows two of seven)."""


@dataclass
class EpisodeLog:
    """Time series of one run (arrays of length T, joint arrays (T, n)).

    Attributes:
        t: time [s].
        hand_error_m: distance of the simulated hand (``r_hand_dh``) from its reference [m].
        dist_m: ``"{robot part}/{partner part}" -> `` surface distance [m] (robot part
            ``hand`` or ``forearm``; partner part ``left_hand`` or ``head``).
        activation: ``"hand"``/``"forearm"`` -> highest taxel activation of the body part.
        qdot: commanded joint velocity [rad/s]; lower, upper: its bounds [rad/s].
        qvel: measured joint velocity [rad/s]; q: measured joint position [rad].
        status: per step ``ok``/``bands_relaxed``/``safe_stop``.
        head_clearance_m: closest distance of the robot's arm and torso collision geometry
            to the partner's head sphere, surface to surface (:func:`min_geom_distance`) [m].
        head_clearance_skin_m: the same from the skin taxels and link origins of the arm
            (the sampled points the first version measured) [m].
        head_closest_body: robot body of the geom closest to the head, per step.
        tactile_points: number of tactile points per step.
    """

    joint_names: tuple[str, ...]
    t: list[float] = field(default_factory=list)
    hand_error_m: list[float] = field(default_factory=list)
    dist_m: dict[str, list[float]] = field(default_factory=dict)
    activation: dict[str, list[float]] = field(default_factory=dict)
    qdot: list[np.ndarray] = field(default_factory=list)
    lower: list[np.ndarray] = field(default_factory=list)
    upper: list[np.ndarray] = field(default_factory=list)
    qvel: list[np.ndarray] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    head_clearance_m: list[float] = field(default_factory=list)
    head_clearance_skin_m: list[float] = field(default_factory=list)
    head_closest_body: list[str] = field(default_factory=list)
    tactile_points: list[int] = field(default_factory=list)


def _partner_script(scenario: Scenario, p_hand: np.ndarray, n_palm: np.ndarray,
                    rng: np.random.Generator, lean_m: float = 0.0) -> list[Any]:
    """The partner's motions: left hand toward the robot's hand, then the head leans in.

    Both come from where the robot's skin can see them: the hand from in front and
    inside, the head from the palm side (along the palm normal, tilted up), because the
    receptive fields cover the palm and the forearm's circumference, not the fingertips.
    The head's goal puts its surface 14 cm from the hand point: the arm must retreat to
    keep 15 cm. It leans in at ``scenario.head_speed_m_s`` and goes back upright after
    covering ``lean_m`` [m] (its start-to-goal distance) and holding ``head_hold_s``.
    """
    from pps_bt.sim import motion

    t0 = 8.0 if scenario.target == "circle" else 2.0
    hand_goal = p_hand + 0.08 * IN_FRONT_INSIDE
    plan = [
        motion.move_hand("left", hand_goal, speed=0.25, start=t0),
        motion.rest_hand("left", speed=0.3, start=t0 + 5.0),
        motion.lean_head(_head_goal(p_hand, n_palm), speed=scenario.head_speed_m_s,
                         start=t0 + 7.0),
        motion.upright(speed=0.3, start=t0 + 7.0 + _lean_time_s(scenario, lean_m)),
    ]
    return motion.jitter(plan, rng)


def _head_goal(p_hand: np.ndarray, n_palm: np.ndarray) -> np.ndarray:
    """Head centre goal: 0.24 m from the hand point along the palm normal tilted up [m]."""
    up = n_palm + np.array([0.0, 0.0, 0.3])
    return np.asarray(p_hand + 0.24 * up / np.linalg.norm(up))


def _lean_time_s(scenario: Scenario, lean_distance_m: float) -> float:
    """From the start of the head's lean to its start back upright [s] (4.5 s at least)."""
    return max(4.5, lean_distance_m / scenario.head_speed_m_s + scenario.head_hold_s)


def _probe_path(scenario: Scenario, world: Any, start_s: float = 1.0) -> Callable[[float], Any]:
    """Probe position over time: onto the top of the forearm, press 1.5 cm, withdraw."""
    from pps_bt.robot import taxels

    poses = world.link_poses()
    best = None
    for tx in taxels("right", "forearm"):
        T = poses[tx.link]
        n = T[:3, :3] @ tx.n_link
        if best is None or n[2] > best[1][2]:
            best = (T[:3, :3] @ tx.p_link + T[:3, 3], n)
    assert best is not None
    p, n = best
    outside, inside = p + 0.03 * n, p - 0.015 * n

    def at(t: float) -> Any:
        if t < start_s or t > scenario.leave_s - 1.0:
            return None
        s = min((t - start_s) / 2.0, 1.0)
        return (1 - s) * outside + s * inside

    return at


def _surface_distance(points: np.ndarray, centre: np.ndarray, radius: float) -> float:
    return float(np.min(np.linalg.norm(points - centre, axis=1)) - radius)


ARM_BODIES: tuple[str, ...] = ("torso_1", "torso_2", "chest")
"""Robot bodies besides the arm's subtree whose collision geometry counts for clearance."""


def robot_geoms(model: Any, side: Literal["right", "left"] = "right",
                prefix: str = "icub/") -> tuple[int, ...]:
    """Ids of the robot geoms the head clearance is measured from.

    Every geom of the bodies in the subtree of ``{r,l}_shoulder_1`` (upper arm, forearm,
    wrist, palm, fingers and thumb) and of the torso and chest bodies
    (:data:`ARM_BODIES`), whatever their collision flags: the convex-hull meshes, the palm
    box and the phalanx capsules of the simulated iCub.

    Args:
        model: the world's ``mujoco.MjModel``.
        side: which arm.
        prefix: name prefix of the robot's bodies in the composed model.

    Raises:
        ControllerConfigError: the model has no such arm.
    """
    import mujoco

    s = "r" if side == "right" else "l"
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{prefix}{s}_shoulder_1")
    if root < 0:
        raise ControllerConfigError(
            f"model has no body {prefix}{s}_shoulder_1; pass the robot's name prefix")
    extra = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + b) for b in ARM_BODIES}
    bodies = set(extra) - {-1}
    for b in range(model.nbody):
        k = b
        while k > 0 and k != root:
            k = int(model.body_parentid[k])
        if k == root:
            bodies.add(b)
    return tuple(g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies)


def min_geom_distance(model: Any, data: Any, geom: int, others: tuple[int, ...],
                      distmax_m: float = 2.0) -> tuple[float, int]:
    """Closest surface-to-surface distance from ``geom`` to any of ``others`` [m].

    MuJoCo's ``mj_geomDistance`` (exact for primitives, GJK/EPA on the convex hull of a
    mesh) on the poses in ``data`` (``geom_xpos``/``geom_xmat`` of the last kinematics
    pass); negative when the geoms interpenetrate.

    Returns:
        (distance [m], id of the closest geom of ``others``); (``distmax_m``, -1) when all
        are farther than ``distmax_m``.
    """
    import mujoco

    # bounding spheres give a lower bound per geom; only geoms that can beat the best
    # so far get the exact (GJK on meshes, ~0.1-0.5 ms) query
    idx = np.asarray(others, dtype=int)
    centre = data.geom_xpos[geom]
    lower = (np.linalg.norm(data.geom_xpos[idx] - centre, axis=1)
             - model.geom_rbound[idx] - model.geom_rbound[geom])
    best, arg = distmax_m, -1
    fromto = np.zeros(6)
    for k in np.argsort(lower):
        if lower[k] >= best:
            break
        g = int(idx[k])
        d = mujoco.mj_geomDistance(model, data, geom, g, best, fromto)
        if d < best:
            best, arg = float(d), g
    return best, arg


def run_episode(scenario: Scenario, seed: int, world: Any, with_torso: bool = False,
                avoidance: bool = True, avoidance_speed: float | None = None,
                controller: Mapping[str, Any] | None = None,
                fingertips: bool = True, pps_threshold: float | None = None,
                hand_back: bool = True, chest: bool = False,
                partner_step: Callable[[float], bool] | None = None,
                perception: str | None = None, anticipation_s: float = 0.0,
                left_arm: bool = False) -> EpisodeLog:
    """One run of ``scenario`` on ``world`` (a ``pps_bt.sim.World``, reset here).

    Args:
        scenario: which experiment.
        seed: seeds the partner's motion jitter.
        world: the simulated world (built once, reused across runs).
        with_torso: control 10 DoF instead of 7.
        avoidance: pass the PPS and tactile points to the controller; False gives the
            no-avoidance baseline (same partner motions, points only logged).
        avoidance_speed: :math:`V_C` [rad/s]; None: the published 50 deg/s.
        controller: other :class:`~pps_bt.control.controller.ControllerConfig` fields to
            override (e.g. ``{"avoidance_rule": "normalised"}``).
        fingertips: give the PPS the fingertip receptive fields too (68 taxels, see
            :mod:`pps_bt.robot.skin`); False: the thesis' 58 (palms and forearms).
        hand_back: give the PPS the back-of-hand receptive fields too (+36 taxels, see
            :mod:`pps_bt.robot.skin`).
        chest: give the PPS the chest's receptive fields too (+18 taxels; their points
            move the torso, so they act with ``with_torso`` only; both halves go to this
            arm's controller).
        pps_threshold: activation above which taxels make PPS points (Eq. 3.3); None:
            the thesis' 0.2 under the published rule, 0.1 under the normalised one, whose
            points between 0.1 and its 0.2 trigger slow the approach (no push).
        partner_step: called at the start of every period with the time [s], after the
            physics step (to steer the partner in closed loop); returning False ends the
            run early.
        perception: None: the PPS reads the partner's true parts; ``"oracle"``,
            ``"rgbd"`` or ``"stereo"``: what a perception node on the eyes wrote to an OPC
            (:func:`pps_bt.experiments.bench_perception.partner_perception`), the eyes
            following the perceived head. The figures logged stay the true ones.
        anticipation_s: > 0: the PPS also sees each partner part the robot may not touch
            (the head) where its velocity (its last period's displacement over the
            period) carries it in this many seconds (:meth:`~pps_bt.pps.Stimulus.ahead`),
            so the arm gives way earlier to a head closing in fast [s]; 0: where it is.
        left_arm: the left arm gives way too: its own 7-DoF controller holds the left hand
            where it is and takes the left arm's PPS points (as the skills' two arms do);
            False: it holds its joints (the torso, in 10 DoF, carries it along).

    Returns:
        The run's time series.
    """
    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.control.targets import CircleTrajectory, StaticTarget
    from pps_bt.pps import PeripersonalSpace, SkinLayout, Stimulus
    from pps_bt.robot import BodyPart, taxels

    rng = np.random.default_rng(seed)
    world.reset(seed)
    names = world.joint_names
    config = ControllerConfig(with_torso=with_torso)
    if avoidance_speed is not None:
        config = dataclasses.replace(config, avoidance_speed=avoidance_speed)
    if controller:
        config = dataclasses.replace(config, **dict(controller))
    ctrl = ReactiveController(config)
    q = world.joint_positions(names)
    ctrl.reset(q)
    p_hand = ctrl.hand_position()
    R_hand = ctrl.hand_pose()[:3, :3]
    left = left_target = None
    if left_arm:
        left = ReactiveController(dataclasses.replace(config, side="left", with_torso=False))
        left.reset(world.joint_positions(world.joint_names))
        left_target = StaticTarget(left.hand_position(), left.hand_pose()[:3, :3])
    target = (CircleTrajectory(p_hand, 0.05, 8.0, R_root_hand=R_hand)
              if scenario.target == "circle" else StaticTarget(p_hand, R_hand))
    probe = None
    if scenario.probe:
        probe = _probe_path(scenario, world)
    elif scenario.scripted:
        head0 = world.human.parts()["head"][0]
        lean_m = float(np.linalg.norm(_head_goal(p_hand, R_hand[:, 2]) - head0))
        world.human.play(_partner_script(scenario, p_hand, R_hand[:, 2], rng, lean_m))
    node = opc = None
    if perception is not None:
        from pps_bt.experiments.bench_perception import partner_perception, partner_stimuli

        node, opc = partner_perception(world, perception, seed)
        world.set_gaze(0.5 * (world.human.parts()["head"][0] + p_hand))
    import mujoco

    head_geom = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, "human_head")
    arm_geoms = robot_geoms(world.model, "right")
    if pps_threshold is None:
        pps_threshold = 0.2 if config.avoidance_rule == "published" else 0.1
    pps = PeripersonalSpace(threshold=pps_threshold,
                            layout=SkinLayout.default(fingertips, hand_back, chest))
    extra_parts: list[BodyPart] = []
    if fingertips:
        extra_parts.append("fingertips")
    if hand_back:
        extra_parts.append("hand_back")
    hand_taxels = taxels("right", "hand") + tuple(t for part in extra_parts
                                                  for t in taxels("right", part))
    arm_taxels = hand_taxels + taxels("right", "forearm")
    arm_links = ("r_shoulder_1", "r_shoulder_2", "r_shoulder_3", "r_elbow_1", "r_forearm",
                 "r_wrist_1", "r_hand")
    valence = {"head": scenario.head_valence, "left_hand": scenario.hand_valence,
               "right_hand": scenario.hand_valence}
    # Eq. 4.2: a valence can attenuate only a contactable stimulus; the partner's hands
    # are (a handover touches them), the head never is
    contactable = {"left_hand", "right_hand"}
    log = EpisodeLog(ctrl.joint_names)
    for key in ("hand/left_hand", "hand/head", "forearm/left_hand", "forearm/head"):
        log.dist_m[key] = []
    log.activation = {"hand": [], "forearm": []}
    steps = int(round(scenario.duration_s / world.control_dt))
    last_seen: dict[str, np.ndarray] = {}
    for _ in range(steps):
        t = world.time
        if partner_step is not None and not partner_step(t):
            break
        if probe is not None:
            world.set_probe(probe(t))
        q = world.joint_positions(names)
        poses = world.link_poses()
        parts = world.human.parts()
        stimuli = [Stimulus(n, p, r, valence[n], n in contactable) for n, (p, r) in parts.items()
                   if n in valence]
        if anticipation_s > 0.0:
            for n in [n for n in valence if n not in contactable and n in last_seen]:
                v = (parts[n][0] - last_seen[n]) / world.control_dt
                stimuli.append(Stimulus(n, parts[n][0], parts[n][1], valence[n], False,
                                        v).ahead(anticipation_s))
            last_seen = {n: np.array(parts[n][0]) for n in valence if n in parts}
        if node is not None and opc is not None:
            node.tick()
            stimuli = partner_stimuli(opc, valence, contactable)
        state = pps.evaluate(poses, stimuli)
        # the right arm's points, and the chest's (both halves: with the torso controlled,
        # this controller is the one that can move it)
        points = [p for p in state.points if p.side == "right" or p.part == "chest"]
        touch = [p for p in pps.tactile_points_skin(state.skin, world.skin_pressures())
                 if p.side == "right"]
        sample = target.sample(t)
        cmd = ctrl.step(q, sample, points + touch if avoidance else [])
        world.set_joint_references(cmd.joint_references())
        if left is not None and left_target is not None:
            left_points = [p for p in state.points if p.side == "left" and p.part != "chest"]
            left_cmd = left.step(q, left_target.sample(t), left_points if avoidance else [])
            world.set_joint_references(left_cmd.joint_references())
        # logging (Fig. 3.8 quantities) on the state the controller saw
        skin = np.array([poses[tx.link][:3, :3] @ tx.p_link + poses[tx.link][:3, 3]
                         for tx in arm_taxels])
        hand_pts, fore_pts = skin[:len(hand_taxels)], skin[len(hand_taxels):]
        arm_pts = np.vstack([skin, [poses[n][:3, 3] for n in arm_links]])
        log.head_clearance_skin_m.append(_surface_distance(arm_pts, *parts["head"]))
        parts_pts: tuple[tuple[Literal["hand", "forearm"], np.ndarray], ...] = (
            ("hand", hand_pts), ("forearm", fore_pts))
        for robot, pts in parts_pts:
            for partner in ("left_hand", "head"):
                c, r = parts[partner]
                log.dist_m[f"{robot}/{partner}"].append(_surface_distance(pts, c, r))
            act = state.activation_of("right", robot)
            if robot == "hand":
                act = max([act, *(state.activation_of("right", part) for part in extra_parts)])
            log.activation[robot].append(act)
        d_head, g_head = min_geom_distance(world.model, world.data, head_geom, arm_geoms)
        log.head_clearance_m.append(d_head)
        log.head_closest_body.append(
            world.model.body(int(world.model.geom_bodyid[g_head])).name if g_head >= 0 else "")
        log.t.append(t)
        # the real hand (sim), not the controller's model at its reference
        p_sim = poses["r_hand_dh"][:3, 3]
        log.hand_error_m.append(float(np.linalg.norm(p_sim - sample.p_root_hand)))
        log.qdot.append(cmd.qdot)
        log.lower.append(cmd.lower)
        log.upper.append(cmd.upper)
        log.q.append(np.fromiter(world.joint_positions(ctrl.joint_names).values(), float))
        log.qvel.append(np.fromiter(world.joint_velocities(ctrl.joint_names).values(), float))
        log.status.append(cmd.status.value)
        log.tactile_points.append(len(touch))
        world.step()
    if probe is not None:
        world.set_probe(None)
    return log


def summarise(scenario: Scenario, log: EpisodeLog, q_lower: np.ndarray, q_upper: np.ndarray,
              max_speed: float) -> dict[str, float]:
    """The run's figures: clearances, limit checks, tracking and return to task."""
    t = np.array(log.t)
    err = np.array(log.hand_error_m)
    q = np.array(log.q)
    qdot = np.array(log.qdot)
    lo, up = np.array(log.lower), np.array(log.upper)
    qvel = np.array(log.qvel)
    after = t >= scenario.leave_s
    out = {
        "head_clearance_min_m": float(np.min(log.head_clearance_m)),
        "head_clearance_skin_points_min_m": float(np.min(log.head_clearance_skin_m)),
        "hand_to_partner_hand_min_m": float(np.min(log.dist_m["hand/left_hand"])),
        "hand_error_max_m": float(err.max()),
        "hand_error_after_leave_m": float(err[after].mean()) if after.any() else float("nan"),
        "position_limit_excess_rad": float(max(np.max(q_lower - q), np.max(q - q_upper), 0.0)),
        "commanded_bound_excess_rad_s": float(max(np.max(lo - qdot), np.max(qdot - up), 0.0)),
        "commanded_speed_max_rad_s": float(np.abs(qdot).max()),
        "measured_speed_max_rad_s": float(np.abs(qvel).max()),
        "measured_speed_over_bound_steps": int(np.sum(np.abs(qvel).max(axis=1) > max_speed * 1.1)),
        "safe_stop_steps": int(sum(s == "safe_stop" for s in log.status)),
        "bands_relaxed_steps": int(sum(s == "bands_relaxed" for s in log.status)),
        "tactile_steps": int(sum(1 for k in log.tactile_points if k)),
        "activation_max_hand": float(np.max(log.activation["hand"])),
        "activation_max_forearm": float(np.max(log.activation["forearm"])),
    }
    if scenario.target == "circle":
        before = (t >= 2.0) & (t < 8.0)
        out["circle_rms_before_interference_m"] = float(np.sqrt(np.mean(err[before] ** 2)))
    return out


def plot_episode(log: EpisodeLog, path: Path, title: str) -> None:
    """Fig. 3.8 layout: distance/activation (hand, forearm), two joint velocities, EE error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(log.t)
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    for ax, part in zip(axes[:2], ("hand", "forearm"), strict=True):
        ax.plot(t, log.dist_m[f"{part}/left_hand"], color="tab:blue", label="partner left hand")
        ax.plot(t, log.dist_m[f"{part}/head"], color="tab:orange", label="partner head")
        ax.set_ylabel(f"{part}: distance [m]")
        ax.set_ylim(bottom=0.0)
        ax2 = ax.twinx()
        ax2.fill_between(t, 0, log.activation[part], color="tab:green", alpha=0.3)
        ax2.axhline(0.2, color="tab:green", linestyle=":", label="a = 0.2")
        ax2.set_ylim(0, 1)
        ax2.set_ylabel("PPS activation")
        ax.legend(loc="upper right", fontsize=7)
    qdot, lo, up = np.array(log.qdot), np.array(log.lower), np.array(log.upper)
    for ax, joint in zip(axes[2:4], PLOT_JOINTS, strict=True):
        j = log.joint_names.index(joint)
        ax.fill_between(t, np.rad2deg(lo[:, j]), np.rad2deg(up[:, j]), color="tab:blue", alpha=0.2)
        ax.plot(t, np.rad2deg(lo[:, j]), color="tab:blue", alpha=0.5, linewidth=0.6)
        ax.plot(t, np.rad2deg(up[:, j]), color="tab:blue", alpha=0.5, linewidth=0.6)
        ax.plot(t, np.rad2deg(qdot[:, j]), color="tab:blue")
        ax.set_ylabel(f"{joint} [deg/s]")
    axes[4].plot(t, 100 * np.array(log.hand_error_m), color="k")
    axes[4].set_ylabel("EE error [cm]")
    axes[4].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_experiment(name: str, out_dir: str | Path, seed: int = 0, runs: int = 1,
                   with_torso: bool = False, avoidance: bool = True,
                   avoidance_speed: float | None = None,
                   controller: Mapping[str, Any] | None = None,
                   fingertips: bool = True, perception: str | None = None,
                   fresh_partner: bool = True, hand_back: bool = True,
                   chest: bool = False) -> dict[str, Any]:
    """Run an experiment ``runs`` times (seeds ``seed .. seed + runs - 1``); write results.

    With ``fresh_partner`` each run meets the partner its seed draws
    (:meth:`~pps_bt.sim.partner_draw.PartnerDraw.sample`: height, proportions, seat
    offset) in a world of its own; otherwise every run uses the one world of ``seed``.

    ``avoidance``, ``avoidance_speed``, ``controller``, ``fingertips``, ``hand_back``,
    ``chest`` and ``perception`` as for :func:`run_episode` (baselines and sensitivity);
    the file names get ``-no-avoidance`` / ``-vc{deg/s}`` / ``-published`` / ``-58taxels``
    / ``-no-hand-back`` / ``-chest`` / ``-perception-{mode}`` suffixes then.

    Writes ``{name}.json`` (per-run figures and their aggregate) and ``{name}.png`` (the
    first run in the layout of Fig. 3.8) into ``out_dir``.

    Returns:
        The JSON summary.
    """
    if name not in SCENARIOS:
        raise ControllerConfigError(f"unknown experiment {name!r}; known: {sorted(SCENARIOS)}")
    if runs < 1:
        raise ControllerConfigError(f"runs must be >= 1, got {runs}")
    from pps_bt.sim import World, WorldConfig

    scenario = SCENARIOS[name]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(seed=seed, eyes=perception is not None, props=()))
    per_run = []
    bodies: list[str] = []
    ctrl_limits = None
    stem = name + ("" if avoidance else "-no-avoidance") + (
        "" if avoidance_speed is None else f"-vc{np.rad2deg(avoidance_speed):.0f}") + (
        "-published" if (controller or {}).get("avoidance_rule") == "published" else "") + (
        "" if fingertips else "-58taxels") + ("" if hand_back else "-no-hand-back") + (
        "-chest" if chest else "") + (
        "" if perception is None else f"-perception-{perception}")
    for k in range(runs):
        if fresh_partner:
            from pps_bt.sim.partner_draw import PartnerDraw

            world.close()
            world = World(PartnerDraw.sample(seed + k).world_config(
                seed=seed, eyes=perception is not None, props=()))
        log = run_episode(scenario, seed + k, world, with_torso, avoidance, avoidance_speed,
                          controller, fingertips, hand_back=hand_back, chest=chest,
                          perception=perception)
        if ctrl_limits is None:
            from pps_bt.control.controller import ControllerConfig, ReactiveController

            c = ReactiveController(ControllerConfig(with_torso=with_torso))
            ctrl_limits = (np.asarray(c.q_lower), np.asarray(c.q_upper),
                           float(c.config.max_joint_speed))
        figures = summarise(scenario, log, *ctrl_limits)
        figures["partner_height_m"] = world.human.height
        bodies.append(log.head_closest_body[int(np.argmin(log.head_clearance_m))]
                      .removeprefix("icub/"))
        figures["seed"] = seed + k
        per_run.append(figures)
        if k == 0:
            plot_episode(log, out / f"{stem}.png", f"{stem} ({scenario.section}), seed {seed}")
    keys = [k for k in per_run[0] if k != "seed"]
    aggregate: dict[str, Any] = {}
    for key in keys:
        vals = np.array([r[key] for r in per_run], dtype=float)
        aggregate[f"{key}_min"] = float(np.nanmin(vals))
        aggregate[f"{key}_max"] = float(np.nanmax(vals))
        aggregate[f"{key}_mean"] = float(np.nanmean(vals))
    aggregate["returned_to_task_pct"] = 100.0 * float(np.mean(
        [r["hand_error_after_leave_m"] < 0.01 for r in per_run]))
    aggregate["head_clearance_below_15cm_runs"] = int(sum(
        r["head_clearance_min_m"] < 0.15 for r in per_run))
    below = [b for r, b in zip(per_run, bodies, strict=True) if r["head_clearance_min_m"] < 0.15]
    aggregate["closest_body_below_15cm"] = {b: below.count(b) for b in sorted(set(below))}
    for r, b in zip(per_run, bodies, strict=True):
        r["head_closest_body"] = b  # type: ignore[assignment]
    summary = {"experiment": name, "section": scenario.section, "runs": runs, "seed": seed,
               "with_torso": with_torso, "avoidance": avoidance,
               "avoidance_speed_rad_s": avoidance_speed, "controller": dict(controller or {}),
               "fingertips": fingertips, "hand_back": hand_back,
               "chest": chest,
               "perception": perception,
               "fresh_partner": fresh_partner,
               "scenario": asdict(scenario),
               "aggregate": aggregate, "per_run": per_run}
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2))
    return summary


def run_head_speed_sweep(out_dir: str | Path, seed: int = 0, runs: int = 20,
                         speeds_m_s: tuple[float, ...] = HEAD_SPEEDS_M_S,
                         runs_at: dict[float, int] | None = None,
                         with_torso: bool = False) -> dict[str, Any]:
    """``modulated-target`` (§3.3.3) at several head approach speeds, avoidance vs none.

    For each speed, seeds ``seed .. seed + n - 1`` run twice on the same partner motions:
    with avoidance and with the controller ignoring PPS and touch (the baseline). The head
    leans in at the given speed to the same goal (its surface 14 cm from the hand point),
    holds 2 s and leans back; the closest approach is :func:`min_geom_distance` from the
    arm and torso to the head sphere.

    Args:
        out_dir: where ``head-speed-sweep.json`` and ``head-speed-sweep.png`` go.
        seed: first seed.
        runs: seeded runs per speed (per mode).
        speeds_m_s: head speeds [m/s].
        runs_at: per-speed run counts overriding ``runs`` (e.g. ``{0.05: 50}``).
        with_torso: control 10 DoF.

    Returns:
        The JSON summary (``per_speed``: one entry per speed with both modes' figures).
    """
    if runs < 1:
        raise ControllerConfigError(f"runs must be >= 1, got {runs}")
    if not speeds_m_s or any(not (np.isfinite(v) and v > 0) for v in speeds_m_s):
        raise ControllerConfigError(f"speeds_m_s must be positive speeds [m/s], got {speeds_m_s}")
    from pps_bt.sim import World, WorldConfig

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(seed=seed, eyes=False, props=()))
    base = SCENARIOS["modulated-target"]
    per_speed = []
    for v in speeds_m_s:
        n = (runs_at or {}).get(v, runs)
        entry: dict[str, Any] = {"head_speed_m_s": v, "runs": n}
        for mode, avoid in (("avoidance", True), ("no_avoidance", False)):
            mins, skin, closest = [], [], []
            for k in range(n):
                world.reset(seed + k)
                head0 = world.human.parts()["head"][0]
                scen = base.with_head_speed(v, _lean_distance_m(world, head0))
                log = run_episode(scen, seed + k, world, with_torso, avoid)
                mins.append(float(np.min(log.head_clearance_m)))
                closest.append(log.head_closest_body[int(np.argmin(log.head_clearance_m))])
                skin.append(float(np.min(log.head_clearance_skin_m)))
            a = np.array(mins)
            entry[mode] = {
                "head_clearance_min_m": float(a.min()),
                "head_clearance_mean_m": float(a.mean()),
                "head_clearance_max_m": float(a.max()),
                "runs_below_15cm": int(np.sum(a < 0.15)),
                "head_clearance_skin_points_min_m": float(np.min(skin)),
                "per_run_min_m": mins,
                "closest_body_at_min": {b: closest.count(b) for b in sorted(set(closest))},
            }
        entry["avoidance_gain_mean_m"] = (entry["avoidance"]["head_clearance_mean_m"]
                                          - entry["no_avoidance"]["head_clearance_mean_m"])
        per_speed.append(entry)
    summary = {"experiment": "head-speed-sweep", "section": "§3.3.3", "seed": seed,
               "with_torso": with_torso, "goal_m": 0.15,
               "head_goal": "head surface 14 cm from the hand point (palm side)",
               "distance": "closest distance, robot arm+torso collision geometry to head "
                           "sphere surface (mujoco.mj_geomDistance)",
               "per_speed": per_speed}
    (out / "head-speed-sweep.json").write_text(json.dumps(summary, indent=2))
    _plot_sweep(per_speed, out / "head-speed-sweep.png")
    return summary


@dataclass(frozen=True)
class RuleVariant:
    """One avoidance setting of :func:`run_rule_sweep`.

    Attributes:
        name: label in the JSON and the plot.
        avoidance: the controller sees the PPS and tactile points.
        rule: ``"published"`` or ``"normalised"`` (:mod:`pps_bt.control.pps_limit`).
        retreat_speed_m_s: :math:`V_C` of the normalised rule [m/s].
        fingertips: the PPS has the fingertip receptive fields (68 taxels, else 58).
        hand_back: the PPS has the back-of-hand receptive fields as well (+36 taxels).
    """

    name: str
    avoidance: bool
    rule: AvoidanceRule = "normalised"
    retreat_speed_m_s: float = 3.0
    fingertips: bool = True
    hand_back: bool = False


RULE_VARIANTS: tuple[RuleVariant, ...] = (
    RuleVariant("no avoidance", False),
    RuleVariant("published, 58 taxels (thesis)", True, "published", fingertips=False),
    RuleVariant("published, 68 taxels", True, "published"),
    RuleVariant("normalised 3 m/s, 58 taxels", True, fingertips=False),
    RuleVariant("normalised 1 m/s, 68 taxels", True, retreat_speed_m_s=1.0),
    RuleVariant("normalised 2 m/s, 68 taxels", True, retreat_speed_m_s=2.0),
    RuleVariant("normalised 3 m/s, 68 taxels", True),
    RuleVariant("normalised 4 m/s, 68 taxels", True, retreat_speed_m_s=4.0),
)
"""The ablation of ``rule-sweep``: what each of the two changes to the thesis' setting
(the lever-normalised rule, the fingertip fields) is worth on its own. The back-of-hand
fields, which the other experiments add by default, are left out: ``modulated-target``'s
head comes from the palm side, where they give the same figures (``pursuit`` measures
them)."""


def run_rule_sweep(out_dir: str | Path, seed: int = 0, runs: int = 12,
                   variants: tuple[RuleVariant, ...] = RULE_VARIANTS,
                   with_torso: bool = False) -> dict[str, Any]:
    """``modulated-target`` (§3.3.3, head at 0.2 m/s) under each avoidance setting.

    Every variant runs the same seeds ``seed .. seed + runs - 1`` (same partner motions).

    Returns:
        The JSON summary (also written to ``rule-sweep.json``; ``rule-sweep.png`` plots
        each variant's per-run closest approach).
    """
    if runs < 1:
        raise ControllerConfigError(f"runs must be >= 1, got {runs}")
    if not variants:
        raise ControllerConfigError("rule-sweep needs at least one variant")
    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.sim import World, WorldConfig

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(seed=seed, eyes=False, props=()))
    scenario = SCENARIOS["modulated-target"]
    c = ReactiveController(ControllerConfig(with_torso=with_torso))
    limits = (np.asarray(c.q_lower), np.asarray(c.q_upper), float(c.config.max_joint_speed))
    entries = []
    for var in variants:
        overrides = {"avoidance_rule": var.rule, "retreat_speed": var.retreat_speed_m_s}
        figures: list[dict[str, float]] = []
        closest: list[str] = []
        for k in range(runs):
            log = run_episode(scenario, seed + k, world, with_torso, var.avoidance,
                              controller=overrides, fingertips=var.fingertips,
                              hand_back=var.hand_back)
            figures.append(summarise(scenario, log, *limits))
            closest.append(log.head_closest_body[int(np.argmin(log.head_clearance_m))])
        mins = np.array([f["head_clearance_min_m"] for f in figures])
        entries.append({
            **asdict(var),
            "head_clearance_min_m": float(mins.min()),
            "head_clearance_mean_m": float(mins.mean()),
            "runs_below_15cm": int(np.sum(mins < 0.15)),
            "hand_error_max_m": float(max(f["hand_error_max_m"] for f in figures)),
            "returned_to_task_pct": 100.0 * float(np.mean(
                [f["hand_error_after_leave_m"] < 0.01 for f in figures])),
            "commanded_bound_excess_rad_s": float(max(
                f["commanded_bound_excess_rad_s"] for f in figures)),
            "position_limit_excess_rad": float(max(
                f["position_limit_excess_rad"] for f in figures)),
            "safe_stop_steps_max": int(max(f["safe_stop_steps"] for f in figures)),
            "measured_speed_max_rad_s": float(max(
                f["measured_speed_max_rad_s"] for f in figures)),
            "per_run_min_m": mins.tolist(),
            "closest_body_at_min": {b: closest.count(b) for b in sorted(set(closest))},
        })
    summary = {"experiment": "rule-sweep", "section": "§3.3.3", "seed": seed, "runs": runs,
               "with_torso": with_torso, "head_speed_m_s": scenario.head_speed_m_s,
               "goal_m": 0.15, "variants": entries}
    (out / "rule-sweep.json").write_text(json.dumps(summary, indent=2))
    _plot_rule_sweep(entries, out / "rule-sweep.png")
    return summary


def _plot_rule_sweep(entries: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 0.5 * len(entries) + 1.5))
    for i, e in enumerate(entries):
        runs = 100 * np.array(e["per_run_min_m"])
        ax.scatter(runs, np.full(runs.size, i), s=10, alpha=0.5, color="tab:blue")
        ax.plot([100 * e["head_clearance_mean_m"]], [i], "k|", markersize=14)
    ax.axvline(15.0, color="tab:red", linestyle=":", label="goal: 15 cm")
    ax.set_yticks(range(len(entries)), [e["name"] for e in entries], fontsize=8)
    ax.set_xlabel("closest approach of arm/torso to the head, per run [cm] (| mean)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _lean_distance_m(world: Any, head0: np.ndarray) -> float:
    """Start-to-goal distance of the head centre for the arm's current posture [m]."""
    from pps_bt.control.controller import ControllerConfig, ReactiveController

    ctrl = ReactiveController(ControllerConfig())
    names = world.joint_names
    ctrl.reset(world.joint_positions(names))
    R = ctrl.hand_pose()[:3, :3]
    return float(np.linalg.norm(_head_goal(ctrl.hand_position(), R[:, 2]) - head0))


def _plot_sweep(per_speed: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, (mode, colour) in enumerate((("avoidance", "tab:blue"), ("no_avoidance", "tab:gray"))):
        for e in per_speed:
            x = np.full(len(e[mode]["per_run_min_m"]), e["head_speed_m_s"]) * (1 + 0.04 * (k - 0.5))
            ax.scatter(x, 100 * np.array(e[mode]["per_run_min_m"]), s=8, color=colour, alpha=0.5)
        v = [e["head_speed_m_s"] for e in per_speed]
        ax.plot(v, [100 * e[mode]["head_clearance_mean_m"] for e in per_speed], "-o",
                color=colour, label=f"{mode.replace('_', ' ')}: mean (dots: runs' minima)")
    ax.axhline(15.0, color="tab:red", linestyle=":", label="goal 15 cm")
    ax.set_xscale("log")
    ax.set_xlabel("head approach speed [m/s]")
    ax.set_ylabel("closest approach to the head [cm]")
    ax.set_title("modulated-target (§3.3.3): head speed sweep")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


THESIS_TRACKING_M: dict[str, float] = {"hand": 0.0132, "elbow": 0.0174}
"""§5.3.4: mean tracking error of end-effector and elbow over 20 trials [m]."""


@dataclass
class TrackingLog:
    """Time series of one planner-tracking run (positions (T, 3) [m], root frame)."""

    t: list[float] = field(default_factory=list)
    ref: dict[str, list[np.ndarray]] = field(default_factory=dict)
    actual: dict[str, list[np.ndarray]] = field(default_factory=dict)
    status: list[str] = field(default_factory=list)


def _settle(world: Any, q: dict[str, float], seconds: float = 1.5) -> None:
    """Drive the servos to ``q`` [rad] and let the arm come to rest."""
    world.set_joint_references(q)
    for _ in range(int(round(seconds / world.control_dt))):
        world.step()


def run_planner_tracking(out_dir: str | Path, seed: int = 0, runs: int = 1,
                         band_radius_m: float = 0.02, peak_speed_m_s: float = 0.15,
                         settle_s: float = 1.0,
                         lookahead_s: float | None = None,
                         track_cost: float = 0.5) -> dict[str, Any]:
    """§5.3.4: the controller tracks the multiple-Cartesian-point planner's trajectories.

    For each seed ``seed .. seed + runs - 1``: the sim's right arm (with torso) is driven
    to the planner's home posture, a seeded :func:`~pps_bt.planning.tabletop_scene` is
    planned from the measured joints with :class:`~pps_bt.planning.MultiPointPlanner`,
    :func:`~pps_bt.planning.trajectory_from_plan` times it, and the 10-DoF
    :class:`~pps_bt.control.controller.ReactiveController` tracks the hand reference while
    the forearm midpoint and the elbow are held within ``band_radius_m`` of theirs
    (Eq. 5.2, :class:`~pps_bt.control.targets.PlannerPathTarget`) and pulled towards them
    with ``track_cost`` (the plan's points belong to one rigid arm). The scene's boxes exist
    only for the planner (the sim has no such obstacles): the run measures tracking, not
    collisions. Errors are distances of the simulated control points (hand = origin of
    ``r_hand_dh``; elbow and midpoint from the sim's link poses with the controller
    model's site offsets) from their references, from the trajectory's start to
    ``settle_s`` after its end.

    Args:
        out_dir: where ``planner-tracking.json`` and ``planner-tracking.png`` go.
        seed: first scene seed.
        runs: scenes.
        band_radius_m: tolerance ``e_U`` of midpoint and elbow [m].
        peak_speed_m_s: the supervisor's speed limit per control point [m/s].
        settle_s: time tracked after the trajectory's end [s].
        lookahead_s: the references handed to the controller at time t are those of
            ``t + lookahead_s`` [s]; None: one control period (Eq. 5.2 bounds the
            one-step prediction, i.e. the point at t + T_S).
        track_cost: weight [1/m] with which the objective also pulls the elbow and the
            midpoint towards their references, beside the hand's 1
            (``PlannerPathTarget.track_cost``); 0: the bands alone (the thesis' Eq. 5.2),
            which only stop a point from drifting farther out.

    Returns:
        The JSON summary: per run and aggregated RMS / mean / max errors [m], with the
        thesis' figures beside them.
    """
    if runs < 1:
        raise ControllerConfigError(f"runs must be >= 1, got {runs}")
    if not (np.isfinite(band_radius_m) and band_radius_m > 0):
        raise ControllerConfigError(f"band_radius_m={band_radius_m} must be > 0 [m]")
    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.control.targets import PlannerPathTarget
    from pps_bt.planning import MultiPointPlanner, tabletop_scene, trajectory_from_plan
    from pps_bt.sim import World, WorldConfig

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(seed=seed, eyes=False, props=()))
    if lookahead_s is None:
        lookahead_s = world.control_dt
    planner = MultiPointPlanner(seed=seed)
    arm = planner.arm
    home = dict(zip(arm.joint_names, arm.home().tolist(), strict=True))
    ctrl = ReactiveController(ControllerConfig(side="right", with_torso=True))
    model = ctrl.model
    sites = {p: [(int(model.site_bodyid[s]), np.array(model.site_pos[s]))
                 for s in point_sites_of(model, p)] for p in ("hand", "mp", "elbow")}
    body_names = {b: model.body(b).name for p in sites.values() for b, _ in p}
    per_run: list[dict[str, Any]] = []
    first: tuple[TrackingLog, Any] | None = None
    for k in range(runs):
        world.reset(seed + k)
        _settle(world, home)
        names = world.joint_names
        q_all = world.joint_positions(names)
        scene = tabletop_scene(seed + k)
        plan = planner.plan(scene, np.array([q_all[n] for n in arm.joint_names]))
        if not plan.success:
            per_run.append({"seed": seed + k, "planned": False, "status": plan.status.value,
                            "message": plan.message})
            continue
        t0 = world.time + world.control_dt
        traj = trajectory_from_plan(plan, peak_speed_m_s=peak_speed_m_s, start_s=t0)
        target = PlannerPathTarget(traj, {"elbow": band_radius_m, "mp": band_radius_m},
                                   track_cost={"elbow": track_cost, "mp": track_cost})
        ctrl.reset(q_all)
        # the plan's elbow start (FIND-ELBOW, geometric) vs the arm's own elbow centre
        elbow_start_offset = float(np.linalg.norm(plan.elbow_m[0] - ctrl.point_position("elbow")))
        log = TrackingLog(ref={p: [] for p in sites}, actual={p: [] for p in sites})
        while world.time < traj.end_s + settle_s:
            t = world.time
            q = world.joint_positions(names)
            # Eq. 5.2 compares the one-step prediction x + T_S J q̇ (the point at t + T_S)
            # with the reference: sample it there
            sample = target.sample(t + lookahead_s)
            cmd = ctrl.step(q, sample, [])
            world.set_joint_references(cmd.joint_references())
            world.step()
            poses = world.link_poses()
            t_ref = world.time
            ref = traj.sample(t_ref)
            for p, sl in sites.items():
                pts = [poses[body_names[b]][:3, :3] @ off + poses[body_names[b]][:3, 3]
                       for b, off in sl]
                log.actual[p].append(np.mean(pts, axis=0))
                log.ref[p].append(np.asarray(ref[p]))
            log.t.append(t_ref)
            log.status.append(cmd.status.value)
        figures: dict[str, Any] = {"seed": seed + k, "planned": True,
                                   "via_points": int(len(plan.hand_m)),
                                   "duration_s": traj.duration_s,
                                   "hand_path_m": plan.cost_hand_m,
                                   "elbow_path_m": plan.cost_elbow_m,
                                   "non_ok_steps": int(sum(s != "ok" for s in log.status)),
                                   "elbow_start_offset_m": elbow_start_offset}
        for p in sites:
            e = np.linalg.norm(np.array(log.actual[p]) - np.array(log.ref[p]), axis=1)
            figures[f"{p}_error_rms_m"] = float(np.sqrt(np.mean(e ** 2)))
            figures[f"{p}_error_mean_m"] = float(e.mean())
            figures[f"{p}_error_max_m"] = float(e.max())
            figures[f"{p}_error_final_m"] = float(e[-1])
        per_run.append(figures)
        if first is None:
            first = (log, scene)
    ok = [r for r in per_run if r["planned"]]
    aggregate: dict[str, Any] = {"planned": len(ok), "runs": runs}
    for key in (ok[0] if ok else {}):
        if key.endswith("_m") or key.endswith("_s") or key == "non_ok_steps":
            vals = np.array([r[key] for r in ok], dtype=float)
            aggregate[f"{key}_mean"] = float(vals.mean())
            aggregate[f"{key}_std"] = float(vals.std())
            aggregate[f"{key}_max"] = float(vals.max())
    summary = {"experiment": "planner-tracking", "section": "§5.3.4", "seed": seed,
               "runs": runs, "band_radius_m": band_radius_m, "peak_speed_m_s": peak_speed_m_s,
               "track_cost": track_cost,
               "thesis_mean_error_m": THESIS_TRACKING_M,
               "obstacles_in_sim": False, "aggregate": aggregate, "per_run": per_run}
    (out / "planner-tracking.json").write_text(json.dumps(summary, indent=2))
    if first is not None:
        _plot_tracking(*first, out / "planner-tracking.png", seed)
    return summary


def point_sites_of(model: Any, point: str) -> tuple[int, ...]:
    """The controller model's site ids of a right-arm control point."""
    from pps_bt.control.control_model import point_sites

    return point_sites(model, "right", point)


def _plot_tracking(log: TrackingLog, scene: Any, path: Path, seed: int) -> None:
    """Fig. 5.11-like: reference (red) vs actual (blue) paths of hand and elbow, and errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, axes = plt.subplots(3, 2, figsize=(9, 10))
    for row, p in enumerate(("hand", "elbow")):
        ref, act = np.array(log.ref[p]), np.array(log.actual[p])
        for col, (i, j, lab) in enumerate(((0, 1, "top view: x, y"), (0, 2, "side view: x, z"))):
            ax = axes[row, col]
            for b in scene.obstacles:
                lo = np.asarray(b.centre_m) - np.asarray(b.size_m) / 2
                ax.add_patch(Rectangle((lo[i], lo[j]), b.size_m[i], b.size_m[j],
                                       color="0.8", zorder=0))
            g = scene.goal
            lo = np.asarray(g.centre_m) - np.asarray(g.size_m) / 2
            ax.add_patch(Rectangle((lo[i], lo[j]), g.size_m[i], g.size_m[j], fill=False,
                                   edgecolor="tab:green", zorder=0))
            ax.plot(ref[:, i], ref[:, j], color="tab:red", label="reference")
            ax.plot(act[:, i], act[:, j], color="tab:blue", label="actual (sim)")
            ax.set_title(f"{p}, {lab} [m]", fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")
            ax.legend(fontsize=7)
    t = np.array(log.t)
    for col, p in enumerate(("hand", "elbow")):
        e = np.linalg.norm(np.array(log.actual[p]) - np.array(log.ref[p]), axis=1)
        axes[2, col].plot(t - t[0], 100 * e, color="k")
        axes[2, col].set_xlabel("time [s]")
        axes[2, col].set_ylabel(f"{p} tracking error [cm]")
    fig.suptitle(f"planner-tracking (§5.3.4), scene seed {seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
