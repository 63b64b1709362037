"""The iCub model from ``icub-models``: paths, joint groups, limits, kinematics, skin layout.

The bottom layer every other package builds on (sim, pps, control, planning). It never
imports any of them.
"""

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
