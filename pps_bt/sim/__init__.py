"""The simulated handover world in dm_control/MuJoCo.

``World(WorldConfig(seed=...))`` gives the iCub from ``icub-models`` (articulated hands,
eye cameras, skin), the two tables, a basket, the props of thesis §4.3.3 and a scripted
human partner, stepped in simulated time. Motions for the partner are in
:mod:`pps_bt.sim.motion`.

:class:`World` implements :class:`pps_bt.robot.RobotBackend`: controllers, skills,
perception and trees take a backend and see the world only through it (joint positions,
link, hand and camera poses, eye images, skin pressures; joint references, hand closure,
gaze, ``step``). Ground truth (``world.human.parts()``, prop poses, contact forces,
segmentation) and scene staging (props, the skin probe) are sim-only extras, for tests,
evaluation and the oracle. Nothing outside ``sim`` imports it except the CLI, the demo,
the experiments and the tests.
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
