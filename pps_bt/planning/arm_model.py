"""The arm the planner commands: fast kinematics, prioritised IK and capsule checks.

The Cartesian planner of Algorithm 3 reasons about points (hand, forearm midpoint, elbow)
moving on straight lines; the real arm is a chain of rigid links. :class:`ArmModel` gives
the planner what it needs to hold its plan to the real arm:

* **Kinematics** on a pinocchio model reduced to the planned joints (torso and arm; every
  other joint locked at zero, as :class:`~pps_bt.planning.ControlPoints` holds them):
  shoulder centre, elbow centre, wrist centre and hand point, with the same definitions
  as :class:`~pps_bt.planning.ControlPoints` (a test checks they agree), about 5x faster.
* **IK** (:meth:`ArmModel.solve`): damped least squares on the hand position with the
  elbow, or a reference posture, as a secondary task in the hand's null space, clipped to
  the URDF joint limits: the hand goes where the plan puts it, the elbow as near its
  planned place as the arm allows.
* **Goal postures** (:meth:`ArmModel.postures_at`): IK from the stored uniform posture
  samples whose hand is nearest a goal and whose links clear the boxes, the joints pulled
  towards the seed, so the postures found are distinct.
* **Capsules** (:meth:`ArmModel.capsules_clear`, :meth:`ArmModel.motion_clear`): upper arm
  (shoulder → elbow), forearm (elbow → wrist) and hand (wrist → hand point), each checked
  as its axis segment against boxes grown by the capsule radius (exact slab test,
  conservative at box edges), along a joint motion every ``step_rad`` of the joint that
  moves most.

The C-space baselines use the same capsules and the same motion resolution.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.planning.control_points import ControlPoints, control_points
from pps_bt.planning.scene import Scene, segment_hits_aabb
from pps_bt.robot import Side

__all__ = [
    "MOTION_STEP_RAD",
    "ArmModel",
    "IKSolution",
    "arm_model",
    "capsules_hit",
    "goal_postures",
    "iter_restart_postures",
]

FloatArray = npt.NDArray[np.float64]
AABB = tuple[float, float, float, float, float, float]

MOTION_STEP_RAD = 0.02
"""Resolution of every joint-motion check [rad] (proposed planner and C-space baselines)."""

POSTURE_SAMPLES = 20_000
"""Uniform joint samples an :class:`ArmModel` keeps as IK seeds near a goal."""

POSTURE_POOL = 1500
"""Samples nearest a goal among which :meth:`ArmModel.postures_at` prefers those clear."""


@dataclass(frozen=True)
class IKSolution:
    """Result of :meth:`ArmModel.solve`.

    Attributes:
        q: joint angles within the limits [rad], shape (dof,).
        hand_error_m: distance of the hand from its target [m].
        elbow_error_m: distance of the elbow from its target [m] (0 without one).
    """

    q: FloatArray
    hand_error_m: float
    elbow_error_m: float


class ArmModel:
    """Kinematics, IK and capsule checks of one arm (torso + arm joints).

    Args:
        side: ``"right"`` or ``"left"``.
        with_torso: plan the 3 torso joints too (10 DoF) or hold them at zero (7 DoF).
        radius_m: capsule radius of every link [m].
    """

    def __init__(self, side: Side = "right", with_torso: bool = True, radius_m: float = 0.03):
        import pinocchio as pin

        self.points_model: ControlPoints = control_points(side, with_torso)
        cp = self.points_model
        full = cp.model
        self.side: Side = side
        self.with_torso = with_torso
        self.radius_m = float(radius_m)
        self.joint_names = cp.joint_names
        self.lower = cp.lower
        self.upper = cp.upper
        keep = {full.getJointId(n) for n in self.joint_names}
        lock = [j for j in range(1, full.njoints) if j not in keep]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self._data = self.model.createData()
        m = self.model
        prefix = "r" if side == "right" else "l"
        self._frame = m.getFrameId(f"{prefix}_hand_dh_frame")
        self._shoulder = m.getJointId(f"{prefix}_shoulder_roll")
        self._elbow = m.getJointId(f"{prefix}_elbow")
        self._wrist = m.getJointId(f"{prefix}_wrist_pitch")
        self._elbow_offset = np.asarray(cp._p_elbow_in_joint, dtype=float)
        idx = np.array([m.joints[m.getJointId(n)].idx_q for n in self.joint_names])
        self._order = idx  # reduced q index of each planned joint
        self._q = pin.neutral(m)
        self._pin = pin
        # IK moves the torso reluctantly (people and the iCub reach with the arm first):
        # its joints get a tenth of the arm's weight in the least-squares steps
        self.ik_weights = np.array([0.1 if n.startswith("torso") else 1.0
                                    for n in self.joint_names])
        # references into the data, updated in place by every kinematics pass
        d = self._data
        self._M_shoulder = d.oMi[self._shoulder]
        self._M_elbow = d.oMi[self._elbow]
        self._M_wrist = d.oMi[self._wrist]
        self._M_hand = d.oMf[self._frame]

    @property
    def dof(self) -> int:
        """Number of planned joints."""
        return len(self.joint_names)

    def home(self) -> FloatArray:
        """The benchmark's start posture [rad] (:meth:`ControlPoints.home`)."""
        return self.points_model.home()

    def clip(self, q: Sequence[float] | FloatArray) -> FloatArray:
        """``q`` clipped into the joint limits [rad]."""
        return self.points_model.clip(q)

    # ------------------------------------------------------------------ kinematics

    def _set(self, q: FloatArray) -> None:
        self._q[self._order] = q

    def points(self, q: Sequence[float] | FloatArray) -> FloatArray:
        """Shoulder, elbow, wrist and hand centres at ``q`` [rad], shape (4, 3) [m]."""
        pin = self._pin
        self._set(np.asarray(q, dtype=float))
        pin.forwardKinematics(self.model, self._data, self._q)
        return self._read()

    def _read(self) -> FloatArray:
        self._pin.updateFramePlacement(self.model, self._data, self._frame)
        el = self._M_elbow
        return np.array(
            [
                self._M_shoulder.translation,
                el.rotation @ self._elbow_offset + el.translation,
                self._M_wrist.translation,
                self._M_hand.translation,
            ]
        )

    def control_points(self, q: Sequence[float] | FloatArray) -> dict[str, FloatArray]:
        """``{"hand", "mp", "elbow", "wrist", "shoulder"} -> (3,)`` at ``q`` [m]."""
        p = self.points(q)
        return {"hand": p[3], "mp": 0.5 * (p[1] + p[2]), "elbow": p[1], "wrist": p[2],
                "shoulder": p[0]}

    def _jacobians(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(points (4, 3), hand Jacobian (3, dof), elbow Jacobian (3, dof)) at ``q``."""
        pin, m, d = self._pin, self.model, self._data
        self._set(q)
        pin.computeJointJacobians(m, d, self._q)
        p = self._read()
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        Jh = pin.getFrameJacobian(m, d, self._frame, lwa)[:3, self._order]
        Je6 = pin.getJointJacobian(m, d, self._elbow, lwa)
        r = p[1] - self._M_elbow.translation
        Je = Je6[:3] - _skew(r) @ Je6[3:]
        return p, np.asarray(Jh), np.asarray(Je[:, self._order])

    # ------------------------------------------------------------------ IK

    def solve(
        self,
        hand_m: Sequence[float] | FloatArray,
        q_seed: Sequence[float] | FloatArray,
        elbow_m: Sequence[float] | FloatArray | None = None,
        iterations: int = 40,
        tolerance_m: float = 1e-3,
        damping: float = 1e-4,
        max_step_rad: float = 0.3,
        q_ref: Sequence[float] | FloatArray | None = None,
    ) -> IKSolution:
        """Joint angles putting the hand at ``hand_m`` and the elbow near ``elbow_m``.

        Hand first (damped least squares); second, in the hand's null space, the elbow
        towards ``elbow_m`` or, without one, the joints towards the posture ``q_ref``
        [rad] (the arm's own elbow for a posture it is moving towards); every iterate is
        clipped into the joint limits. Stops as soon as the hand is within
        ``tolerance_m`` and the secondary step is below 0.01 rad (it is a preference,
        not a target).
        """
        th = np.asarray(hand_m, dtype=float)
        te = None if elbow_m is None else np.asarray(elbow_m, dtype=float)
        qr = None if q_ref is None or te is not None else np.asarray(q_ref, dtype=float)
        q = self.clip(q_seed)
        q, err = self._iterate(q, th, te, qr, iterations, tolerance_m, damping, max_step_rad)
        if (te is not None or qr is not None) and err > tolerance_m:
            # the joint limits cut the secondary step into the hand's: polish the hand
            # alone from there (the elbow stays about where the first pass put it)
            q, err = self._iterate(q, th, None, None, iterations, tolerance_m, damping,
                                   max_step_rad)
        p = self.points(q)
        return IKSolution(
            q=q,
            hand_error_m=float(np.linalg.norm(th - p[3])),
            elbow_error_m=0.0 if te is None else float(np.linalg.norm(te - p[1])),
        )

    def _iterate(
        self,
        q: FloatArray,
        th: FloatArray,
        te: FloatArray | None,
        qr: FloatArray | None,
        iterations: int,
        tolerance_m: float,
        damping: float,
        max_step_rad: float,
    ) -> tuple[FloatArray, float]:
        """Damped least-squares iterations; returns (q, hand error of the last Jacobian [m])."""
        eye3 = np.eye(3)
        w = self.ik_weights
        err = math.inf
        for _ in range(iterations):
            if te is None:
                p, Jh = self._hand_jacobian(q)
                Je = Jh
            else:
                p, Jh, Je = self._jacobians(q)
            Jh = Jh * w  # weighted: dq = W x with x the least-squares step
            eh = th - p[3]
            err = math.sqrt(float(eh @ eh))
            A = Jh @ Jh.T
            A[0, 0] += damping
            A[1, 1] += damping
            A[2, 2] += damping
            Jh_pinv = Jh.T @ _inv3(A)
            dx = Jh_pinv @ eh
            second = 0.0
            if te is not None:
                Je = Je * w
                Jt = Je - (Je @ Jh_pinv) @ Jh  # Je N
                ee = te - p[1] - Je @ dx
                d2 = 0.5 * (Jt.T @ np.linalg.solve(Jt @ Jt.T + 1e-3 * eye3, ee))
                second = float(np.max(np.abs(w * d2)))
                dx = dx + d2
            elif qr is not None:
                z = 0.5 * (qr - q) / w
                d2 = z - Jh_pinv @ (Jh @ z)  # N z
                second = float(np.max(np.abs(w * d2)))
                dx = dx + d2
            if err < tolerance_m and second < 1e-2:
                break
            dq = w * dx
            step = float(np.max(np.abs(dq)))
            if step > max_step_rad:
                dq *= max_step_rad / step
            q = np.minimum(np.maximum(q + dq, self.lower), self.upper)
        return q, err

    def _hand_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(points (4, 3), hand Jacobian (3, dof)) at ``q``."""
        pin, m, d = self._pin, self.model, self._data
        self._set(q)
        pin.computeJointJacobians(m, d, self._q)
        p = self._read()
        Jh = pin.getFrameJacobian(m, d, self._frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return p, np.asarray(Jh[:3, self._order])

    # ------------------------------------------------------------------ posture samples

    @functools.cached_property
    def posture_samples(self) -> tuple[FloatArray, FloatArray]:
        """Uniform joint samples and their link centres: ((S, dof) [rad], (S, 4, 3) [m]).

        :data:`POSTURE_SAMPLES` postures (seeded), drawn once per model: the seeds of
        :meth:`postures_at`, which picks those whose hand is already near a goal.
        """
        rng = np.random.default_rng(0)
        qs = rng.uniform(self.lower, self.upper, size=(POSTURE_SAMPLES, self.dof))
        pts = np.array([self.points(q) for q in qs])
        qs.flags.writeable = False
        pts.flags.writeable = False
        return qs, pts

    def postures_at(
        self,
        hand_m: Sequence[float] | FloatArray,
        boxes: Sequence[AABB],
        max_postures: int = 4,
        seeds: int = 24,
        tolerance_m: float = 0.005,
        q_near: Sequence[float] | FloatArray | None = None,
    ) -> tuple[list[FloatArray], int]:
        """Up to ``max_postures`` postures by :meth:`iter_postures_at`, and the IK runs made.

        ``seeds`` runs among the ``8 * seeds`` samples nearest the goal, then, if none gave
        a posture, ``4 * seeds`` more among the :data:`POSTURE_POOL` nearest. Sorted by the
        largest joint change from ``q_near`` when given.
        """
        out: list[FloatArray] = []
        runs = 0
        for pool, n_runs in ((8 * seeds, seeds), (POSTURE_POOL, 4 * seeds)):
            for q in self.iter_postures_at(hand_m, boxes, n_runs, tolerance_m, pool, runs):
                runs += 1
                if q is not None and not any(float(np.max(np.abs(q - o))) < 0.1 for o in out):
                    out.append(q)
                    if len(out) >= max_postures:
                        break
            if out:
                break
        if q_near is not None:
            qn = np.asarray(q_near, dtype=float)
            out.sort(key=lambda q: float(np.max(np.abs(q - qn))))
        return out, runs

    def iter_postures_at(
        self,
        hand_m: Sequence[float] | FloatArray,
        boxes: Sequence[AABB],
        seeds: int = 24,
        tolerance_m: float = 0.005,
        pool: int | None = None,
        skip: int = 0,
    ) -> Iterator[FloatArray | None]:
        """Postures with the hand at ``hand_m`` and every capsule off ``boxes``, by IK.

        Yields one value per IK run, ``seeds`` of them: a posture, or None when the run
        gave none (the hand off by more than ``tolerance_m``, or a link on a box). The
        seeds are :attr:`posture_samples` among the ``pool`` (``8 * seeds`` if None)
        whose hand lies nearest ``hand_m``: those whose links already clear the boxes
        first, nearest first; the first ``skip`` of that order are left out (a wider pool
        after a narrow one). Each is polished by IK with the joints pulled towards the
        seed, so the postures found differ in elbow and torso.
        """
        goal = np.asarray(hand_m, dtype=float)
        qs, pts = self.posture_samples
        near = np.argsort(np.linalg.norm(pts[:, 3] - goal, axis=1))[: pool or 8 * seeds]
        hit = capsules_hit(pts[near], np.asarray(boxes, dtype=float).reshape(-1, 6))
        for i in np.concatenate([near[~hit], near[hit]])[skip : skip + seeds]:
            sol = self.solve(goal, qs[i], q_ref=qs[i], tolerance_m=0.5 * tolerance_m)
            ok = sol.hand_error_m <= tolerance_m and self.capsules_clear(sol.q, boxes)
            yield sol.q if ok else None

    # ------------------------------------------------------------------ capsules

    def capsules_clear(self, q: Sequence[float] | FloatArray, boxes: Sequence[AABB]) -> bool:
        """Whether no link capsule at ``q`` touches a box (boxes grown by :attr:`radius_m`)."""
        return _segments_clear(self.points(q), boxes)

    def capsules_clear_points(self, points: FloatArray, boxes: Sequence[AABB]) -> bool:
        """:meth:`capsules_clear` for link centres already computed, shape (4, 3) [m]."""
        return _segments_clear(points, boxes)

    def motion_clear(
        self,
        q_a: FloatArray,
        q_b: FloatArray,
        boxes: Sequence[AABB],
        step_rad: float = MOTION_STEP_RAD,
    ) -> bool:
        """Whether the straight joint motion ``q_a → q_b`` keeps every capsule off the boxes.

        Checked every ``step_rad`` of the joint that moves most, ends included.
        """
        if not boxes:
            return True
        return not bool(np.any(capsules_hit(self.dense_points(np.stack([q_a, q_b]), step_rad),
                                            np.asarray(boxes, dtype=float))))

    def dense_points(
        self, qs: FloatArray, step_rad: float = MOTION_STEP_RAD
    ) -> FloatArray:
        """Link centres along a joint path interpolated every ``step_rad``, shape (M, 4, 3)."""
        out = [self.points(qs[0])]
        for a, b in zip(qs[:-1], qs[1:], strict=True):
            n = max(1, math.ceil(float(np.max(np.abs(b - a))) / step_rad))
            for j in range(1, n + 1):
                out.append(self.points(a + (b - a) * (j / n)))
        return np.array(out)


def capsules_hit(points: FloatArray, boxes: FloatArray) -> npt.NDArray[np.bool_]:
    """Which arm postures have a link axis inside a (grown) box: slab test, vectorised.

    Args:
        points: link centres (shoulder, elbow, wrist, hand) per posture, shape (M, 4, 3) [m].
        boxes: ``(xlo, ylo, zlo, xhi, yhi, zhi)`` rows, shape (B, 6) [m], already grown by
            the capsule radius.

    Returns:
        Shape (M,): True where some link segment touches some box.
    """
    pts = np.asarray(points, dtype=float)
    bx = np.asarray(boxes, dtype=float).reshape(-1, 6)
    if len(bx) == 0 or len(pts) == 0:
        return np.zeros(len(pts), dtype=bool)
    a = pts[:, :-1, None, :]  # (M, 3 links, 1, 3)
    d = pts[:, 1:, None, :] - a
    lo, hi = bx[None, None, :, :3], bx[None, None, :, 3:]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        u0 = (lo - a) * inv
        u1 = (hi - a) * inv
    small = np.abs(d) < 1e-12
    inside = (a >= lo) & (a <= hi)
    tmin = np.where(small, np.where(inside, -np.inf, np.inf), np.minimum(u0, u1))
    tmax = np.where(small, np.where(inside, np.inf, -np.inf), np.maximum(u0, u1))
    t0 = np.maximum(tmin.max(axis=-1), 0.0)
    t1 = np.minimum(tmax.min(axis=-1), 1.0)
    return np.asarray(np.any(t0 <= t1, axis=(1, 2)))


def _segments_clear(p: FloatArray, boxes: Sequence[AABB]) -> bool:
    s = (float(p[0, 0]), float(p[0, 1]), float(p[0, 2]))
    e = (float(p[1, 0]), float(p[1, 1]), float(p[1, 2]))
    w = (float(p[2, 0]), float(p[2, 1]), float(p[2, 2]))
    h = (float(p[3, 0]), float(p[3, 1]), float(p[3, 2]))
    for box in boxes:
        if segment_hits_aabb(s, e, box) or segment_hits_aabb(e, w, box) or segment_hits_aabb(
            w, h, box
        ):
            return False
    return True


def _inv3(a: FloatArray) -> FloatArray:
    """Inverse of a symmetric positive definite 3x3 matrix (adjugate over determinant)."""
    a00, a01, a02 = a[0, 0], a[0, 1], a[0, 2]
    a11, a12, a22 = a[1, 1], a[1, 2], a[2, 2]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]], dtype=float) / float(det)


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@functools.cache
def arm_model(side: Side = "right", with_torso: bool = True) -> ArmModel:
    """A shared :class:`ArmModel` for one arm (built once per process)."""
    return ArmModel(side, with_torso)


