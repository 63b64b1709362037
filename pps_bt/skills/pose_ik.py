"""Can the hand take this pose? A 6-D inverse kinematics check on the controller's model.

The grasp search's default reach test bounds hand *positions* only; a grasp needs the
orientation too, and the iCub's wrist cannot turn its palm every way everywhere. A
:class:`PoseIK` runs damped least squares (mink, DAQP) on
:func:`pps_bt.control.control_model.control_model` from a seed posture, within the joint
limits, for the torso and one arm, and says how close the hand gets.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pps_bt.robot import Side, arm_joint_names

__all__ = ["IKResult", "PoseIK"]


@dataclass(frozen=True)
class IKResult:
    """How close the hand got.

    Attributes:
        position_error_m: hand position error at the end [m].
        orientation_error_rad: hand orientation error at the end [rad].
        q: the joint positions reached ``name -> [rad]`` (torso and arm).
        forearm_m: (2, 3) the forearm's axis at the end, elbow end then wrist end, root
            frame [m] (the ``*_forearm`` and ``*_wrist_1`` bodies of the model), or None.
    """

    position_error_m: float
    orientation_error_rad: float
    q: Mapping[str, float]
    forearm_m: np.ndarray | None = None

    def within(self, position_m: float, orientation_rad: float) -> bool:
        """Both errors within the tolerances [m], [rad]."""
        return self.position_error_m <= position_m and self.orientation_error_rad <= orientation_rad


class PoseIK:
    """6-D IK for one arm (with the torso unless ``with_torso`` is False).

    Args:
        side: the arm.
        with_torso: let the torso move too.
        iterations: solver steps (each 20 ms of motion) [count].
    """

    def __init__(self, side: Side, with_torso: bool = True, iterations: int = 80) -> None:
        import mink

        from pps_bt.control.control_model import control_model, hand_site

        self.side = side
        self.iterations = iterations
        self.model = model = control_model()
        self._config = mink.Configuration(model)
        self._task = mink.FrameTask(hand_site(side), "site", position_cost=1.0,
                                    orientation_cost=0.5, lm_damping=1e-3)
        self.joint_names = arm_joint_names(side, with_torso=with_torso)
        free = [model.joint(j).name for j in range(model.njnt)
                if model.joint(j).name not in self.joint_names]
        self._frozen = [mink.DofFreezingTask(
            model, dof_indices=[int(model.jnt_dofadr[model.joint(n).id]) for n in free])]
        self._limits = [mink.ConfigurationLimit(model)]

    def solve(self, T_root_hand: np.ndarray, q_seed: Mapping[str, float]) -> IKResult:
        """Run the IK towards ``T_root_hand`` (4, 4) [m] from ``q_seed`` (name -> rad)."""
        import mink

        model = self.model
        q = self._config.q.copy()
        for j in range(model.njnt):
            name = model.joint(j).name
            adr = model.jnt_qposadr[j]
            if name in q_seed:
                q[adr] = q_seed[name]
            if model.jnt_limited[j]:
                q[adr] = np.clip(q[adr], *model.jnt_range[j])
        self._config.update(q)
        T = np.asarray(T_root_hand, dtype=float)
        self._task.set_target(mink.SE3.from_matrix(T))
        for _ in range(self.iterations):
            v = mink.solve_ik(self._config, [self._task], 0.02, "daqp", damping=1e-3,
                              limits=self._limits, constraints=self._frozen)
            self._config.integrate_inplace(v, 0.02)
        err = self._task.compute_error(self._config)
        q_out = {model.joint(j).name: float(self._config.q[model.jnt_qposadr[j]])
                 for j in range(model.njnt) if model.joint(j).name in self.joint_names}
        p = "r_" if self.side == "right" else "l_"
        data = self._config.data
        forearm = np.array([data.xpos[model.body(f"{p}forearm").id],
                            data.xpos[model.body(f"{p}wrist_1").id]], dtype=float)
        forearm.flags.writeable = False
        return IKResult(float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:])), q_out,
                        forearm)
