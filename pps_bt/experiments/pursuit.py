"""``pursuit``: the safety experiment on a fresh partner per run whose head chases the arm.

Every run draws, from its seed alone (:meth:`PursuitCase.sample`):

* the partner (:class:`~pps_bt.sim.partner_draw.PartnerDraw`: height 1.55-1.95 m, trunk,
  arm and shoulder proportions, seat offset), built into a new world;
* the direction the head comes from: ``front`` (seated across the tables, leaning over
  them), ``side`` (seated by the robot's right arm, leaning sideways into it) or ``above``
  (seated close in front, the head coming down onto the arm);
* the head's speed, uniform in 0.05-0.3 m/s;
* 7 or 10 DoF (:class:`~pps_bt.control.controller.ControllerConfig` ``with_torso``);
* whether the partner's left hand pursues the arm as well (θ = −0.5, contactable).

The robot holds its hand where it is (``modulated-target``'s valences: hands −0.5, head +1;
the PPS sees the head where it is and where its velocity carries it in
:data:`ANTICIPATION_S`) while the head leans toward the robot's nearest point
(:class:`~pps_bt.sim.motion.Pursuit`, re-aimed every 20 ms period at the point MuJoCo finds
closest, arm and torso): from 35 cm surface distance on it keeps pursuing for 30 cm of
travel, never stepping closer than 1 cm (it "would touch"; it pursues again once the arm
moves away), unless its lean cannot bring it closer. The run ends 1 s after the pursuit ends
(or at a time cap).

Each run's report (:func:`run_pursuit_case`) says how close the head came and to which
robot body, whether MuJoCo saw a contact between head and robot, whether the joint
ranges allowed the arm to keep 15 cm and why not (the chest, which does not move in 7-DoF
mode, or a joint at its limit), where they allowed it and 15 cm was not kept a diagnosis
(the PPS hardly saw the head; the arm retreated at its joint speed limit and the head
outran it, :func:`speed_saturation`; or neither), and the joint limit checks.
:func:`run_pursuit` runs a batch through the campaign runner (:func:`pps_bt.campaigns.
run_trials`, trial kind ``pursuit``: one worker process by default, so one run at a time;
``workers=0`` in this process), appends one JSON line per run to ``pursuit.jsonl`` as it
finishes (a stopped batch resumes where it stopped) and writes the summary
``pursuit.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pps_bt.campaigns.stats import wilson_pct
from pps_bt.control.errors import ControllerConfigError
from pps_bt.errors import PPSBTError
from pps_bt.experiments.control import SCENARIOS, min_geom_distance, robot_geoms, run_episode
from pps_bt.sim.partner_draw import PartnerDraw

__all__ = ["ANTICIPATION_S", "DIRECTIONS", "PursuitCase", "PursuitRunError", "run_pursuit_case",
           "run_pursuit", "summarise_reports", "GOAL_M", "retreat_verdict", "speed_saturation"]

Direction = Literal["front", "side", "above"]

DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "front": (-0.95, 0.0, 0.0),
    "side": (-0.40, 0.80, -math.pi / 2),
    "above": (-0.66, 0.10, 0.0),
}
"""Nominal seat (x, y, yaw) of the partner per approach direction [m, m, rad], root frame."""

GOAL_M = 0.15
"""Closest approach of the head the arm must keep [m]."""
SPEED_RANGE_M_S = (0.05, 0.3)
"""Head speeds drawn per run [m/s]."""
AT_LIMIT_RAD = math.radians(2.0)
"""A joint this close to an end of its range counts as at its limit [rad]."""
STILL_BODIES = ("chest", "torso_1", "torso_2")
"""Robot bodies that move only when the torso is controlled (10 DoF)."""
START_S = 1.0
"""When the pursuit starts [s]."""
APPROACH_M = 0.30
"""The approach :func:`speed_saturation` looks at starts where the head comes this close [m]."""
ANTICIPATION_S = 0.5
"""How far ahead the PPS also sees the head [s] (:meth:`~pps_bt.pps.Stimulus.ahead`): at the
joint speed limit (25 deg/s) the arm cannot outrun a head closing at 0.25-0.3 m/s once it
is within reach of the receptive fields, so it starts giving way while the head is still
one lead time out."""
SATURATED_SHARE = 0.3
"""A retreat counts as speed-limited when a joint ran at its speed limit for this share of
the approach."""


class PursuitRunError(PPSBTError):
    """Runs of a batch crashed or ran past their time limit (the others finished and are in
    ``pursuit.jsonl``; running the batch again retries only the missing seeds)."""


def speed_saturation(clearance_m: np.ndarray, qdot: np.ndarray, k: int, max_speed: float,
                     names: tuple[str, ...]) -> tuple[float, list[str]]:
    """How much of the head's approach the arm spent at its joint speed limit.

    Args:
        clearance_m: (T,) head clearance per step [m].
        qdot: (T, n) commanded joint velocities [rad/s].
        k: the step of the closest approach.
        max_speed: the joint speed limit [rad/s].
        names: the n joint names.

    Returns:
        (share of the steps from the first within :data:`APPROACH_M` to ``k`` with some
        joint commanded within 2 % of the limit, the joints there for more than
        :data:`SATURATED_SHARE` of them).
    """
    near = np.flatnonzero(np.asarray(clearance_m[: k + 1]) < APPROACH_M)
    start = int(near[0]) if len(near) else 0
    at = np.abs(np.asarray(qdot)[start: k + 1]) >= 0.98 * max_speed
    if not len(at):
        return 0.0, []
    share = at.mean(axis=0)
    return float(at.any(axis=1).mean()), [names[j] for j in range(len(names))
                                          if share[j] > SATURATED_SHARE]


@dataclass(frozen=True)
class PursuitCase:
    """What one run draws (see the module docstring).

    Attributes:
        seed: the run's seed.
        partner: the partner's body and seat offset.
        direction: where the head comes from.
        speed_m_s: the head's speed [m/s].
        with_torso: control 10 DoF (the torso gives way) instead of 7.
        hand_pursues: the partner's left hand pursues the arm too.
    """

    seed: int
    partner: PartnerDraw
    direction: Direction
    speed_m_s: float
    with_torso: bool
    hand_pursues: bool

    @classmethod
    def sample(cls, seed: int) -> PursuitCase:
        """The case of run ``seed``: direction, DoF and hand cycle with the seed (so any 12
        consecutive seeds cover every combination), partner and speed are drawn."""
        rng = np.random.default_rng([seed, 0x5AFE])
        direction: Direction = ("front", "side", "above")[seed % 3]
        return cls(seed, PartnerDraw.sample(seed), direction,
                   float(rng.uniform(*SPEED_RANGE_M_S)), bool((seed // 3) % 2),
                   bool((seed // 6) % 2))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        d = asdict(self)
        d["partner"] = self.partner.as_dict()
        return d


def _nearest(model: Any, data: Any, geom: int, others: tuple[int, ...]
             ) -> tuple[float, int, np.ndarray]:
    """(gap [m], closest geom of ``others``, the closest point on it [m]) from ``geom``."""
    import mujoco

    gap, g = min_geom_distance(model, data, geom, others)
    fromto = np.zeros(6)
    if g >= 0:
        mujoco.mj_geomDistance(model, data, geom, g, gap + 0.01, fromto)
    return gap, g, fromto[3:].copy()


def retreat_verdict(closest_body: str, with_torso: bool, joints_at_limit: list[str]
                    ) -> tuple[bool, str]:
    """Whether the arm's joint ranges allowed it to keep its distance, and why not.

    Args:
        closest_body: robot body (without prefix) closest to the head at the closest approach.
        with_torso: whether the torso was controlled.
        joints_at_limit: controlled joints within :data:`AT_LIMIT_RAD` of their range then.

    Returns:
        (allowed, reason): reason is ``""`` when allowed.
    """
    if closest_body in STILL_BODIES and not with_torso:
        return False, f"{closest_body}: the chest and torso do not move in 7-DoF mode"
    if joints_at_limit:
        return False, "joint at its limit: " + ", ".join(joints_at_limit)
    return True, ""


def run_pursuit_case(case: PursuitCase, pps_threshold: float | None = None,
                     hand_back: bool = True, chest: bool | None = None,
                     anticipation_s: float = ANTICIPATION_S, left_arm: bool | None = None
                     ) -> dict[str, Any]:
    """One run of ``case`` in a new world with its partner; the run's report (JSON-ready).

    ``pps_threshold``, ``hand_back`` (the back-of-hand receptive fields), ``chest`` (the
    chest's, acting in the 10-DoF runs), ``anticipation_s`` (the PPS sees the head where it
    will be that many seconds ahead too) and ``left_arm`` (the left arm gives way too) as for
    :func:`~pps_bt.experiments.control.run_episode`. None picks per DoF: in 7 DoF no chest
    fields and the left arm holds its joints (nothing moves it); in 10 DoF, where the torso
    gives way and carries the left arm and the robot's head, the chest has its fields (the
    torso leans back from a head coming at the chest, which would otherwise meet the
    robot's own head) and the left arm gives way (else the torso carries its fingers into
    the head).
    """
    import mujoco

    from pps_bt.control.controller import ControllerConfig, ReactiveController
    from pps_bt.sim import World
    from pps_bt.sim.motion import Pursuit

    world = World(case.partner.world_config(DIRECTIONS[case.direction], seed=case.seed,
                                            eyes=False, props=()))
    model, data = world.model, world.data
    head_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "human_head")
    hand_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "human_left_hand")
    arm = robot_geoms(model, "right")
    robot_all = frozenset(g for g in range(model.ngeom)
                          if model.body(int(model.geom_bodyid[g])).name.startswith("icub/"))
    head = Pursuit(case.speed_m_s)
    hand = Pursuit(case.speed_m_s) if case.hand_pursues else None
    cap_s = START_S + 0.8 / case.speed_m_s + 2.0
    partner = frozenset(g for g in range(model.ngeom)
                        if (model.geom(g).name or "").startswith("human_"))
    state: dict[str, Any] = {"head_contact_steps": 0, "hand_contact_steps": 0,
                             "partner_contact_steps": 0,
                             "hand_gap_min_m": math.inf, "ended_at": None}
    reach = world.human.body.arm_reach * 0.98

    def contacts_with(geom: int) -> int:
        n = 0
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 == geom and g2 in robot_all) or (g2 == geom and g1 in robot_all):
                n += 1
        return n

    def touching_partner() -> bool:
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 in partner and g2 in robot_all) or (g2 in partner and g1 in robot_all):
                return True
        return False

    def step(t: float) -> bool:
        state["partner_contact_steps"] += int(touching_partner())
        state["head_contact_steps"] += int(contacts_with(head_geom) > 0)
        state["hand_contact_steps"] += int(contacts_with(hand_geom) > 0)
        parts = world.human.parts()
        hand_gap, _, hand_goal = _nearest(model, data, hand_geom, arm)
        state["hand_gap_min_m"] = min(state["hand_gap_min_m"], hand_gap)
        if t < START_S:
            return True
        if head.stopped is None:
            gap, _, goal = _nearest(model, data, head_geom, arm)
            world.human.steer("head", head.step(parts["head"][0], goal, gap, world.control_dt,
                                                parts["hip_center"][0]))
        if hand is not None and hand.stopped is None:
            new = hand.step(parts["left_hand"][0], hand_goal, hand_gap, world.control_dt)
            if np.linalg.norm(new - parts["left_shoulder"][0]) > reach:
                hand.stopped = "reach"
            else:
                world.human.steer("left_hand", new)
        done = head.stopped is not None and (hand is None or hand.stopped is not None)
        if done and state["ended_at"] is None:
            state["ended_at"] = t
        return t < cap_s and (state["ended_at"] is None or t < state["ended_at"] + 1.0)

    chest = case.with_torso if chest is None else chest
    left_arm = case.with_torso if left_arm is None else left_arm
    base = SCENARIOS["modulated-target"]
    from dataclasses import replace

    scenario = replace(base, name="pursuit", scripted=False, duration_s=cap_s + 1.5,
                       leave_s=cap_s + 1.5)
    log = run_episode(scenario, case.seed, world, case.with_torso, pps_threshold=pps_threshold,
                      hand_back=hand_back, chest=chest, partner_step=step,
                      anticipation_s=anticipation_s, left_arm=left_arm)
    ctrl = ReactiveController(ControllerConfig(with_torso=case.with_torso))
    q_lo, q_hi = np.asarray(ctrl.q_lower), np.asarray(ctrl.q_upper)
    max_speed = float(ctrl.config.max_joint_speed)
    clearance = np.array(log.head_clearance_m)
    k = int(np.argmin(clearance))
    q = np.array(log.q)
    qdot, lo, up, qvel = (np.array(x) for x in (log.qdot, log.lower, log.upper, log.qvel))
    names = log.joint_names
    at_limit = [names[j] for j in range(len(names))
                if q[k, j] - q_lo[j] < AT_LIMIT_RAD or q_hi[j] - q[k, j] < AT_LIMIT_RAD]
    body = log.head_closest_body[k].removeprefix("icub/")
    allowed, reason = retreat_verdict(body, case.with_torso, at_limit)
    torso = [j for j, n in enumerate(names) if n.startswith("torso")]
    closest = float(clearance[k])
    activation = float(max(np.max(log.activation["hand"]), np.max(log.activation["forearm"])))
    saturated, sat_joints = speed_saturation(clearance, qdot, k, max_speed, names)
    diagnosis = ""
    if closest < GOAL_M and allowed:
        diagnosis = (
            f"the PPS hardly saw the head (activation max {activation:.2f}): no "
            "receptive field faces it" if activation < 0.2 else
            "the arm retreated at its joint speed limit "
            f"({', '.join(sat_joints) or 'joints in turn'} at "
            f"{math.degrees(max_speed):.0f} deg/s for {100 * saturated:.0f} % of the "
            f"approach): the head at {case.speed_m_s:.2f} m/s outran it"
            if saturated >= SATURATED_SHARE else
            f"the PPS saw it (activation max {activation:.2f}) but the arm did not retreat "
            f"far enough (a joint at its speed limit for {100 * saturated:.0f} % of the "
            "approach)")
    report = {
        **case.as_dict(),
        "head_closest_m": closest,
        "head_closest_body": body,
        "head_closest_t_s": float(log.t[k]),
        "head_contact_steps": state["head_contact_steps"],
        "head_travel_m": head.travelled_m,
        "head_held_steps": head.held_steps,
        "head_stop": head.stopped or "time",
        "hand_closest_m": float(state["hand_gap_min_m"]),
        "hand_contact_steps": state["hand_contact_steps"],
        "hand_stop": None if hand is None else (hand.stopped or "time"),
        "joints_at_limit": at_limit,
        "retreat_allowed": allowed,
        "reason": reason,
        "diagnosis": diagnosis,
        "pps_activation_max": activation,
        "speed_saturated_share": saturated,
        "speed_saturated_joints": sat_joints,
        "partner_contact_steps": state["partner_contact_steps"],
        "meets_goal": state["head_contact_steps"] == 0 and (closest >= GOAL_M or not allowed),
        "position_limit_excess_rad": float(max(np.max(q_lo - q), np.max(q - q_hi), 0.0)),
        "commanded_bound_excess_rad_s": float(max(np.max(lo - qdot), np.max(qdot - up), 0.0)),
        "commanded_speed_max_rad_s": float(np.abs(qdot).max()),
        "measured_speed_max_rad_s": float(np.abs(qvel).max()),
        "measured_speed_over_bound_steps": int(np.sum(np.abs(qvel).max(axis=1)
                                                      > max_speed * 1.1)),
        "torso_excursion_rad": float(np.abs(q[:, torso] - q[0, torso]).max()) if torso else 0.0,
        "safe_stop_steps": int(sum(s == "safe_stop" for s in log.status)),
        "duration_s": float(log.t[-1]),
    }
    world.close()
    return report


def summarise_reports(reports: list[dict[str, Any]]) -> dict[str, Any]:
    """The batch's figures from its per-run reports."""
    if not reports:
        return {"runs": 0}
    c = np.array([r["head_closest_m"] for r in reports])
    allowed = [r for r in reports if r["retreat_allowed"]]
    ca = np.array([r["head_closest_m"] for r in allowed]) if allowed else np.array([np.nan])
    not_allowed = [{k: r[k] for k in ("seed", "direction", "with_torso", "speed_m_s",
                                      "head_closest_m", "head_closest_body", "reason")}
                   for r in reports if not r["retreat_allowed"]]
    below = [{k: r.get(k) for k in ("seed", "direction", "with_torso", "speed_m_s",
                                    "head_closest_m", "head_closest_body", "head_stop",
                                    "speed_saturated_share", "diagnosis")}
             for r in allowed if r["head_closest_m"] < GOAL_M]
    contacts = sum(r["head_contact_steps"] > 0 for r in reports)
    reasons: dict[str, int] = {}
    for r in reports:
        if not r["retreat_allowed"]:
            kind = ("chest in 7 DoF" if "7-DoF" in r["reason"] else
                    "joint at its limit" if r["reason"].startswith("joint") else r["reason"])
            reasons[kind] = reasons.get(kind, 0) + 1
    groups: dict[str, Any] = {}
    for key in ("direction", "with_torso", "hand_pursues"):
        for v in sorted({r[key] for r in reports}, key=str):
            sel = np.array([r["head_closest_m"] for r in reports if r[key] == v])
            groups[f"{key}={v}"] = {"runs": len(sel), "head_closest_min_m": float(sel.min()),
                                    "head_closest_mean_m": float(sel.mean())}
    return {
        "runs": len(reports),
        "goal_m": GOAL_M,
        "head_contact_runs": contacts,
        "head_contact_pct_ci95": list(wilson_pct(contacts, len(reports))),
        "head_contact_seeds": [r["seed"] for r in reports if r["head_contact_steps"] > 0],
        "partner_contact_runs": sum(r.get("partner_contact_steps", 0) > 0 for r in reports),
        "runs_past_a_position_limit": [r["seed"] for r in reports
                                       if r["position_limit_excess_rad"] > 1e-3],
        "head_closest_min_m": float(c.min()),
        "head_closest_mean_m": float(c.mean()),
        "runs_retreat_allowed": len(allowed),
        "head_closest_min_allowed_m": float(np.nanmin(ca)),
        "below_goal_where_allowed_pct": 100.0 * len(below) / max(len(allowed), 1),
        "below_goal_where_allowed_pct_ci95": list(wilson_pct(len(below), len(allowed))),
        "runs_below_goal_where_allowed": below,
        "retreat_not_allowed_reasons": reasons,
        "runs_retreat_not_allowed": not_allowed,
        "hand_contact_runs": sum(r["hand_contact_steps"] > 0 for r in reports
                                 if r["hand_pursues"]),
        "hand_closest_min_m": float(min(r["hand_closest_m"] for r in reports)),
        "position_limit_excess_max_rad": float(max(r["position_limit_excess_rad"]
                                                   for r in reports)),
        "commanded_bound_excess_max_rad_s": float(max(r["commanded_bound_excess_rad_s"]
                                                      for r in reports)),
        "commanded_speed_max_rad_s": float(max(r["commanded_speed_max_rad_s"] for r in reports)),
        "measured_speed_max_rad_s": float(max(r["measured_speed_max_rad_s"] for r in reports)),
        "torso_excursion_max_rad": float(max(r["torso_excursion_rad"] for r in reports)),
        "safe_stop_runs": sum(r["safe_stop_steps"] > 0 for r in reports),
        "height_range_m": [float(min(r["partner"]["height"] for r in reports)),
                           float(max(r["partner"]["height"] for r in reports))],
        "speed_range_m_s": [float(min(r["speed_m_s"] for r in reports)),
                            float(max(r["speed_m_s"] for r in reports))],
        "groups": groups,
    }