def goal_postures(
    model: ArmModel,
    scene: Scene,
    q_start: Sequence[float] | FloatArray | None = None,
    clearance_m: float = 0.035,
    tries: int = 200,
    seed: int = 0,
    max_postures: int = 1,
    tolerance_m: float = 0.005,
) -> list[FloatArray]:
    """Arm postures with the hand at the goal box centre and every link clear, by IK.

    First :meth:`ArmModel.postures_at` (IK from the stored postures whose hand is nearest
    the goal and whose links clear the boxes), then ``tries`` restarts from random
    postures (half near the start, half uniform), each with the elbow pulled towards the
    seed's elbow swung by a random angle about the shoulder-goal axis; a posture counts
    when the hand is within ``tolerance_m`` and no capsule comes within ``clearance_m``
    of an obstacle. Stops at ``max_postures``. An empty list after many tries is the
    evidence that a scene's goal has no collision-free posture.
    """
    goal = np.asarray(scene.goal.centre_m, dtype=float)
    boxes = scene.aabbs(clearance_m)
    home = model.home() if q_start is None else np.asarray(q_start, dtype=float)
    out, _ = model.postures_at(goal, boxes, max_postures, tolerance_m=tolerance_m,
                               q_near=home)
    for q in iter_restart_postures(model, goal, boxes, home, tries + 1, seed, tolerance_m):
        if len(out) >= max_postures:
            break
        if q is not None:
            out.append(q)
    return out[:max_postures]


