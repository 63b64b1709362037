"""The simulated iCub: the official URDF plus hands, eyes, skin and joint servos.

Built with dm_control's ``mjcf`` from :func:`pps_bt.robot.robot_xml` (``icub-models``,
nothing downloaded). On top of the URDF it adds:

* collision: the convex hulls of the arm, torso and head meshes collide with the world
  but never with each other (self-contacts of the imported meshes are what made the raw
  import unstable and slow); the hands are primitives (:mod:`pps_bt.sim.hand`);
* servos: position actuators on torso, neck and arm joints, the iCub's position-direct
  mode (the controller integrates its velocities into these references), with gravity
  compensation on every link as the robot's low-level controller provides;
* eyes: two 320x240 cameras on the head, 68 mm apart;
* skin: a site and a MuJoCo touch sensor at each of the 58 taxels of
  :mod:`pps_bt.robot.skin` (24 forearm + 5 palm per arm).

Joint, body and site names are the URDF's; inside a composed world they carry the
``icub/`` prefix that dm_control adds when attaching.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import composer, mjcf

from pps_bt.robot import (
    ARM_JOINTS,
    NECK_JOINTS,
    TORSO_JOINTS,
    Taxel,
    all_taxels,
    fixed_frame,
    joint_limits,
    pinocchio_model,
    robot_xml,
)
from pps_bt.sim.hand import build_hand

__all__ = ["EyeCamera", "ICub", "SERVO_GAINS", "EYE_CAMERAS", "TAXEL_SITE_RADIUS"]

# Servo stiffness per joint group [N m / rad] and torque limits [N m]; critically damped
# (dampratio 1). Torques are of the order of the iCub's motors (shoulders ~ 20 N m, wrist
# a few N m); the reflected rotor inertia is modelled as joint armature [kg m^2].
SERVO_GAINS: dict[str, tuple[float, float, float]] = {
    # group: (kp, torque limit, armature)
    "torso": (400.0, 60.0, 0.2),
    "neck": (30.0, 10.0, 0.02),
    "shoulder": (150.0, 25.0, 0.08),
    "elbow": (100.0, 15.0, 0.05),
    "wrist": (25.0, 4.0, 0.01),
}

TAXEL_SITE_RADIUS = {"forearm": 0.02, "hand": 0.011}
"""Radius [m] of the touch-sensing volume around each taxel (forearm taxels stand for 12
physical taxels each, about 4 cm apart; palm ones for a 2 cm patch)."""


@dataclass(frozen=True)
class EyeCamera:
    """An eye camera: name, position in the head link frame [m], image size [px], fovy [deg]."""

    name: str
    p_root_at_zero: tuple[float, float, float]
    width: int = 320
    height: int = 240
    fovy_deg: float = 50.0

    @property
    def focal_px(self) -> float:
        """Focal length [px] of the pinhole model (square pixels)."""
        return 0.5 * self.height / float(np.tan(np.deg2rad(self.fovy_deg) / 2))

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) camera matrix K [px]: principal point at the image centre."""
        f = self.focal_px
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2], [0.0, 0.0, 1.0]])


# Eye positions with the neck at zero, root frame [m]: the iCub's eyes sit 68 mm apart in
# the front of the head (thesis §3.2.2; the head mesh spans z 0.27-0.45 m, front x -0.10).
EYE_CAMERAS: tuple[EyeCamera, ...] = (
    EyeCamera("left_eye", (-0.082, -0.034, 0.352)),
    EyeCamera("right_eye", (-0.082, 0.034, 0.352)),
)

_COLLIDING_LINKS = (
    "chest",
    "head",
    "neck_2",
    "r_shoulder_3",
    "r_elbow_1",
    "r_forearm",
    "l_shoulder_3",
    "l_elbow_1",
    "l_forearm",
    "torso_2",
)


def _group(joint: str) -> str:
    if joint.startswith("torso"):
        return "torso"
    if joint.startswith("neck"):
        return "neck"
    if "shoulder" in joint:
        return "shoulder"
    if "elbow" in joint:
        return "elbow"
    return "wrist"


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


