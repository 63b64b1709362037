"""The reactive controller: reaching with whole-arm avoidance (thesis §3.2.4, §4.2.5, §5.2.4).

Each control period one QP over the arm's joint velocities: the hand tracks its target,
PPS loci and tactile contacts reshape the joint velocity bounds (:class:`PPSLimit`, a
mink limit), other control points stay within tolerance bands (:class:`ToleranceBandLimit`) or are
tracked softly beside the hand (:func:`point_task_rows`),
a minimum-jerk filter smooths the result and an integrator turns it into position-direct
commands. :class:`IpoptStepSolver` solves the same step with IPOPT as the thesis did, for
reference.
"""

from pps_bt.control.control_model import CONTROL_POINTS, chain_dofs, control_model, hand_site
from pps_bt.control.controller import (
    ControlCommand,
    ControllerConfig,
    ControlStatus,
    ReactiveController,
)
from pps_bt.control.errors import (
    ControlError,
    ControllerConfigError,
    TargetError,
    UnknownFrameError,
    UnreachableTargetError,
)
from pps_bt.control.integrator import PositionIntegrator
from pps_bt.control.ipopt_baseline import IpoptOptions, IpoptStepSolver
from pps_bt.control.min_jerk import MinJerkFilter
from pps_bt.control.multi_target import ToleranceBandLimit, point_task_rows
from pps_bt.control.pps_limit import AvoidancePoint, PPSLimit, VelocityBounds
from pps_bt.control.problem import ControlProblem, DaqpSolver, QPBuilder, QPResult
from pps_bt.control.safe_stop import safe_stop_velocity
from pps_bt.control.targets import (
    CartesianPath,
    CircleTrajectory,
    PlannerPathTarget,
    StaticTarget,
    Target,
    TargetSample,
)

__all__ = [
    "CONTROL_POINTS",
    "AvoidancePoint",
    "CartesianPath",
    "CircleTrajectory",
    "ControlCommand",
    "ControlError",
    "ControlProblem",
    "ControlStatus",
    "ControllerConfig",
    "ControllerConfigError",
    "DaqpSolver",
    "IpoptOptions",
    "IpoptStepSolver",
    "MinJerkFilter",
    "PPSLimit",
    "PlannerPathTarget",
    "PositionIntegrator",
    "QPBuilder",
    "QPResult",
    "ReactiveController",
    "StaticTarget",
    "Target",
    "TargetError",
    "TargetSample",
    "ToleranceBandLimit",
    "UnknownFrameError",
    "UnreachableTargetError",
    "VelocityBounds",
    "chain_dofs",
    "control_model",
    "hand_site",
    "point_task_rows",
    "safe_stop_velocity",
]
