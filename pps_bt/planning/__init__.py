"""Planning: the multiple-Cartesian-point planner of §5.2.3 on OMPL, and C-space baselines.

Scenes of box obstacles (:class:`Scene`, :func:`tabletop_scene`, :func:`scene_from_objects`),
the reachable space of hand and forearm midpoint (:func:`estimate_workspace`), OMPL's RRT*
for one point (:class:`PointRRTStar`), Algorithm 3 for hand, forearm midpoint and elbow
(:class:`MultiPointPlanner`), timed references for the controller's multiple-target mode
(:func:`trajectory_from_plan`, :class:`CartesianTrajectory`), and OMPL's RRT*, PRM* and
RRTConnect over the 10 torso and arm joints (:class:`CSpacePlanner`). All positions are in
the robot root frame, in metres.
"""

from pps_bt.planning.control_points import (
    CONTROL_POINTS,
    ArmGeometry,
    ControlPoints,
    control_points,
)
from pps_bt.planning.cost import path_cost
from pps_bt.planning.cspace import CSPACE_PLANNERS, CSpacePlan, CSpacePlanner
from pps_bt.planning.errors import PlanningError, SceneError, UnknownPlannerError, WorkspaceError
from pps_bt.planning.multipoint_planner import MultiPointConfig, MultiPointPlan, MultiPointPlanner
from pps_bt.planning.ompl_rrtstar import (
    PointPath,
    PointPlanResult,
    PointProblem,
    PointRRTStar,
    seed_ompl,
)
from pps_bt.planning.scene import (
    GOAL_BOX_SIZE_M,
    Box,
    Scene,
    TabletopConfig,
    clip_goal_box,
    scene_from_objects,
    segment_hits_aabb,
    tabletop_scene,
)
from pps_bt.planning.status import PlanStatus
from pps_bt.planning.supervisor import CartesianTrajectory, trajectory_from_plan
from pps_bt.planning.workspace import Workspace, cache_dir, estimate_workspace, load_workspace

__all__ = [
    "CONTROL_POINTS",
    "CSPACE_PLANNERS",
    "GOAL_BOX_SIZE_M",
    "ArmGeometry",
    "Box",
    "CSpacePlan",
    "CSpacePlanner",
    "CartesianTrajectory",
    "ControlPoints",
    "MultiPointConfig",
    "MultiPointPlan",
    "MultiPointPlanner",
    "PlanStatus",
    "PlanningError",
    "PointPath",
    "PointPlanResult",
    "PointProblem",
    "PointRRTStar",
    "Scene",
    "SceneError",
    "TabletopConfig",
    "UnknownPlannerError",
    "Workspace",
    "WorkspaceError",
    "cache_dir",
    "clip_goal_box",
    "control_points",
    "estimate_workspace",
    "load_workspace",
    "path_cost",
    "scene_from_objects",
    "seed_ompl",
    "segment_hits_aabb",
    "tabletop_scene",
    "trajectory_from_plan",
]
