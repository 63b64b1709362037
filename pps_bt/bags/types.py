"""pps-bt's own ROS 2 message types (``pps_bt_msgs/msg/*``) and the typestore that knows them.

The definitions are the ``.msg`` files of ``pps_bt/bags/msg/``; they are registered on top
of the ROS 2 Humble standard types (``std_msgs``, ``sensor_msgs``, ``geometry_msgs``,
``tf2_msgs``, ``visualization_msgs``), so a bag carries the full definition of every type
it holds and any ROS 2 tool (or a fresh ``rosbags`` typestore) can decode it.
"""

from __future__ import annotations

from functools import cache
from importlib import resources

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

__all__ = ["PACKAGE", "MESSAGE_NAMES", "message_definition", "typestore", "msgtype"]

PACKAGE = "pps_bt_msgs"
"""The ROS package name of pps-bt's message types."""

MESSAGE_NAMES = ("TreeStatus", "OpcEvent", "DialogueLine", "PPSActivation", "ControlCommand",
                 "SkinPressures", "BodyParts", "ObjectStates", "TaskStart", "HandClosure",
                 "SimClock")
"""pps-bt's message types, as named by their ``.msg`` files."""


def msgtype(name: str) -> str:
    """The full ROS 2 type name of one of :data:`MESSAGE_NAMES` (``pps_bt_msgs/msg/X``)."""
    return f"{PACKAGE}/msg/{name}"


def message_definition(name: str) -> str:
    """The text of ``msg/<name>.msg`` (one of :data:`MESSAGE_NAMES`)."""
    return resources.files("pps_bt.bags").joinpath("msg").joinpath(f"{name}.msg").read_text("utf-8")


@cache
def typestore() -> Typestore:
    """The ROS 2 Humble typestore with pps-bt's types registered (built once, shared)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name in MESSAGE_NAMES:
        types.update(get_types_from_msg(message_definition(name), msgtype(name)))
    store.register(types)
    return store