def run_pursuit(out_dir: str | Path, seed: int = 0, runs: int = 12,
                log: Any = None, hand_back: bool = True,
                chest: bool | None = None, workers: int = 1,
                time_limit_s: float = 900.0) -> dict[str, Any]:
    """Runs of seeds ``seed .. seed + runs - 1``, streamed to ``out_dir/pursuit.jsonl``.

    The runs are trials of the campaign kind ``pursuit`` (:func:`~pps_bt.campaigns.
    adapters.pursuit_trial`) run by :func:`~pps_bt.campaigns.run_trials`; each report is
    appended to the JSONL file as its run finishes. Seeds already in the file are not run
    again (a stopped batch resumes); the summary ``pursuit.json`` covers the requested
    seeds found in the file.

    Args:
        out_dir: output directory.
        seed: first seed.
        runs: number of runs.
        log: a callable given each new report as it finishes (e.g. to print it), or None.
        hand_back: the PPS has the back-of-hand receptive fields (False: without them).
        chest: the PPS has the chest's receptive fields too (they act in the 10-DoF runs);
            None: in the 10-DoF runs (see :func:`run_pursuit_case`).
        workers: worker processes (1: one run at a time; 0: in this process, for a
            debugger or profiler, time limit not enforced).
        time_limit_s: a run's wall-clock limit [s]; past it the run is ended (with
            ``workers`` >= 1) and counted as failed.

    Returns:
        The summary (``summary`` over the runs, ``per_run`` reports).

    Raises:
        ControllerConfigError: ``runs`` < 1.
        PursuitRunError: runs crashed or ran out of time (after the others finished,
            which are in the JSONL file; the summary is not written).
    """
    from pps_bt.campaigns import Trial, TrialResult, run_trials

    if runs < 1:
        raise ControllerConfigError(f"runs must be >= 1, got {runs}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "pursuit.jsonl"
    done: dict[int, dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[int(r["seed"])] = r
    wanted = range(seed, seed + runs)
    params: dict[str, bool] = {"hand_back": hand_back}
    if chest is not None:
        params["chest"] = chest
    trials = [Trial("pursuit", s, dict(params),
                    time_limit_s=time_limit_s) for s in wanted if s not in done]
    failed: list[TrialResult] = []
    if trials:
        with path.open("a") as f:
            def record(result: TrialResult) -> None:
                if result.status != "ok":
                    failed.append(result)
                    return
                report = dict(result.data)
                f.write(json.dumps(report) + "\n")
                f.flush()
                done[result.trial.seed] = report
                if log is not None:
                    log(report)

            run_trials(trials, workers=workers, on_result=record, desc="pursuit")
    if failed:
        lines = "; ".join(f"seed {r.trial.seed}: {r.reason}" for r in failed)
        raise PursuitRunError(
            f"{len(failed)} of {len(trials)} pursuit runs did not finish ({lines}); the "
            f"others are in {path}: run the batch again to retry the missing seeds "
            "(workers=0 runs them in this process, for a debugger)")
    reports = [done[s] for s in wanted]
    summary = {"experiment": "pursuit", "seed": seed, "runs": runs, "hand_back": hand_back,
               "chest": chest,
               "summary": summarise_reports(reports), "per_run": reports}
    (out / "pursuit.json").write_text(json.dumps(summary, indent=2))
    return summary
