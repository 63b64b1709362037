"""The simulated handover world in dm_control/MuJoCo.

``World(WorldConfig(seed=...))`` gives the iCub from ``icub-models`` (articulated hands,
eye cameras, skin), the two tables, a basket, the props of thesis §4.3.3 and a scripted
human partner, with dm_env-style ``reset``/``step`` in simulated time. Motions for the
partner are in :mod:`pps_bt.sim.motion`. Nothing outside ``sim`` imports it except the
CLI, tests and campaigns: trees and controllers see it through a small backend protocol.
"""

import os

# Headless by default: dm_control picks its GL backend when first imported, and without a
# display GLFW only warns and fails. An explicit MUJOCO_GL from the user wins.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from pps_bt.sim import motion  # noqa: E402
from pps_bt.sim.arena import BASKET, FLOOR_Z, TABLE_TOP_Z, TABLES  # noqa: E402
from pps_bt.sim.errors import MotionError, SimError, UnknownNameError, UnknownPropError  # noqa: E402
from pps_bt.sim.props import PROPS, PropSpec  # noqa: E402
from pps_bt.sim.world import HOME_POSTURE, TOUCH_FULL_SCALE_N, World, WorldConfig  # noqa: E402

__all__ = [
    "BASKET",
    "FLOOR_Z",
    "HOME_POSTURE",
    "PROPS",
    "TABLES",
    "TABLE_TOP_Z",
    "TOUCH_FULL_SCALE_N",
    "MotionError",
    "PropSpec",
    "SimError",
    "UnknownNameError",
    "UnknownPropError",
    "World",
    "WorldConfig",
    "motion",
]
