"""The independent check of a plan: the arm's links along the trajectory it would follow.

A planner's own collision checks test the points it plans (hand, forearm midpoint, elbow)
or the postures it chose; neither proves that the arm the controller drives stays off the
boxes. :func:`check_trajectory` ignores the planner's points and looks at the arm:

* a trajectory with joint via points (``CartesianTrajectory.joints_rad``, the real-arm
  mode) is followed in joint space, so its postures are sampled directly, every
  ``step_rad`` of the joint that moves most (finer than the planners' 0.02 rad);
* a Cartesian trajectory (hand, midpoint and elbow references) is followed the way the
  controller's multiple-target mode follows it: at every sample (every ``step_m`` of the
  references' motion) differential IK moves the arm from its previous posture to put the
  hand on its reference, with the elbow pulled towards its reference in the hand's null
  space, within the joint limits. The arm's distance from the references is reported.

Each posture's upper arm (shoulder → elbow), forearm (elbow → wrist) and hand (wrist →
hand point) come from forward kinematics of the **full** pinocchio model
(:class:`~pps_bt.planning.ControlPoints`, not the planner's reduced model) and are tested
as capsules of ``radius_m`` against the scene's boxes: a link *closer than the radius*
has its axis inside a box grown by the radius; a link that *passes through* an obstacle
has its axis inside the box itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.planning.arm_model import ArmModel, arm_model, capsules_hit
from pps_bt.planning.control_points import ControlPoints, control_points
from pps_bt.planning.scene import Scene
from pps_bt.planning.supervisor import CartesianTrajectory

__all__ = ["TrajectoryCheck", "check_trajectory"]

FloatArray = npt.NDArray[np.float64]

_LINKS = ("upper arm", "forearm", "hand")


@dataclass(frozen=True)
class TrajectoryCheck:
    """Outcome of :func:`check_trajectory`.

    Attributes:
        clear: no link capsule touches a box at any sample (the plan passes).
        penetrates: some link axis passes through a box (not just within the radius).
        samples: postures checked.
        first_hit: ``"<link> / <box> at t=<s> s"`` for the first touching sample, or "".
        max_hand_error_m: farthest the followed arm's hand is from its reference [m]
            (0 for joint trajectories, which the arm follows exactly).
        max_elbow_error_m: the same for the elbow [m].
        q_path_rad: the postures checked, shape (samples, dof) [rad].
    """

    clear: bool
    penetrates: bool
    samples: int
    first_hit: str
    max_hand_error_m: float
    max_elbow_error_m: float
    q_path_rad: FloatArray


def check_trajectory(
    traj: CartesianTrajectory,
    scene: Scene,
    q_start: FloatArray | None = None,
    radius_m: float = 0.03,
    step_rad: float = 0.005,
    step_m: float = 0.005,
    model: ArmModel | None = None,
    points: ControlPoints | None = None,
) -> TrajectoryCheck:
    """Check the arm's capsules along the trajectory the controller would follow.

    Args:
        traj: the timed plan (:func:`~pps_bt.planning.trajectory_from_plan`).
        scene: the boxes (the goal box is not an obstacle).
        q_start: the arm's posture at the start [rad], shape (dof,); needed for a Cartesian
            trajectory (home if None), unused for a joint one.
        radius_m: capsule radius of every link [m].
        step_rad: joint resolution for joint trajectories [rad].
        step_m: reference resolution for Cartesian trajectories [m].
        model: IK for following Cartesian references (the shared right arm if None).
        points: full-model forward kinematics (the shared right arm if None).
    """
    arm = model if model is not None else arm_model("right", True)
    cp = points if points is not None else control_points(arm.side, arm.with_torso)
    if traj.joints_rad is not None:
        qs = _dense_joints(np.asarray(traj.joints_rad), step_rad)
        times = np.full(len(qs), math.nan)
        e_hand = e_elbow = 0.0
    else:
        qs, times, e_hand, e_elbow = _follow(traj, arm, q_start, step_m)
    pts = np.empty((len(qs), 4, 3))
    for i, q in enumerate(qs):
        p = cp.positions(q)
        pts[i] = (p["shoulder"], p["elbow"], p["wrist"], p["hand"])
    grown = np.asarray(scene.aabbs(radius_m), dtype=float).reshape(-1, 6)
    raw = np.asarray(scene.aabbs(0.0), dtype=float).reshape(-1, 6)
    hit = capsules_hit(pts, grown)
    through = bool(np.any(capsules_hit(pts, raw)))
    first = ""
    if np.any(hit):
        i = int(np.argmax(hit))
        first = _describe(pts[i], grown, scene, float(times[i]))
    return TrajectoryCheck(
        clear=not bool(np.any(hit)),
        penetrates=through,
        samples=len(qs),
        first_hit=first,
        max_hand_error_m=e_hand,
        max_elbow_error_m=e_elbow,
        q_path_rad=qs,
    )


def _dense_joints(q_via: FloatArray, step_rad: float) -> FloatArray:
    out = [q_via[0]]
    for a, b in zip(q_via[:-1], q_via[1:], strict=True):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / step_rad))
        out.extend(a + (b - a) * (j / n) for j in range(1, n + 1))
    return np.array(out)


def _follow(
    traj: CartesianTrajectory, arm: ArmModel, q_start: FloatArray | None, step_m: float
) -> tuple[FloatArray, FloatArray, float, float]:
    """Differential IK along the references: postures, their times, max hand/elbow error."""
    q = arm.home() if q_start is None else np.asarray(q_start, dtype=float)
    ts = [traj.start_s]
    for k in range(len(traj.times_s) - 1):
        move = max(
            float(np.linalg.norm(p[k + 1] - p[k])) for p in traj.via_points_m.values()
        )
        n = max(1, math.ceil(move / step_m))
        t_a, t_b = float(traj.times_s[k]), float(traj.times_s[k + 1])
        ts.extend(t_a + (t_b - t_a) * (j / n) for j in range(1, n + 1))
    qs, e_hand, e_elbow = [], 0.0, 0.0
    for t in ts:
        ref = traj.sample(t)
        sol = arm.solve(ref["hand"], q, ref.get("elbow"), iterations=15, max_step_rad=0.1)
        q = sol.q
        qs.append(q)
        e_hand = max(e_hand, sol.hand_error_m)
        e_elbow = max(e_elbow, sol.elbow_error_m)
    return np.array(qs), np.array(ts), e_hand, e_elbow


def _describe(p: FloatArray, boxes: FloatArray, scene: Scene, t_s: float) -> str:
    for k, link in enumerate(_LINKS):
        for b, box in zip(boxes, scene.obstacles, strict=True):
            if capsules_hit(p[None, k : k + 2], b[None])[0]:
                when = "" if math.isnan(t_s) else f" at t={t_s:.2f} s"
                return f"{link} / {box.name}{when}"
    return "?"
