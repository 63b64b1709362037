"""Articulated hands for the iCub: palm, four fingers and an opposing thumb.

The URDF's hand is one rigid mesh (a mitten with straight fingers), which cannot grasp.
Each hand is rebuilt here from primitives in the hand DH frame (``{r,l}_hand_dh_frame``):
fingers point along +x, the thumb sits at the proximal edge of the palm, the palm surface
is the DH z = 0 plane where the palm taxels sit. The left hand is the right one mirrored
through that plane (its palm faces -z of its DH frame).

Each finger has three flexion hinges driven by one position actuator on a fixed tendon
(the sum of its joint angles), so the phalanges wrap around an object of any shape, like
the iCub's coupled distal joints. Actuator forces are limited: a grasp holds or slips by
friction, not by a weld. Sizes follow the iCub hand (palm about 7 x 6 cm, fingers about
6 cm); masses come from a density of plastic and aluminium (about 1500 kg/m^3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import mjcf

from pps_bt.robot import Side

__all__ = ["FINGERS", "HandGeometry", "build_hand"]

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")


@dataclass(frozen=True)
class HandGeometry:
    """Dimensions of the primitive hand [m] (defaults close to the iCub's)."""

    palm_center: tuple[float, float, float] = (-0.014, 0.0, -0.0115)
    palm_half: tuple[float, float, float] = (0.034, 0.031, 0.0115)
    finger_base_x: float = 0.022
    finger_y: tuple[float, float, float, float] = (0.0215, 0.0072, -0.0072, -0.0215)
    finger_lengths: tuple[float, float, float] = (0.026, 0.021, 0.017)
    finger_radius: float = 0.0068
    thumb_base: tuple[float, float, float] = (-0.040, -0.016, 0.002)
    thumb_lengths: tuple[float, float] = (0.030, 0.026)
    thumb_radius: float = 0.0085
    friction: tuple[float, float, float] = (1.2, 0.02, 0.002)
    density: float = 1500.0


# Rubber-like fingertip friction, torsional and rolling terms for condim 6 (iCub fingertips
# are silicone covered). Servo gains: the tendon actuator gives about 0.35 N m of flexion
# torque at most, i.e. a few newtons at the fingertip, like the iCub's finger motors.
_TENDON_KP = 0.6
_TENDON_FORCE = 0.35
_FINGER_RANGE = (0.0, 1.6)
_THUMB_RANGE = (-0.6, 1.5)


def _mirror(side: Side) -> np.ndarray:
    return np.array([1.0, 1.0, 1.0 if side == "right" else -1.0])


def build_hand(
    hand_body: mjcf.Element,
    T_link_dh: np.ndarray,
    side: Side,
    geometry: HandGeometry | None = None,
    rgba: tuple[float, ...] = (0.2, 0.2, 0.22, 1),
) -> dict[str, list[str]]:
    """Add palm, fingers, thumb, tendons and actuators under ``hand_body``.

    Args:
        hand_body: the ``{r,l}_hand`` body element of the robot's MJCF.
        T_link_dh: (4, 4) pose of the hand DH frame in the hand link frame.
        side: which hand (sets the mirror and the name prefix).
        geometry: dimensions; defaults to :class:`HandGeometry`.
        rgba: colour of the hand's geoms.

    Returns:
        ``{"joints": [...], "actuators": [...], "geoms": [...]}`` names added (unprefixed).
    """
    g = geometry or HandGeometry()
    s = side[0]
    M = _mirror(side)
    # A hinge axis is a pseudo-vector: under the mirror M it maps to det(M) * M @ a.
    flex_axis = np.linalg.det(np.diag(M)) * (M * np.array([0.0, -1.0, 0.0]))
    thumb_axis = np.linalg.det(np.diag(M)) * (M * np.array([0.0, 1.0, 0.0]))
    mjcf_root = hand_body.root
    quat = _mat_to_quat(T_link_dh[:3, :3])
    dh = hand_body.add("body", name=f"{s}_hand_dh", pos=T_link_dh[:3, 3], quat=quat)
    common = dict(
        contype=2,
        conaffinity=4,
        condim=6,
        friction=g.friction,
        rgba=rgba,
        density=g.density,
        group=0,
        solref=(0.004, 1.0),
    )
    names: dict[str, list[str]] = {"joints": [], "actuators": [], "geoms": []}
    palm = dh.add(
        "geom",
        name=f"{s}_palm",
        type="box",
        pos=M * np.array(g.palm_center),
        size=g.palm_half,
        **common,
    )
    names["geoms"].append(palm.name)
    for finger, y in zip(FINGERS[1:], g.finger_y, strict=True):
        scale = 0.85 if finger == "little" else 1.0
        parent = dh
        pos = M * np.array([g.finger_base_x, y, -0.5 * g.palm_half[2]])
        tendon = mjcf_root.tendon.add("fixed", name=f"{s}_{finger}_tendon")
        for k, length in enumerate(g.finger_lengths):
            body = parent.add("body", name=f"{s}_{finger}_{k}", pos=pos)
            joint = body.add(
                "joint",
                name=f"{s}_{finger}_{k}",
                type="hinge",
                axis=flex_axis,
                range=_FINGER_RANGE,
                limited=True,
                damping=0.004,
                armature=2e-4,
                stiffness=0.01,
            )
            geom = body.add(
                "geom",
                name=f"{s}_{finger}_{k}",
                type="capsule",
                fromto=(0, 0, 0, scale * length, 0, 0),
                size=(g.finger_radius,),
                **common,
            )
            tendon.add("joint", joint=joint, coef=1.0)
            names["joints"].append(joint.name)
            names["geoms"].append(geom.name)
            parent = body
            pos = np.array([scale * length, 0.0, 0.0])
        act = mjcf_root.actuator.add(
            "position",
            name=f"{s}_{finger}",
            tendon=tendon,
            kp=_TENDON_KP,
            forcerange=(-_TENDON_FORCE, _TENDON_FORCE),
            forcelimited=True,
            ctrlrange=(0.0, 3 * _FINGER_RANGE[1]),
            ctrllimited=True,
        )
        names["actuators"].append(act.name)
    # The thumb stands out of the palm near the wrist and curls towards the fingertips.
    direction = M * np.array([-0.25, 0.0, 1.0]) / np.hypot(0.25, 1.0)
    parent = dh
    pos = M * np.array(g.thumb_base)
    tendon = mjcf_root.tendon.add("fixed", name=f"{s}_thumb_tendon")
    for k, length in enumerate(g.thumb_lengths):
        body = parent.add("body", name=f"{s}_thumb_{k}", pos=pos)
        joint = body.add(
            "joint",
            name=f"{s}_thumb_{k}",
            type="hinge",
            axis=thumb_axis,
            range=_THUMB_RANGE,
            limited=True,
            damping=0.004,
            armature=2e-4,
            stiffness=0.01,
        )
        geom = body.add(
            "geom",
            name=f"{s}_thumb_{k}",
            type="capsule",
            fromto=(0, 0, 0, *(length * direction)),
            size=(g.thumb_radius,),
            **common,
        )
        tendon.add("joint", joint=joint, coef=1.0)
        names["joints"].append(joint.name)
        names["geoms"].append(geom.name)
        parent = body
        pos = length * direction
    act = mjcf_root.actuator.add(
        "position",
        name=f"{s}_thumb",
        tendon=tendon,
        kp=_TENDON_KP,
        forcerange=(-_TENDON_FORCE, _TENDON_FORCE),
        forcelimited=True,
        ctrlrange=(2 * _THUMB_RANGE[0], 2 * _THUMB_RANGE[1]),
        ctrllimited=True,
    )
    names["actuators"].append(act.name)
    return names


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q
