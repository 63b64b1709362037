"""Bags: every run recorded to rosbag2 (MCAP by default), read back, and time travel.

* :class:`BagRecorder` writes joint states, TF, camera images, tree status per tick, OPC
  change events, dialogue lines, PPS activations and controller commands, stamped in sim
  time, with pps-bt's own types (``pps_bt_msgs/msg/*``, the ``.msg`` files of ``msg/``)
  registered in the bag; a killed run leaves a bag that reads up to its last flush.
* :class:`BagReader` iterates messages by topic and time window, decoded with the
  bag's own type definitions; :func:`opc_at` rebuilds what the robot believed at a time,
  :func:`tree_at` the tree's state then.
* :class:`BagPlayback` serves a bag as a :class:`~pps_bt.robot.RobotBackend` (open loop:
  commands are logged, not executed); :func:`replay` runs the recorded trees again over it
  without the simulator and compares the commands and outcomes with the recording.

See ``docs/bags.md``.
"""

from __future__ import annotations

from pps_bt.bags.errors import (
                                BagConfigError,
                                BagError,
                                BagFormatError,
                                BagNotFoundError,
                                UnknownTopicError,
)
from pps_bt.bags.playback import (
                                BagPlayback,
                                OpcFeed,
                                ReplayError,
                                ReplayReport,
                                ReplayResult,
                                replay,
)
from pps_bt.bags.reader import BagMessage, BagReader
from pps_bt.bags.recorder import (
                                BAG_FORMAT,
                                STANDARD_TOPICS,
                                BagRecorder,
                                RecorderConfig,
                                Storage,
                                stamp_ns,
)
from pps_bt.bags.recording_backend import RecordingBackend
from pps_bt.bags.scenario import Scenario, ScenarioError, ScenarioReport, check_bag, load_scenario
from pps_bt.bags.signals import BagSignals, Series, SignalError, UnknownSignalError
from pps_bt.bags.temporal import PropertySyntaxError, parse_property
from pps_bt.bags.time_travel import NodeState, TreeState, opc_at, tree_at
from pps_bt.bags.types import MESSAGE_NAMES, message_definition, msgtype, typestore

__all__ = [
    "BAG_FORMAT", "MESSAGE_NAMES", "STANDARD_TOPICS", "BagConfigError", "BagError",
    "BagFormatError", "BagMessage", "BagNotFoundError", "BagPlayback", "BagReader",
    "BagRecorder", "NodeState", "OpcFeed", "RecorderConfig", "RecordingBackend",
    "ReplayError", "ReplayReport", "ReplayResult", "Storage", "TreeState",
    "UnknownTopicError", "message_definition", "msgtype", "opc_at", "replay", "stamp_ns",
    "tree_at", "typestore",
    # bag regression tests (docs/bag_tests.md)
    "BagSignals", "PropertySyntaxError", "Scenario", "ScenarioError", "ScenarioReport",
    "Series", "SignalError", "UnknownSignalError", "check_bag", "load_scenario",
    "parse_property",
]