class ICub(composer.Entity):  # type: ignore[misc]  # dm_control is untyped
    """The iCub robot entity (fixed base, legs frozen)."""

    def _build(self, eyes: bool = True, skin: bool = True, hands: bool = True) -> None:
        self._mjcf_root = mjcf.from_xml_string(robot_xml())
        self._mjcf_root.model = "icub"
        root = self._mjcf_root
        for mesh in root.asset.find_all("mesh"):
            mesh.maxhullvert = 48
        for body in root.find_all("body"):
            body.gravcomp = 1.0
            colliding = body.name in _COLLIDING_LINKS
            for geom in body.find_all("geom", immediate_children_only=True):
                if colliding:
                    geom.contype, geom.conaffinity = 2, 4
                    geom.friction = (0.6, 0.01, 0.001)
        self._servoed: list[str] = [
            *TORSO_JOINTS,
            *NECK_JOINTS,
            *ARM_JOINTS["right"],
            *ARM_JOINTS["left"],
        ]
        limits = joint_limits()
        for name in self._servoed:
            kp, torque, armature = SERVO_GAINS[_group(name)]
            joint = root.find("joint", name)
            joint.range = limits[name]  # full precision (the MJCF text keeps 6 digits)
            joint.armature = armature
            joint.damping = 0.5
            root.actuator.add(
                "position",
                name=name,
                joint=joint,
                kp=kp,
                dampratio=1.0,
                forcerange=(-torque, torque),
                forcelimited=True,
                ctrlrange=limits[name],
                ctrllimited=True,
            )
        self._hand_joints: dict[str, list[str]] = {}
        self._hand_actuators: dict[str, list[str]] = {}
        if hands:
            for side in ("right", "left"):
                hand = root.find("body", f"{side[0]}_hand")
                for geom in hand.find_all("geom", immediate_children_only=True):
                    geom.remove()  # the rigid mitten mesh, replaced by the articulated hand
                _, T = fixed_frame(f"{side[0]}_hand_dh_frame")
                made = build_hand(hand, T, side)
                self._hand_joints[side] = made["joints"]
                self._hand_actuators[side] = made["actuators"]
        self._eyes = EYE_CAMERAS if eyes else ()
        if eyes:
            self._add_eyes()
        self._taxels: tuple[Taxel, ...] = all_taxels() if skin else ()
        for taxel in self._taxels:
            body = root.find("body", taxel.link)
            p_body, z = taxel.p_link, taxel.n_link
            if taxel.part == "hand" and hands:
                # A touch sensor counts contacts of its own body: the palm geom lives in the
                # DH-frame child body, so the palm taxels do too.
                _, T = fixed_frame(f"{taxel.side[0]}_hand_dh_frame")
                body = root.find("body", f"{taxel.side[0]}_hand_dh")
                p_body = T[:3, :3].T @ (taxel.p_link - T[:3, 3])
                z = T[:3, :3].T @ z
            x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            x = x / np.linalg.norm(x)
            R = np.column_stack([x, np.cross(z, x), z])
            site = body.add(
                "site",
                name=taxel.name,
                pos=p_body,
                quat=_mat_to_quat(R),
                size=(TAXEL_SITE_RADIUS[taxel.part],),
                rgba=(0.1, 0.8, 0.3, 0.35),
                group=4,
            )
            root.sensor.add("touch", name=taxel.name, site=site)

    def _add_eyes(self) -> None:
        import pinocchio as pin

        model = pinocchio_model()
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        T_root_head = data.oMf[model.getFrameId("head")]
        R_root_head = np.asarray(T_root_head.rotation)
        p_root_head = np.asarray(T_root_head.translation)
        # MuJoCo cameras look along -z with +y up: look along -x (forward), up +z, right +y.
        R_root_cam = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        head_body = self._mjcf_root.find("body", "head")
        for eye in self._eyes:
            p_head = R_root_head.T @ (np.array(eye.p_root_at_zero) - p_root_head)
            quat = _mat_to_quat(R_root_head.T @ R_root_cam)
            head_body.add("camera", name=eye.name, pos=p_head, quat=quat, fovy=eye.fovy_deg)

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        """The robot's MJCF root element."""
        return self._mjcf_root

    @property
    def servoed_joints(self) -> tuple[str, ...]:
        """Torso, neck and arm joints driven by position servos (URDF names)."""
        return tuple(self._servoed)

    @property
    def hand_joints(self) -> dict[str, tuple[str, ...]]:
        """Finger and thumb joint names per side."""
        return {k: tuple(v) for k, v in self._hand_joints.items()}

    @property
    def hand_actuators(self) -> dict[str, tuple[str, ...]]:
        """Finger tendon actuators per side, thumb last (targets: sum of flexion angles [rad])."""
        return {k: tuple(v) for k, v in self._hand_actuators.items()}

    @property
    def eyes(self) -> tuple[EyeCamera, ...]:
        """The eye cameras."""
        return self._eyes

    @property
    def taxels(self) -> tuple[Taxel, ...]:
        """The skin taxels carrying a touch sensor (58 with skin on)."""
        return self._taxels
