"""Perception: from the robot's eyes and skin to the partner and the objects in the OPC.

Every stage is a plain component with a typed ``process(...)`` call, usable without the
simulator (a bag or a user's camera can drive it). Depth sources answer with a
:class:`DepthMap` (:mod:`pps_bt.perception.depth_map`).
"""

from pps_bt.perception.depth_map import DepthMap, DepthSource

__all__ = ["DepthMap", "DepthSource"]
