"""The robot: the iCub model from ``icub-models`` and the backend protocol that drives it.

The iCub's paths, joint groups, limits, kinematics and skin layout, and
:class:`RobotBackend`, the observations and commands everything above the robot uses
(:class:`pps_bt.sim.World` implements it). The bottom layer every other package builds on
(sim, pps, control, planning); it never imports any of them.
"""

from pps_bt.robot.backend import CameraFrame, RobotBackend
from pps_bt.robot.icub import (
    ARM_JOINTS,
    NECK_JOINTS,
    ROBOT_NAME,
    TORSO_JOINTS,
    Side,
    arm_joint_names,
    fixed_frame,
    joint_limits,
    package_root,
    pinocchio_model,
    robot_spec,
    robot_xml,
    urdf_path,
    urdf_text,
)
from pps_bt.robot.skin import (
    FOREARM_TAXEL_IDS,
    PALM_TAXELS_RIGHT_XY,
    BodyPart,
    Taxel,
    all_taxels,
    taxels,
)

__all__ = [
    "ARM_JOINTS",
    "FOREARM_TAXEL_IDS",
    "NECK_JOINTS",
    "PALM_TAXELS_RIGHT_XY",
    "ROBOT_NAME",
    "TORSO_JOINTS",
    "BodyPart",
    "CameraFrame",
    "RobotBackend",
    "Side",
    "Taxel",
    "all_taxels",
    "arm_joint_names",
    "fixed_frame",
    "joint_limits",
    "package_root",
    "pinocchio_model",
    "robot_spec",
    "robot_xml",
    "taxels",
    "urdf_path",
    "urdf_text",
]
