"""The iCub description shipped by the ``icub-models`` package.

Everything here reads the official ``iCubGazeboV2_7`` URDF from site-packages (nothing is
downloaded): its path, its joint limits, the joint groups the controller and planner use,
a pinocchio model for kinematics, and a MuJoCo ``MjSpec`` of the bare robot that the
simulation and mink build on. The robot root frame is the URDF ``root_link`` (iCub
convention: x backwards, y to the robot's right, z up); positions are in metres, angles
in radians.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from pps_bt.errors import ConfigurationError, ModelError

if TYPE_CHECKING:
    import mujoco
    import pinocchio

__all__ = [
    "ROBOT_NAME",
    "ARM_JOINTS",
    "TORSO_JOINTS",
    "NECK_JOINTS",
    "Side",
    "urdf_path",
    "package_root",
    "urdf_text",
    "joint_limits",
    "arm_joint_names",
    "fixed_frame",
    "pinocchio_model",
    "robot_spec",
    "robot_xml",
]

ROBOT_NAME = "iCubGazeboV2_7"

Side = Literal["right", "left"]

TORSO_JOINTS: tuple[str, ...] = ("torso_pitch", "torso_roll", "torso_yaw")
NECK_JOINTS: tuple[str, ...] = ("neck_pitch", "neck_roll", "neck_yaw")
_ARM = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_prosup",
    "wrist_pitch",
    "wrist_yaw",
)
ARM_JOINTS: dict[str, tuple[str, ...]] = {
    "right": tuple(f"r_{j}" for j in _ARM),
    "left": tuple(f"l_{j}" for j in _ARM),
}
LEG_PREFIXES = ("r_hip", "l_hip", "r_knee", "l_knee", "r_ankle", "l_ankle")


def _check_side(side: str) -> Side:
    if side not in ("right", "left"):
        raise ConfigurationError(f"unknown arm side {side!r}: use 'right' or 'left'")
    return side  # type: ignore[return-value]


@functools.cache
def urdf_path() -> Path:
    """Path of ``iCubGazeboV2_7/model.urdf`` inside the installed ``icub-models`` package."""
    try:
        import icub_models
    except ImportError as exc:  # pragma: no cover - install problem
        raise ModelError(
            "the 'icub-models' package is not installed: run `pip install icub-models`"
        ) from exc
    path = Path(icub_models.get_model_file(ROBOT_NAME))
    if not path.is_file():
        raise ModelError(f"icub-models has no {ROBOT_NAME} URDF at {path}: reinstall icub-models")
    return path


def package_root() -> Path:
    """The directory that ``package://iCub/`` URIs in the URDF point to."""
    return urdf_path().parents[2]


@functools.cache
def urdf_text(resolve_packages: bool = True) -> str:
    """The URDF as text, with ``package://iCub/`` resolved to absolute paths if asked."""
    text = urdf_path().read_text()
    if resolve_packages:
        text = text.replace("package://iCub/", f"{package_root()}/")
    return text


@functools.cache
def _urdf_tree() -> ET.Element:
    return ET.fromstring(urdf_text(resolve_packages=False))


@functools.cache
def joint_limits() -> dict[str, tuple[float, float]]:
    """Position limits ``name -> (lower, upper)`` [rad] of every revolute joint of the URDF."""
    limits: dict[str, tuple[float, float]] = {}
    for joint in _urdf_tree().iter("joint"):
        if joint.get("type") != "revolute":
            continue
        lim = joint.find("limit")
        if lim is None:
            raise ModelError(f"URDF joint {joint.get('name')} has no <limit>")
        limits[str(joint.get("name"))] = (float(lim.get("lower", 0)), float(lim.get("upper", 0)))
    return limits


def arm_joint_names(side: Side, with_torso: bool = False) -> tuple[str, ...]:
    """Joint names of one arm (shoulder to wrist), with the 3 torso joints first if asked."""
    arm = ARM_JOINTS[_check_side(side)]
    return (TORSO_JOINTS + arm) if with_torso else arm


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@functools.cache
def _fixed_joints() -> dict[str, tuple[str, np.ndarray]]:
    out: dict[str, tuple[str, np.ndarray]] = {}
    for joint in _urdf_tree().iter("joint"):
        if joint.get("type") != "fixed":
            continue
        parent = joint.find("parent")
        child = joint.find("child")
        origin = joint.find("origin")
        if parent is None or child is None:
            continue
        T = np.eye(4)
        if origin is not None:
            T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
            T[:3, :3] = _rpy_matrix(*[float(v) for v in origin.get("rpy", "0 0 0").split()])
        out[str(child.get("link"))] = (str(parent.get("link")), T)
    return out


