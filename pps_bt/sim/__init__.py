"""The simulated handover world in dm_control/MuJoCo.

``World(WorldConfig(seed=...))`` gives the iCub from ``icub-models`` (articulated hands,
eye cameras, skin), the two tables, a basket, the props of thesis §4.3.3 and a scripted
human partner, with dm_env-style ``reset``/``step`` in simulated time. Motions for the
partner are in :mod:`pps_bt.sim.motion`. Nothing outside ``sim`` imports it except the
CLI, tests and campaigns: trees and controllers see it through a small backend protocol.
"""

from pps_bt.sim import motion
from pps_bt.sim.arena import BASKET, FLOOR_Z, TABLE_TOP_Z, TABLES
from pps_bt.sim.errors import MotionError, SimError, UnknownNameError, UnknownPropError
from pps_bt.sim.props import PROPS, PropSpec
from pps_bt.sim.world import HOME_POSTURE, TOUCH_FULL_SCALE_N, World, WorldConfig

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
