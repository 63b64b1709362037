"""The handover props of thesis §4.3.3: octopus, duck, bottle, ladybug, box.

Simple distinct shapes and colours, sized for the iCub's hand, each a free body with mass
and friction so that grasps can hold or fail. Dimensions are the object's bounding box
[m]; masses [kg] are those of light toys and a half-full small bottle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dm_control import mjcf

from pps_bt.sim.errors import UnknownPropError

__all__ = ["PropSpec", "PROPS", "prop_spec", "build_prop"]


@dataclass(frozen=True)
class PropSpec:
    """What a prop is.

    Attributes:
        name: the prop's name (the label perception should report).
        colour: name of its dominant colour.
        rgba: its colour as RGBA in [0, 1].
        dimensions: bounding box (x, y, z) [m] when upright.
        mass: [kg].
        friction: sliding friction coefficient against rubber-like fingertips.
    """

    name: str
    colour: str
    rgba: tuple[float, float, float, float]
    dimensions: tuple[float, float, float]
    mass: float
    friction: float = 1.0


PROPS: dict[str, PropSpec] = {
    "octopus": PropSpec("octopus", "purple", (0.55, 0.2, 0.7, 1), (0.07, 0.07, 0.075), 0.06),
    "duck": PropSpec("duck", "yellow", (0.95, 0.85, 0.1, 1), (0.08, 0.06, 0.07), 0.05),
    "bottle": PropSpec("bottle", "blue", (0.15, 0.35, 0.85, 1), (0.056, 0.056, 0.18), 0.15),
    "ladybug": PropSpec("ladybug", "red", (0.85, 0.1, 0.1, 1), (0.07, 0.055, 0.04), 0.04),
    "box": PropSpec("box", "green", (0.2, 0.65, 0.25, 1), (0.055, 0.055, 0.08), 0.08),
}


def prop_spec(name: str) -> PropSpec:
    """The spec of a prop by name; raises :class:`UnknownPropError` listing the known ones."""
    try:
        return PROPS[name]
    except KeyError:
        raise UnknownPropError(f"unknown prop {name!r}; known props: {sorted(PROPS)}") from None


def _shape(spec: PropSpec) -> list[dict[str, Any]]:
    """The prop's primitives: name, type, size [m], position in the prop frame [m], and an
    optional colour of their own (details such as the duck's beak)."""
    dx, dy, dz = spec.dimensions
    if spec.name == "octopus":
        legs = [
            dict(
                name=f"leg{k}",
                type="capsule",
                size=(0.009,),
                fromto=(0, 0, -dz * 0.05, x * dx * 0.4, y * dy * 0.4, -dz * 0.38),
            )
            for k, (x, y) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1)))
        ]
        return [
            dict(
                name="head",
                type="ellipsoid",
                size=(dx / 2, dy / 2, dz * 0.32),
                pos=(0, 0, dz * 0.18),
            ),
            *legs,
        ]
    if spec.name == "duck":
        return [
            dict(
                name="torso",
                type="ellipsoid",
                size=(dx / 2, dy / 2, dz * 0.3),
                pos=(0, 0, -dz * 0.2),
            ),
            dict(name="head", type="sphere", size=(dz * 0.22,), pos=(dx * 0.2, 0, dz * 0.28)),
            dict(
                name="beak",
                type="box",
                size=(0.008, 0.006, 0.003),
                pos=(dx * 0.2 + dz * 0.22, 0, dz * 0.26),
                rgba=(0.95, 0.45, 0.05, 1),
            ),
        ]
    if spec.name == "bottle":
        return [
            dict(name="body", type="cylinder", size=(dx / 2, dz * 0.36), pos=(0, 0, -dz * 0.14)),
            dict(name="neck", type="cylinder", size=(dx * 0.22, dz * 0.14), pos=(0, 0, dz * 0.36)),
        ]
    if spec.name == "ladybug":
        return [
            dict(name="shell", type="ellipsoid", size=(dx / 2, dy / 2, dz / 2)),
            dict(
                name="head",
                type="sphere",
                size=(0.012,),
                pos=(dx * 0.45, 0, 0),
                rgba=(0.05, 0.05, 0.05, 1),
            ),
        ]
    return [dict(name="box", type="box", size=(dx / 2, dy / 2, dz / 2))]


def build_prop(spec: PropSpec) -> mjcf.RootElement:
    """The MJCF model of one prop: a body whose frame is the centre of its bounding box.

    The world attaches it with a free joint on the attachment frame (dm_control's way of
    making an attached entity free).
    """
    root = mjcf.RootElement(model=spec.name)
    body = root.worldbody.add("body", name="body")
    for geom in _shape(spec):
        # density 0: the mass and inertia are the prop's own (the inertial below), not the
        # volume of its primitives
        attrs = (
            dict(
                rgba=spec.rgba,
                friction=(spec.friction, 0.01, 0.001),
                condim=6,
                contype=5,
                conaffinity=3,
                group=0,
                density=0.0,
            )
            | geom
        )
        body.add("geom", **attrs)
    dx, dy, dz = spec.dimensions
    body.add(
        "inertial",
        pos=(0, 0, 0),
        mass=spec.mass,
        diaginertia=tuple(
            spec.mass * (a**2 + b**2) / 12 for a, b in ((dy, dz), (dx, dz), (dx, dy))
        ),
    )
    return root
