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

The partner's motions are jittered by the seed (targets ±2 cm, speeds ±10 %, start times
±0.2 s). Distances to the partner are measured from the arm's surface (the 29 skin taxels
of the arm and its link origins) to the surface of the partner's part sphere.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pps_bt.control.errors import ControllerConfigError

__all__ = ["Scenario", "SCENARIOS", "EpisodeLog", "run_episode", "run_experiment"]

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
    """

    name: str
    section: str
    duration_s: float
    hand_valence: float
    head_valence: float
    target: Literal["static", "circle"] = "static"
    probe: bool = False
    leave_s: float = 17.0


SCENARIOS: dict[str, Scenario] = {
    "static-target": Scenario("static-target", "§3.3.2", 22.0, 0.0, 0.0),
    "modulated-target": Scenario("modulated-target", "§3.3.3", 22.0, -0.5, 1.0),
    "circle": Scenario("circle", "§3.3.4", 26.0, -0.5, 1.0, target="circle", leave_s=22.0),
    "tactile-push": Scenario("tactile-push", "Fig. 4.2", 8.0, 0.0, 0.0, probe=True, leave_s=6.0),
}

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
        head_clearance_m: arm surface to head surface [m].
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
    tactile_points: list[int] = field(default_factory=list)


def _partner_script(scenario: Scenario, p_hand: np.ndarray, n_palm: np.ndarray,
                    rng: np.random.Generator) -> list[Any]:
    """The partner's motions: left hand toward the robot's hand, then the head leans in.

    Both come from where the robot's skin can see them: the hand from in front and
    inside, the head from the palm side (along the palm normal, tilted up), because the
    receptive fields cover the palm and the forearm's circumference, not the fingertips.
    The head's goal puts its surface 14 cm from the hand point: the arm must retreat to
    keep 15 cm.
    """
    from pps_bt.sim import motion

    t0 = 8.0 if scenario.target == "circle" else 2.0
    hand_goal = p_hand + 0.08 * IN_FRONT_INSIDE
    up = n_palm + np.array([0.0, 0.0, 0.3])
    head_goal = p_hand + 0.24 * up / np.linalg.norm(up)
    plan = [
        motion.move_hand("left", hand_goal, speed=0.25, start=t0),
        motion.rest_hand("left", speed=0.3, start=t0 + 5.0),
        motion.lean_head(head_goal, speed=0.2, start=t0 + 7.0),
        motion.upright(speed=0.3, start=t0 + 11.5),
    ]
    return motion.jitter(plan, rng)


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


def run_episode(scenario: Scenario, seed: int, world: Any, with_torso: bool = False,
                avoidance: bool = True, avoidance_speed: float | None = None) -> EpisodeLog:
    """One run of ``scenario`` on ``world`` (a ``pps_bt.sim.World``, reset here).

    Args:
        scenario: which experiment.
        seed: seeds the partner's motion jitter.
        world: the simulated world (built once, reused across runs).
        with_torso: control 10 DoF instead of 7.
        avoidance: pass the PPS and tactile points to the controller; False gives the
            no-avoidance baseline (same partner motions, points only logged).
        avoidance_speed: :math:`V_C` [rad/s]; None: the published 50 deg/s.

    Returns:
        The run's time series.
    """
    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.control.targets import CircleTrajectory, StaticTarget
    from pps_bt.pps import PeripersonalSpace, Stimulus
    from pps_bt.robot import taxels

    rng = np.random.default_rng(seed)
    world.reset(seed)
    names = world.servoed_joints
    config = ControllerConfig(with_torso=with_torso)
    if avoidance_speed is not None:
        config = dataclasses.replace(config, avoidance_speed=avoidance_speed)
    ctrl = ReactiveController(config)
    q = dict(zip(names, world.qpos(names).tolist(), strict=True))
    ctrl.reset(q)
    p_hand = ctrl.hand_position()
    R_hand = ctrl.configuration.data.site_xmat[ctrl._hand_sites[0]].reshape(3, 3).copy()
    target = (CircleTrajectory(p_hand, 0.05, 8.0, R_root_hand=R_hand)
              if scenario.target == "circle" else StaticTarget(p_hand, R_hand))
    probe = None
    if scenario.probe:
        probe = _probe_path(scenario, world)
    else:
        world.human.play(_partner_script(scenario, p_hand, R_hand[:, 2], rng))
    pps = PeripersonalSpace()
    arm_taxels = taxels("right", "hand") + taxels("right", "forearm")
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
    for _ in range(steps):
        t = world.time
        if probe is not None:
            world.set_probe(probe(t))
        q = dict(zip(names, world.qpos(names).tolist(), strict=True))
        poses = world.link_poses()
        parts = world.human.parts()
        stimuli = [Stimulus(n, p, r, valence[n], n in contactable) for n, (p, r) in parts.items()
                   if n in valence]
        state = pps.evaluate(poses, stimuli)
        points = [p for p in state.points if p.side == "right"]
        touch = [p for p in pps.tactile_points(poses, world.taxel_pressures()) if p.side == "right"]
        sample = target.sample(t)
        cmd = ctrl.step(q, sample, points + touch if avoidance else [])
        world.set_position_targets(cmd.position_targets())
        # logging (Fig. 3.8 quantities) on the state the controller saw
        skin = np.array([poses[tx.link][:3, :3] @ tx.p_link + poses[tx.link][:3, 3]
                         for tx in arm_taxels])
        hand_pts, fore_pts = skin[:5], skin[5:]
        arm_pts = np.vstack([skin, [poses[n][:3, 3] for n in arm_links]])
        parts_pts: tuple[tuple[Literal["hand", "forearm"], np.ndarray], ...] = (
            ("hand", hand_pts), ("forearm", fore_pts))
        for robot, pts in parts_pts:
            for partner in ("left_hand", "head"):
                c, r = parts[partner]
                log.dist_m[f"{robot}/{partner}"].append(_surface_distance(pts, c, r))
            log.activation[robot].append(state.activation_of("right", robot))
        log.head_clearance_m.append(_surface_distance(arm_pts, *parts["head"]))
        log.t.append(t)
        # the real hand (sim), not the controller's model at its reference
        p_sim = poses["r_hand_dh"][:3, 3]
        log.hand_error_m.append(float(np.linalg.norm(p_sim - sample.p_root_hand)))
        log.qdot.append(cmd.qdot)
        log.lower.append(cmd.lower)
        log.upper.append(cmd.upper)
        log.q.append(world.qpos(ctrl.joint_names))
        log.qvel.append(world.qvel(ctrl.joint_names))
        log.status.append(cmd.status)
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
                   avoidance_speed: float | None = None) -> dict[str, Any]:
    """Run an experiment ``runs`` times (seeds ``seed .. seed + runs - 1``); write results.

    ``avoidance`` and ``avoidance_speed`` as for :func:`run_episode` (baselines and
    sensitivity); the file names get ``-no-avoidance`` / ``-vc{deg/s}`` suffixes then.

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
    world = World(WorldConfig(seed=seed, eyes=False, props=()))
    per_run = []
    ctrl_limits = None
    stem = name + ("" if avoidance else "-no-avoidance") + (
        "" if avoidance_speed is None else f"-vc{np.rad2deg(avoidance_speed):.0f}")
    for k in range(runs):
        log = run_episode(scenario, seed + k, world, with_torso, avoidance, avoidance_speed)
        if ctrl_limits is None:
            from pps_bt.control.controller import ControllerConfig, ReactiveController

            c = ReactiveController(ControllerConfig(with_torso=with_torso))
            ctrl_limits = (np.asarray(c.q_lower), np.asarray(c.q_upper),
                           float(c.config.max_joint_speed))
        figures = summarise(scenario, log, *ctrl_limits)
        figures["seed"] = seed + k
        per_run.append(figures)
        if k == 0:
            plot_episode(log, out / f"{stem}.png", f"{stem} ({scenario.section}), seed {seed}")
    keys = [k for k in per_run[0] if k != "seed"]
    aggregate = {}
    for key in keys:
        vals = np.array([r[key] for r in per_run], dtype=float)
        aggregate[f"{key}_min"] = float(np.nanmin(vals))
        aggregate[f"{key}_max"] = float(np.nanmax(vals))
        aggregate[f"{key}_mean"] = float(np.nanmean(vals))
    aggregate["returned_to_task_pct"] = 100.0 * float(np.mean(
        [r["hand_error_after_leave_m"] < 0.01 for r in per_run]))
    aggregate["head_clearance_below_15cm_runs"] = int(sum(
        r["head_clearance_min_m"] < 0.15 for r in per_run))
    summary = {"experiment": name, "section": scenario.section, "runs": runs, "seed": seed,
               "with_torso": with_torso, "avoidance": avoidance,
               "avoidance_speed_rad_s": avoidance_speed, "scenario": asdict(scenario),
               "aggregate": aggregate, "per_run": per_run}
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2))
    return summary