def fixed_frame(name: str) -> tuple[str, np.ndarray]:
    """Pose of a URDF link attached by fixed joints, in the nearest moving link's frame.

    Returns ``(link, T_link_frame)``: the name of the first ancestor link that is a child of
    a moving joint (a body in the MuJoCo model) and the (4, 4) homogeneous transform of the
    frame in it [m]. Used for skin taxels, the hand DH frame and the IMU.
    """
    fixed = _fixed_joints()
    if name not in fixed:
        known = sorted(k for k in fixed if "skin" not in k)
        raise ModelError(f"{name!r} is not a fixed frame of the URDF; frames include {known}")
    T = np.eye(4)
    link = name
    while link in fixed:
        parent, T_parent_link = fixed[link]
        T = T_parent_link @ T
        link = parent
    return link, T


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return _quat_mul(_quat_mul(q, np.array([0.0, *v])), q * np.array([1, -1, -1, -1]))[1:]


def _vec(el: ET.Element, attr: str, default: list[float]) -> np.ndarray:
    text = el.get(attr)
    return np.array([float(v) for v in text.split()]) if text else np.array(default, dtype=float)


def _flatten_frames(parent: ET.Element) -> None:
    """Replace every ``<frame>`` under ``parent`` by its children, posed in the parent."""
    for child in list(parent):
        _flatten_frames(child)
    for index, frame in reversed(list(enumerate(parent))):
        if frame.tag != "frame":
            continue
        p_f = _vec(frame, "pos", [0, 0, 0])
        q_f = _vec(frame, "quat", [1, 0, 0, 0])
        parent.remove(frame)
        for offset, child in enumerate(list(frame)):
            p_c = _vec(child, "pos", [0, 0, 0])
            q_c = _vec(child, "quat", [1, 0, 0, 0])
            child.set("pos", " ".join(f"{v:.9g}" for v in p_f + _quat_rotate(q_f, p_c)))
            child.set("quat", " ".join(f"{v:.9g}" for v in _quat_mul(q_f, q_c)))
            parent.insert(index + offset, child)


def robot_xml(freeze_legs: bool = True) -> str:
    """MJCF text of :func:`robot_spec`, loadable by dm_control's ``mjcf`` parser.

    MuJoCo writes ``<frame>`` elements for the fused static links, which ``mjcf`` does not
    know; each is replaced by its children with the frame's pose folded into theirs.
    """
    root = ET.fromstring(robot_spec(freeze_legs=freeze_legs).to_xml())
    _flatten_frames(root)
    return ET.tostring(root, encoding="unicode")


@functools.cache
def pinocchio_model() -> pinocchio.Model:
    """The full iCub as a pinocchio model (fixed base, 32 revolute joints)."""
    import pinocchio as pin

    return pin.buildModelFromUrdf(str(urdf_path()))


def robot_spec(freeze_legs: bool = True, visual_meshes: bool = True) -> mujoco.MjSpec:
    """A MuJoCo spec of the bare iCub imported from the URDF.

    Static links are fused into their moving parents (so MuJoCo bodies are the URDF's moving
    links), the leg joints are removed when ``freeze_legs`` (the robot stands fixed at its
    table) and every mesh is made visual only (``contype = conaffinity = 0``, group 1):
    the robot collides through primitives that :mod:`pps_bt.robot.collision` adds, because
    the imported meshes collide with each other at rest (118 contacts, unstable, slow).
    """
    import mujoco

    header = (
        '<robot name="iCub"><mujoco><compiler strippath="false" discardvisual="false" '
        'fusestatic="true" balanceinertia="true"/></mujoco>'
    )
    text = urdf_text().replace('<robot name="iCub">', header, 1)
    spec = mujoco.MjSpec.from_string(text)
    if freeze_legs:
        for joint in list(spec.joints):
            if joint.name.startswith(LEG_PREFIXES):
                spec.delete(joint)
    seen: set[tuple[str, str, tuple[float, ...]]] = set()
    for geom in list(spec.geoms):
        # The URDF lists each mesh twice (visual and collision): keep one copy.
        key = (geom.parent.name, geom.meshname, tuple(np.round([*geom.pos, *geom.quat], 6)))
        if key in seen:
            spec.delete(geom)
        seen.add(key)
    for geom in spec.geoms:
        geom.contype = 0
        geom.conaffinity = 0
        geom.group = 1
    if not visual_meshes:
        for geom in list(spec.geoms):
            spec.delete(geom)
    limits = joint_limits()
    for joint in spec.joints:
        if joint.name in limits:
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = limits[joint.name]
    return spec
