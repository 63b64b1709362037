"""Grasping: superquadric object models fitted to point clouds, and grasp poses on them.

Thesis §4.3.2 (superquadric-lib): :func:`fit_superquadric` turns an object's points into a
:class:`Superquadric` (11 parameters); :func:`grasp_candidates` places either hand on it
(the hand as an ellipsoid on the surface, approach cones, table and obstacle clearance,
reachability) and ranks the poses; :func:`complete_cloud` fills in the hidden side and
the bottom of a one-sided cloud of an object on a table before the fit;
:func:`locate_in_hand` moves the fitted shape onto the points seen of the object once it
is held (where it really sits in the hand). A library: it
imports no simulator, no experiments and no plotting.
"""

from pps_bt.grasping.cloud import CompletedCloud, complete_cloud
from pps_bt.grasping.errors import FitError, GraspingError, PointCloudError
from pps_bt.grasping.grasp_pose import (
    Approach,
    GraspCandidate,
    GraspConfig,
    GraspSet,
    HandModel,
    ObstacleBox,
    default_approaches,
    grasp_candidates,
    shoulder_position,
)
from pps_bt.grasping.in_hand import InHandEstimate, locate_in_hand
from pps_bt.grasping.reach import DistanceReach, Reachable, default_reach
from pps_bt.grasping.superquadric import (
    MIN_POINTS,
    PRIORS,
    ShapePrior,
    Superquadric,
    SuperquadricFit,
    euler_zyz_from_matrix,
    fit_superquadric,
    matrix_from_euler_zyz,
)

__all__ = [
    "MIN_POINTS",
    "PRIORS",
    "Approach",
    "CompletedCloud",
    "DistanceReach",
    "FitError",
    "GraspCandidate",
    "GraspConfig",
    "GraspSet",
    "HandModel",
    "InHandEstimate",
    "ObstacleBox",
    "Reachable",
    "GraspingError",
    "PointCloudError",
    "ShapePrior",
    "Superquadric",
    "SuperquadricFit",
    "complete_cloud",
    "default_approaches",
    "default_reach",
    "euler_zyz_from_matrix",
    "fit_superquadric",
    "grasp_candidates",
    "locate_in_hand",
    "matrix_from_euler_zyz",
    "shoulder_position",
]
