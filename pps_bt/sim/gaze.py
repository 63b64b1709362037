"""Neck angles that point the simulated iCub's eyes at a point.

The eyes are fixed in the head, 68 mm apart with parallel optical axes, so "looking at"
a point means turning the neck until the *cyclopean* axis (through the midpoint of the
eyes, parallel to both optical axes) passes through it. :class:`GazeSolver` does this on
the robot's pinocchio model reduced to the torso and neck: with the torso where it is and
the neck roll at 0, a few Gauss-Newton steps on neck pitch and yaw drive the point's
angular offset from the axis to zero, projected on the joint limits. Warm-started from
the previous solution, as :meth:`pps_bt.sim.World.set_gaze` does every control period, it
converges in one or two.
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np

from pps_bt.robot import NECK_JOINTS, TORSO_JOINTS, joint_limits, pinocchio_model

__all__ = ["GazeSolver"]

# A MuJoCo camera looks along its -z with +y up; the OpenCV frame looks along +z, y down.
MJ_TO_CV = np.diag([1.0, -1.0, -1.0])

_TOL_RAD = 1e-5  # angular offset of the point from the axis at which the solve stops
_STEP_RAD = 1e-5  # finite-difference step of the Jacobian
_ITERATIONS = 8


class GazeSolver:
    """Neck references for a fixation point (see the module docstring).

    Args:
        model: the world's MuJoCo model (the eye cameras sit in the ``icub/head`` body).
        eye_cameras: ``eye name -> MuJoCo camera id``; the cyclopean eye is their mean.
    """

    def __init__(self, model: mujoco.MjModel, eye_cameras: Mapping[str, int]) -> None:
        import pinocchio as pin

        self._pin = pin
        full = pinocchio_model()
        # The head hangs from the torso and neck joints only: lock the others (arms, legs).
        keep = set(TORSO_JOINTS + NECK_JOINTS)
        locked = [j for j in range(1, full.njoints) if full.names[j] not in keep]
        self._model = pin.buildReducedModel(full, locked, pin.neutral(full))
        self._data = self._model.createData()
        self._head = self._model.getFrameId("head")
        self._q = pin.neutral(self._model)
        idx = {n: int(self._model.idx_qs[self._model.getJointId(n)]) for n in keep}
        self._torso = np.array([idx[j] for j in TORSO_JOINTS])
        self._neck = np.array([idx[j] for j in NECK_JOINTS])
        limits = joint_limits()
        self._lo = np.array([limits[j][0] for j in NECK_JOINTS])
        self._hi = np.array([limits[j][1] for j in NECK_JOINTS])
        head = model.body("icub/head").id
        p_head, R_head = [], []
        for cam in eye_cameras.values():
            if model.cam_bodyid[cam] != head:
                raise ValueError(f"camera {model.camera(cam).name} is not on the head")
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.cam_quat[cam])
            p_head.append(np.array(model.cam_pos[cam]))
            R_head.append(R.reshape(3, 3) @ MJ_TO_CV)
        self.p_head_eye = np.mean(p_head, axis=0)
        """(3,) the cyclopean eye in the head frame [m]."""
        self.R_head_eye = R_head[0]
        """(3, 3) its OpenCV-convention orientation in the head frame (the eyes share it)."""

    def _offset(self, p_root: np.ndarray, neck: np.ndarray) -> np.ndarray:
        """(2,) horizontal and vertical angle of ``p_root`` off the cyclopean axis [rad]."""
        self._q[self._neck] = neck
        self._pin.forwardKinematics(self._model, self._data, self._q)
        T = self._pin.updateFramePlacement(self._model, self._data, self._head)
        R_root_head = np.asarray(T.rotation)
        p_head = R_root_head.T @ (p_root - np.asarray(T.translation))
        x, y, z = self.R_head_eye.T @ (p_head - self.p_head_eye)
        return np.array([np.arctan2(x, z), np.arctan2(y, z)])

    def solve(self, p_root: np.ndarray, q_torso: np.ndarray, neck0: np.ndarray) -> np.ndarray:
        """Neck (pitch, roll, yaw) [rad] that looks at ``p_root`` [m], within the limits.

        Args:
            p_root: (3,) fixation point in the root frame [m].
            q_torso: (3,) torso pitch, roll, yaw [rad] (the head moves with them).
            neck0: (3,) neck angles to start from [rad] (the current references).
        """
        self._q[self._torso] = q_torso
        neck: np.ndarray = np.clip(np.asarray(neck0, dtype=float), self._lo, self._hi)
        neck[1] = 0.0  # roll: keep the horizon level
        # Yaw moves the point across the image, pitch along it: joint k of ``free``
        # answers for offset k, so a joint pinned at a limit gives up its offset.
        free = np.array([2, 0])
        e = self._offset(p_root, neck)
        for _ in range(_ITERATIONS):
            if np.abs(e).max() < _TOL_RAD:
                break
            J = np.empty((2, 2))
            for k, j in enumerate(free):
                dq = neck.copy()
                dq[j] += _STEP_RAD
                J[:, k] = (self._offset(p_root, dq) - e) / _STEP_RAD
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            if abs(det) < 1e-9:
                break
            step = np.array([J[1, 1] * -e[0] - J[0, 1] * -e[1],
                             J[0, 0] * -e[1] - J[1, 0] * -e[0]]) / det
            pinned = ((neck[free] <= self._lo[free]) & (step < 0)) | (
                (neck[free] >= self._hi[free]) & (step > 0))
            if pinned.all():
                break
            if pinned.any():
                k = int(np.flatnonzero(~pinned)[0])
                step = np.zeros(2)
                step[k] = -e[k] / J[k, k] if abs(J[k, k]) > 1e-9 else 0.0
            before = neck[free]
            neck[free] = np.clip(before + np.clip(step, -0.5, 0.5), self._lo[free],
                                 self._hi[free])
            if np.abs(neck[free] - before).max() < _TOL_RAD:
                break  # no more progress: pinned at the limits
            e = self._offset(p_root, neck)
        return neck