def iter_restart_postures(
    model: ArmModel,
    hand_m: Sequence[float] | FloatArray,
    boxes: Sequence[AABB],
    q_start: FloatArray,
    tries: int,
    seed: int = 0,
    tolerance_m: float = 0.005,
) -> Iterator[FloatArray | None]:
    """Postures with the hand at ``hand_m`` and every capsule off ``boxes``, by IK restarts.

    Yields one value per IK run (a posture, or None): IK from ``q_start`` first, then from
    random postures (half near the start, half uniform), each with the elbow pulled
    towards the seed's elbow swung by a random angle about the shoulder-goal axis.
    """
    rng = np.random.default_rng(seed)
    goal = np.asarray(hand_m, dtype=float)
    for k in range(tries):
        if k == 0:
            sol = model.solve(goal, q_start)
        else:
            # a seed near the start (half the restarts) or anywhere, and the elbow swung
            # about the shoulder-goal axis by a random angle from where that seed puts it
            q_seed = (model.clip(q_start + rng.normal(0.0, 0.4, size=model.dof)) if k % 2
                      else rng.uniform(model.lower, model.upper))
            p = model.points(q_seed)
            elbow = _swivel_about(p[1], p[0], goal, float(rng.uniform(-np.pi, np.pi)))
            sol = model.solve(goal, q_seed, elbow)
        ok = sol.hand_error_m <= tolerance_m and model.capsules_clear(sol.q, boxes)
        yield sol.q if ok else None


def _swivel_about(p: FloatArray, a: FloatArray, b: FloatArray, angle: float) -> FloatArray:
    """``p`` rotated by ``angle`` [rad] about the axis ``a → b`` (Rodrigues)."""
    k = np.asarray(b - a, dtype=float)
    k = k / max(float(np.linalg.norm(k)), 1e-9)
    v = np.asarray(p - a, dtype=float)
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(a + v * c + np.cross(k, v) * s + k * float(k @ v) * (1.0 - c))
