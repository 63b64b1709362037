"""The shared workspace of thesis §4.3 (Fig. 4.3): floor, Table 2, Table 1, basket, lights.

The robot root frame is the world frame (the iCub is attached at the origin, facing -x).
Table 2 stands in front of the robot, within its reach; Table 1 stands on the partner's
side, out of the robot's reach; between them is the shared space where handovers happen.
All dimensions in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

from dm_control import mjcf

__all__ = [
    "FLOOR_Z",
    "TABLE_TOP_Z",
    "TableSpec",
    "TABLES",
    "BASKET",
    "build_arena",
    "EXTERNAL_CAMERAS",
]

FLOOR_Z = -0.732
"""Floor height in the root frame [m]: the soles of the iCub's feet (from the URDF meshes)."""

TABLE_TOP_Z = -0.10
"""Height of both table tops in the root frame [m]: 0.63 m above the floor, a hand's width
below the iCub's waist, as in the thesis setup."""


@dataclass(frozen=True)
class TableSpec:
    """A table: name, top centre (x, y) [m], half extents (x, y) [m]."""

    name: str
    center: tuple[float, float]
    half: tuple[float, float]

    def contains_xy(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies on the table top, at least ``margin`` [m] from its edges."""
        return (
            abs(x - self.center[0]) <= self.half[0] - margin
            and abs(y - self.center[1]) <= self.half[1] - margin
        )


TABLES: dict[str, TableSpec] = {
    "table2": TableSpec("table2", (-0.31, 0.08), (0.15, 0.42)),
    "table1": TableSpec("table1", (-1.05, -0.62), (0.25, 0.22)),
}

BASKET = {"center": (-0.30, 0.36), "half": (0.075, 0.075, 0.04)}
"""Basket on Table 2: centre (x, y) and outer half sizes (x, y, z) [m]."""

CHAIR_XY = (-1.06, 0.0)
"""Where the partner's chair stands, root frame [m] (behind the default partner seat)."""

PROBE_RADIUS = 0.01
"""Radius of the skin probe [m]."""
PROBE_PARK = (3.0, 3.0, 3.0)
"""Where the probe waits when unused, root frame [m]."""

EXTERNAL_CAMERAS: dict[str, dict[str, tuple[float, ...]]] = {
    # name: position and a point it looks at, root frame [m]
    "overview": {"pos": (-0.55, 1.55, 0.55), "target": (-0.55, 0.0, -0.05)},
    "top": {"pos": (-0.6, 0.0, 1.9), "target": (-0.62, 0.0, -0.1)},
    "partner_view": {"pos": (-1.6, 0.3, 0.6), "target": (-0.2, 0.0, 0.0)},
}


def _lookat_xyaxes(pos: tuple[float, ...], target: tuple[float, ...]) -> tuple[float, ...]:
    import numpy as np

    forward = np.asarray(target, dtype=float) - np.asarray(pos, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return (*right, *up)


def build_arena() -> mjcf.RootElement:
    """Floor, lights, the two tables, the basket and the external cameras."""
    root = mjcf.RootElement(model="arena")
    root.option.timestep = 0.002
    root.option.cone = "elliptic"
    root.option.impratio = 5  # stiffer friction cone: grasps slip less numerically
    # Resting props sleep until something touches them: halves the step time of a scene
    # whose objects mostly lie on tables (MuJoCo wakes an island on contact).
    root.option.flag.sleep = "enable"
    root.visual.quality.shadowsize = 0
    root.visual.quality.offsamples = 0  # no multisampling: 3x cheaper eye frames on Mesa
    getattr(root.visual, "global").offwidth = 1280
    getattr(root.visual, "global").offheight = 720
    root.asset.add(
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        width=256,
        height=256,
        rgb1=(0.82, 0.82, 0.80),
        rgb2=(0.72, 0.72, 0.70),
    )
    root.asset.add("material", name="floor", texture="grid", texrepeat=(6, 6))
    world = root.worldbody
    world.add(
        "light",
        name="key",
        pos=(-0.8, 0.6, 2.0),
        dir=(0.3, -0.3, -1.0),
        diffuse=(0.8, 0.8, 0.8),
        castshadow=False,
    )
    world.add(
        "light",
        name="fill",
        pos=(0.5, -1.0, 1.5),
        dir=(-0.3, 0.5, -1.0),
        diffuse=(0.35, 0.35, 0.35),
        castshadow=False,
    )
    world.add(
        "geom",
        name="floor",
        type="plane",
        size=(4, 4, 0.1),
        pos=(0, 0, FLOOR_Z),
        material="floor",
        contype=5,
        conaffinity=3,
    )
    wood = (0.62, 0.47, 0.33, 1)
    for table in TABLES.values():
        cx, cy = table.center
        hx, hy = table.half
        body = world.add("body", name=table.name, pos=(cx, cy, TABLE_TOP_Z))
        body.add(
            "geom",
            name=f"{table.name}_top",
            type="box",
            size=(hx, hy, 0.015),
            pos=(0, 0, -0.015),
            rgba=wood,
            friction=(0.7, 0.01, 0.001),
            contype=5,
            conaffinity=3,
        )
        leg_h = (TABLE_TOP_Z - 0.03 - FLOOR_Z) / 2
        for sx in (-1, 1):
            for sy in (-1, 1):
                body.add(
                    "geom",
                    name=f"{table.name}_leg{sx}{sy}",
                    type="box",
                    size=(0.02, 0.02, leg_h),
                    pos=(sx * (hx - 0.03), sy * (hy - 0.03), -0.03 - leg_h),
                    rgba=(0.4, 0.3, 0.2, 1),
                    contype=5,
                    conaffinity=3,
                )
    # The partner's chair by Table 1 (the partner sits next to it in the thesis setup).
    chair = world.add("body", name="chair", pos=(CHAIR_XY[0], CHAIR_XY[1], FLOOR_Z))
    seat_h = 0.45
    chair.add(
        "geom",
        name="chair_seat",
        type="box",
        size=(0.2, 0.2, 0.02),
        pos=(0, 0, seat_h - 0.02),
        rgba=(0.3, 0.3, 0.32, 1),
        contype=5,
        conaffinity=3,
    )
    chair.add(
        "geom",
        name="chair_back",
        type="box",
        size=(0.02, 0.2, 0.22),
        pos=(-0.2, 0, seat_h + 0.2),
        rgba=(0.3, 0.3, 0.32, 1),
        contype=5,
        conaffinity=3,
    )
    chair.add(
        "geom",
        name="chair_post",
        type="cylinder",
        size=(0.03, (seat_h - 0.04) / 2),
        pos=(0, 0, (seat_h - 0.04) / 2),
        rgba=(0.2, 0.2, 0.2, 1),
        contype=5,
        conaffinity=3,
    )
    bx, by = BASKET["center"]
    hx, hy, hz = BASKET["half"]
    basket = world.add("body", name="basket", pos=(bx, by, TABLE_TOP_Z))
    wicker = (0.55, 0.35, 0.15, 1)
    t = 0.006
    basket.add(
        "geom",
        name="basket_floor",
        type="box",
        size=(hx, hy, t / 2),
        pos=(0, 0, t / 2),
        rgba=wicker,
        contype=5,
        conaffinity=3,
    )
    for name, size, pos in (
        ("basket_wall_px", (t / 2, hy, hz), (hx - t / 2, 0, hz)),
        ("basket_wall_nx", (t / 2, hy, hz), (-hx + t / 2, 0, hz)),
        ("basket_wall_py", (hx, t / 2, hz), (0, hy - t / 2, hz)),
        ("basket_wall_ny", (hx, t / 2, hz), (0, -hy + t / 2, hz)),
    ):
        basket.add(
            "geom", name=name, type="box", size=size, pos=pos, rgba=wicker, contype=5, conaffinity=3
        )
    # A kinematic probe (a 1 cm fingertip) for pressing the skin in tests and experiments;
    # it waits out of the way until World.set_probe moves it.
    probe = world.add("body", name="probe", mocap=True, pos=PROBE_PARK)
    probe.add(
        "geom",
        name="probe",
        type="sphere",
        size=(PROBE_RADIUS,),
        rgba=(0.9, 0.1, 0.9, 1),
        contype=5,
        conaffinity=3,
    )
    for name, cam in EXTERNAL_CAMERAS.items():
        world.add(
            "camera",
            name=name,
            pos=cam["pos"],
            xyaxes=_lookat_xyaxes(cam["pos"], cam["target"]),
            fovy=55,
        )
    return root
