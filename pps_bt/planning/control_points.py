"""The arm's control points of the planner: hand (EE), forearm midpoint (MP), elbow (EB).

The choices, fixed here and nowhere else:

* **EE** is the origin of the URDF frame ``r_hand_dh_frame`` (``l_`` for the left arm): the
  iCub's DH end-effector, in the palm.
* **Elbow centre** is the point of the elbow flexion axis (joint ``r_elbow``) closest to the
  forearm's long axis (the ``r_wrist_prosup`` axis). The URDF puts no frame there: the
  ``r_elbow`` joint origin sits 2.3 cm off the forearm axis and the ``r_forearm`` origin
  3.6 cm down the forearm, so the point is computed once from the two axes and stored as a
  constant offset in the ``r_elbow`` joint frame (a point on a joint's axis does not move
  with that joint).
* **Wrist centre** is the origin of the ``r_wrist_pitch`` joint, on the forearm axis.
* **MP** is the midpoint of elbow centre and wrist centre.
* **Shoulder centre** is the origin of the ``r_shoulder_roll`` joint: its distance to the
  elbow centre varies by 0.2 mm over the joint range (the pitch origin: 3 mm).

:class:`ArmGeometry` holds the distances the planner of Algorithm 3 uses to turn an
(EE, MP) pair into an elbow position (FIND-ELBOW): EE, MP and EB on one line, with the
distances they have with the wrist straight (wrist joints at zero).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.errors import ConfigurationError
from pps_bt.robot import Side, arm_joint_names, joint_limits, pinocchio_model

__all__ = ["CONTROL_POINTS", "ArmGeometry", "ControlPoints", "control_points"]

CONTROL_POINTS: tuple[str, ...] = ("hand", "mp", "elbow")
"""Names of the control points, in the order Algorithm 3 plans them."""

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ArmGeometry:
    """Fixed distances of the straight-wrist arm model [m].

    Attributes:
        ee_to_mp_m: distance hand point → forearm midpoint [m].
        ee_to_elbow_m: distance hand point → elbow centre [m].
        forearm_m: elbow centre → wrist centre [m].
        upper_arm_m: shoulder centre → elbow centre [m].
    """

    ee_to_mp_m: float
    ee_to_elbow_m: float
    forearm_m: float
    upper_arm_m: float

    def elbow_from(self, p_ee: FloatArray, p_mp: FloatArray) -> FloatArray:
        """Elbow position on the ray EE → MP at :attr:`ee_to_elbow_m` from EE (FIND-ELBOW).

        Args:
            p_ee: hand positions, shape (3,) or (N, 3) [m].
            p_mp: forearm midpoint positions, same shape [m].

        Returns:
            Elbow positions, same shape [m].
        """
        d = np.asarray(p_mp, dtype=float) - np.asarray(p_ee, dtype=float)
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        n = np.where(n < 1e-9, 1.0, n)
        return np.asarray(p_ee + d / n * self.ee_to_elbow_m, dtype=float)


class ControlPoints:
    """Forward kinematics of the control points for one arm, with pinocchio.

    Args:
        side: ``"right"`` or ``"left"``.
        with_torso: whether the 3 torso joints move (10 DoF) or stay at zero (7 DoF).
    """

    def __init__(self, side: Side = "right", with_torso: bool = True) -> None:
        import pinocchio as pin

        self.side: Side = side
        self.with_torso = with_torso
        self.joint_names: tuple[str, ...] = arm_joint_names(side, with_torso=with_torso)
        self.model = pinocchio_model()
        self._data = self.model.createData()
        prefix = "r" if side == "right" else "l"
        self._ee_frame = self.model.getFrameId(f"{prefix}_hand_dh_frame")
        self._elbow_joint = self.model.getJointId(f"{prefix}_elbow")
        self._prosup_joint = self.model.getJointId(f"{prefix}_wrist_prosup")
        self._wrist_joint = self.model.getJointId(f"{prefix}_wrist_pitch")
        self._shoulder_joint = self.model.getJointId(f"{prefix}_shoulder_roll")
        self._q_index = np.array(
            [self.model.joints[self.model.getJointId(n)].idx_q for n in self.joint_names]
        )
        self._v_index = np.array(
            [self.model.joints[self.model.getJointId(n)].idx_v for n in self.joint_names]
        )
        limits = joint_limits()
        self.lower = np.array([limits[n][0] for n in self.joint_names])
        self.upper = np.array([limits[n][1] for n in self.joint_names])
        self.lower.flags.writeable = False
        self.upper.flags.writeable = False
        self._q_full = pin.neutral(self.model)
        self._p_elbow_in_joint = self._elbow_offset()
        self.geometry = self._geometry()

    @property
    def dof(self) -> int:
        """Number of planned joints (7 or 10)."""
        return len(self.joint_names)

    def clip(self, q: Sequence[float] | FloatArray) -> FloatArray:
        """``q`` clipped into the joint limits [rad], shape (dof,)."""
        return np.asarray(np.clip(np.asarray(q, dtype=float), self.lower, self.upper), dtype=float)

    def home(self) -> FloatArray:
        """The start posture of the benchmark [rad], shape (dof,): hand raised above the table.

        Torso straight, shoulder pitch −0.41, roll 1.38, yaw 0.2, elbow 1.6, wrist 0: for
        the right arm the hand is at about (−0.26, 0.21, 0.22) m, the elbow at
        (−0.08, 0.25, 0.15) m, above the clutter of :func:`~pps_bt.planning.tabletop_scene`.
        """
        arm = np.array([-0.41, 1.38, 0.2, 1.6, 0.0, 0.0, 0.0])
        q = np.concatenate([np.zeros(3), arm]) if self.with_torso else arm
        return self.clip(q)

    def _fk(self, q: FloatArray) -> None:
        import pinocchio as pin

        q = np.asarray(q, dtype=float)
        if q.shape != (self.dof,):
            raise ConfigurationError(
                f"joint vector has shape {q.shape}; expected ({self.dof},) for {self.joint_names}"
            )
        self._q_full[self._q_index] = q
        pin.forwardKinematics(self.model, self._data, self._q_full)
        pin.updateFramePlacement(self.model, self._data, self._ee_frame)

    def _read(self) -> dict[str, FloatArray]:
        d = self._data
        ee = d.oMf[self._ee_frame].translation.copy()
        elbow = d.oMi[self._elbow_joint].act(self._p_elbow_in_joint)
        wrist = d.oMi[self._wrist_joint].translation.copy()
        shoulder = d.oMi[self._shoulder_joint].translation.copy()
        return {
            "hand": ee,
            "mp": 0.5 * (elbow + wrist),
            "elbow": np.asarray(elbow),
            "wrist": wrist,
            "shoulder": shoulder,
        }

    def positions(self, q: Sequence[float] | FloatArray) -> dict[str, FloatArray]:
        """Control point positions in the robot root frame [m] at joints ``q`` [rad].

        Returns:
            ``{"hand", "mp", "elbow", "wrist", "shoulder"} -> (3,)``.
        """
        self._fk(np.asarray(q, dtype=float))
        return self._read()

    def hand_jacobian(self, q: Sequence[float] | FloatArray) -> FloatArray:
        """Position Jacobian of the hand point [m/rad], shape (3, dof), root frame axes."""
        import pinocchio as pin

        self._fk(np.asarray(q, dtype=float))
        pin.computeJointJacobians(self.model, self._data, self._q_full)
        J = pin.getFrameJacobian(
            self.model, self._data, self._ee_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return np.asarray(J[:3, self._v_index])

    def _elbow_offset(self) -> FloatArray:
        """Elbow centre in the elbow joint frame: flexion axis point nearest the forearm axis."""
        self._fk(np.zeros(self.dof))
        d = self._data
        m_el = d.oMi[self._elbow_joint]
        m_ps = d.oMi[self._prosup_joint]
        a1 = m_el.rotation @ _axis_of(self.model, self._elbow_joint)
        a2 = m_ps.rotation @ _axis_of(self.model, self._prosup_joint)
        p1, p2 = m_el.translation, m_ps.translation
        # closest point on line 1 (p1 + s a1) to line 2 (p2 + t a2), unit axes
        w = p1 - p2
        b = float(a1 @ a2)
        denom = 1.0 - b * b
        s = (b * float(a2 @ w) - float(a1 @ w)) / denom if denom > 1e-9 else 0.0
        return np.asarray(m_el.actInv(p1 + s * a1))

    def _geometry(self) -> ArmGeometry:
        q = self.home()
        q[-3:] = 0.0  # straight wrist
        p = self.positions(self.clip(q))
        return ArmGeometry(
            ee_to_mp_m=float(np.linalg.norm(p["mp"] - p["hand"])),
            ee_to_elbow_m=float(np.linalg.norm(p["elbow"] - p["hand"])),
            forearm_m=float(np.linalg.norm(p["wrist"] - p["elbow"])),
            upper_arm_m=float(np.linalg.norm(p["elbow"] - p["shoulder"])),
        )


def _axis_of(model: object, joint_id: int) -> FloatArray:
    """Unit rotation axis of a revolute joint, in its own frame."""
    joint = model.joints[joint_id]  # type: ignore[attr-defined]
    short = joint.shortname()
    if short in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return np.asarray(np.eye(3)["XYZ".index(short[-1])], dtype=float)
    axis = np.asarray(joint.extract().axis, dtype=float)
    return np.asarray(axis / np.linalg.norm(axis), dtype=float)


@functools.cache
def control_points(side: Side = "right", with_torso: bool = True) -> ControlPoints:
    """A shared :class:`ControlPoints` for one arm (built once per process)."""
    return ControlPoints(side, with_torso)
