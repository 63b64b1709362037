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
from typing import Any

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
        _add_digit(
            dh,
            f"{s}_{finger}",
            M * np.array([g.finger_base_x, y, -0.5 * g.palm_half[2]]),
            np.array([1.0, 0.0, 0.0]),
            [scale * length for length in g.finger_lengths],
            g.finger_radius,
            flex_axis,
            _FINGER_RANGE,
            common,
            names,
        )
    # The thumb stands out of the palm near the wrist and curls towards the fingertips.
    _add_digit(
        dh,
        f"{s}_thumb",
        M * np.array(g.thumb_base),
        M * np.array([-0.25, 0.0, 1.0]) / np.hypot(0.25, 1.0),
        list(g.thumb_lengths),
        g.thumb_radius,
        thumb_axis,
        _THUMB_RANGE,
        common,
        names,
    )
    return names


def _add_digit(
    base: mjcf.Element,
    name: str,
    p_base: np.ndarray,
    direction: np.ndarray,
    lengths: list[float],
    radius: float,
    axis: np.ndarray,
    joint_range: tuple[float, float],
    geom_attrs: dict[str, Any],
    names: dict[str, list[str]],
) -> None:
    """A chain of capsule phalanges along ``direction`` with one hinge each, all flexed by
    one position actuator on a fixed tendon summing the hinge angles [rad]."""
    mjcf_root = base.root
    tendon = mjcf_root.tendon.add("fixed", name=f"{name}_tendon")
    parent, pos = base, p_base
    for k, length in enumerate(lengths):
        body = parent.add("body", name=f"{name}_{k}", pos=pos)
        joint = body.add(
            "joint",
            name=f"{name}_{k}",
            type="hinge",
            axis=axis,
            range=joint_range,
            limited=True,
            damping=0.004,
            armature=2e-4,
            stiffness=0.01,
        )
        geom = body.add(
            "geom",
            name=f"{name}_{k}",
            type="capsule",
            fromto=(0, 0, 0, *(length * direction)),
            size=(radius,),
            **geom_attrs,
        )
        tendon.add("joint", joint=joint, coef=1.0)
        names["joints"].append(joint.name)
        names["geoms"].append(geom.name)
        parent, pos = body, length * direction
    act = mjcf_root.actuator.add(
        "position",
        name=name,
        tendon=tendon,
        kp=_TENDON_KP,
        forcerange=(-_TENDON_FORCE, _TENDON_FORCE),
        forcelimited=True,
        ctrlrange=(len(lengths) * joint_range[0], len(lengths) * joint_range[1]),
        ctrllimited=True,
    )
    names["actuators"].append(act.name)


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q
