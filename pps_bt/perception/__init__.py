"""Perception: from the robot's eyes and skin to the partner and the objects in the OPC.

Every stage is a plain component with a typed ``process(...)`` call, usable without the
simulator (a bag or a user's camera can drive it). Depth sources answer with a
:class:`DepthMap` (:mod:`pps_bt.perception.depth_map`).
"""

from pps_bt.perception.depth_map import DepthMap, DepthSource
from pps_bt.perception.keypoints import (
    KEYPOINT_NAMES,
    KeypointDetector,
    Keypoints2D,
    ProjectedKeypoints,
    ProjectionNoise,
    image_fault,
)
from pps_bt.perception.node import NodeConfig, PerceptionNode, PerceptionStage, VisionInputs
from pps_bt.perception.object_tracker import (
    AreaMap,
    AreaRegion,
    ObjectFrame,
    ObjectStage,
    ObjectTracker,
    TrackedObject,
    TrackerConfig,
)
from pps_bt.perception.objects import (
    Box,
    Capsule,
    HandKeypoint,
    InHandConfig,
    InHandExtractor,
    ObjectObservation,
    Plane,
    TableConfig,
    TableObjectExtractor,
    TableRegion,
    TableScene,
    fit_plane_ransac,
)
from pps_bt.perception.opc_writer import SkeletonWriter
from pps_bt.perception.oracle import OracleConfig, OracleSkeletons, RendererDepth
from pps_bt.perception.recognition import (
    UNKNOWN,
    CatalogueRecogniser,
    KnownObject,
    Recogniser,
    Recognition,
    colour_name,
)
from pps_bt.perception.rgbd import DepthCamera, DepthCameraConfig
from pps_bt.perception.skeleton import (
    BoneLimit,
    KeypointSkeletons,
    Skeleton3D,
    SkeletonConfig,
    SkeletonLifter,
    SkeletonSource,
    lift,
)
from pps_bt.perception.stereo import StereoConfig, StereoDepth
from pps_bt.perception.touch import ContactEvent, TouchDetector, TouchFrame, TouchStage

__all__ = [
    "DepthMap",
    "DepthSource",
    # depth (part A)
    "DepthCamera",
    "DepthCameraConfig",
    "StereoConfig",
    "StereoDepth",
    # people (part B)
    "KEYPOINT_NAMES",
    "BoneLimit",
    "KeypointDetector",
    "KeypointSkeletons",
    "Keypoints2D",
    "NodeConfig",
    "OracleConfig",
    "OracleSkeletons",
    "PerceptionNode",
    "PerceptionStage",
    "ProjectedKeypoints",
    "ProjectionNoise",
    "RendererDepth",
    "Skeleton3D",
    "SkeletonConfig",
    "SkeletonLifter",
    "SkeletonSource",
    "SkeletonWriter",
    "VisionInputs",
    "image_fault",
    "lift",
    # objects and touch (part C)
    "UNKNOWN",
    "AreaMap",
    "AreaRegion",
    "Box",
    "Capsule",
    "CatalogueRecogniser",
    "ContactEvent",
    "HandKeypoint",
    "InHandConfig",
    "InHandExtractor",
    "KnownObject",
    "ObjectFrame",
    "ObjectObservation",
    "ObjectStage",
    "ObjectTracker",
    "Plane",
    "Recogniser",
    "Recognition",
    "TableConfig",
    "TableObjectExtractor",
    "TableRegion",
    "TableScene",
    "TouchDetector",
    "TouchFrame",
    "TouchStage",
    "TrackedObject",
    "TrackerConfig",
    "colour_name",
    "fit_plane_ransac",
]
