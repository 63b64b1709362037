"""The bag recorder: one rosbag2 bag (MCAP by default) per run, stamped in sim time.

What goes where (every topic is optional: a topic appears in the bag once something is
written to it):

=========================  ==================================  =============================
topic                      type                                written by
=========================  ==================================  =============================
``/joint_states``          ``sensor_msgs/msg/JointState``      :meth:`BagRecorder.on_period`
``/tf``                    ``tf2_msgs/msg/TFMessage``          :meth:`~BagRecorder.on_period`
                                                               (links, cameras; parent
                                                               ``root_link``)
``/<camera>/image_raw``    ``sensor_msgs/msg/Image`` (rgb8)    :meth:`~BagRecorder.on_period`
``/<camera>/camera_info``  ``sensor_msgs/msg/CameraInfo``      (only when ``camera_hz`` > 0)
``/tree/status``           ``pps_bt_msgs/msg/TreeStatus``      :meth:`~BagRecorder.on_tick`
``/opc/events``            ``pps_bt_msgs/msg/OpcEvent``        :meth:`~BagRecorder.watch_opc`
``/dialogue``              ``pps_bt_msgs/msg/DialogueLine``    :meth:`~BagRecorder.record_line`
``/pps/activations``       ``pps_bt_msgs/msg/PPSActivation``   :meth:`~BagRecorder.record_pps`
``/control/command``       ``pps_bt_msgs/msg/ControlCommand``  :meth:`~BagRecorder.record_command`
``/skin/pressures``        ``pps_bt_msgs/msg/SkinPressures``   :meth:`~BagRecorder.on_period`
``/perception/people``     ``pps_bt_msgs/msg/BodyParts``       :meth:`~BagRecorder.record_scene`
``/perception/objects``    ``pps_bt_msgs/msg/ObjectStates``    (the OPC's agents and objects,
``/perception/markers``    ``visualization_msgs/msg/           at ``scene_hz``)
                           MarkerArray``
``/truth/partner``         ``pps_bt_msgs/msg/BodyParts``       :meth:`~BagRecorder.record_truth`
``/run/task``              ``pps_bt_msgs/msg/TaskStart``       :meth:`~BagRecorder.record_task`
``/control/hand_closure``  ``pps_bt_msgs/msg/HandClosure``     :meth:`~BagRecorder.record_hand`
``/control/gaze``          ``geometry_msgs/msg/PointStamped``  :meth:`~BagRecorder.record_gaze`
``/perception/clouds/<o>`` ``sensor_msgs/msg/PointCloud2``     :meth:`~BagRecorder.record_cloud`
``/perception/viewpoint``  ``geometry_msgs/msg/PointStamped``  (the planner's inputs)
``/clock/sim``             ``pps_bt_msgs/msg/SimClock``        :meth:`~BagRecorder.on_period`
=========================  ==================================  =============================

``/truth/*`` is the simulator's ground truth, never seen by the robot: a signal for
regression checks (how close the hand really came to the head), not an input of replay.
:attr:`RecorderConfig.exclude` leaves topics out; the rates set how often each is written.

Cost on the control thread: a period's callback only copies values (joint positions and
velocities, the links' positions and rotations, the skin, references to the frozen
commands, PPS points, OPC events and entities) into the pending list; every
``flush_period_s`` of sim time that list goes to the writer, which builds the CDR bytes
(the ``/tf`` of the whole batch in one vectorised pass, constant name blocks kept
encoded) and writes them in the order they were recorded. For MCAP the writer is a thread
of its own (:attr:`BagRecorder.writer_cpu_s` says what it spent); SQLite connections
belong to their thread, so a SQLite bag is written at the flush on the caller's thread.
The bytes of every message are those of the direct path (tested against rosbags).

A killed run still leaves a bag that reads up to the last flush the writer finished: at
each flush it closes the pending MCAP chunk (or commits the SQLite transaction) and flushes
the file; :meth:`BagRecorder.flush` returns once that is done.
:class:`~pps_bt.bags.reader.BagReader` reads such a bag (no ``metadata.yaml``, no MCAP
summary) by scanning it. Frames: every pose is in the robot
root frame (URDF ``root_link``) [m]; times are sim time [s], stored as nanoseconds.
"""

from __future__ import annotations

import functools
import json
import math
import os
import queue
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import py_trees
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from pps_bt.bags.cdr import CdrWriter
from pps_bt.bags.errors import BagConfigError, UnknownTopicError
from pps_bt.bags.fast_tf import TFEncoder
from pps_bt.bags.types import msgtype, typestore
from pps_bt.knowledge import OPC, Agent, Event, Object

__all__ = ["BAG_FORMAT", "BagRecorder", "LinkSource", "RecorderConfig", "STANDARD_TOPICS",
           "Storage", "stamp_ns", "walk_tree"]

BAG_FORMAT = "pps-bt-bag/2"
"""Written into the bag's ``custom_data`` (``pps_bt.format``) on close. Version 2 added
skin, people, objects, markers, ground truth and ``/run/task`` (what replay rebuilds the
tree from); :mod:`pps_bt.bags.playback` refuses a version 1 bag with the reason."""

ROOT_FRAME = "root_link"

Storage = Literal["mcap", "sqlite3"]

STANDARD_TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tree/status": msgtype("TreeStatus"),
    "/opc/events": msgtype("OpcEvent"),
    "/dialogue": msgtype("DialogueLine"),
    "/pps/activations": msgtype("PPSActivation"),
    "/control/command": msgtype("ControlCommand"),
    "/skin/pressures": msgtype("SkinPressures"),
    "/perception/people": msgtype("BodyParts"),
    "/perception/objects": msgtype("ObjectStates"),
    "/perception/markers": "visualization_msgs/msg/MarkerArray",
    "/truth/partner": msgtype("BodyParts"),
    "/run/task": msgtype("TaskStart"),
    "/control/hand_closure": msgtype("HandClosure"),
    "/control/gaze": "geometry_msgs/msg/PointStamped",
    "/perception/viewpoint": "geometry_msgs/msg/PointStamped",
    "/clock/sim": msgtype("SimClock"),
}
"""The topics every recorder knows, with their types (cameras add two topics each)."""


_BONES: tuple[tuple[str, str], ...] = (
    ("head", "shoulder_center"), ("shoulder_center", "left_shoulder"),
    ("shoulder_center", "right_shoulder"), ("left_shoulder", "left_elbow"),
    ("right_shoulder", "right_elbow"), ("left_elbow", "left_hand"),
    ("right_elbow", "right_hand"), ("shoulder_center", "left_hip"),
    ("shoulder_center", "right_hip"), ("left_hip", "left_knee"), ("right_hip", "right_knee"),
    ("left_knee", "left_ankle"), ("right_knee", "right_ankle"))
"""The bones drawn between body parts in ``/perception/markers``."""


_Payload = bytes | memoryview | Callable[[], bytes | memoryview]
"""A queued message: its CDR bytes, or a function the writer calls to make them."""
_Entry = tuple[str, str, int, _Payload]
"""topic, type name, stamp [ns], payload."""


def stamp_ns(time_s: float) -> int:
    """A sim time [s] as the bag's integer nanoseconds; refuses NaN, inf and t < 0."""
    t = float(time_s)
    if not math.isfinite(t) or t < 0:
        raise BagConfigError(f"stamp {time_s!r} [s] must be a finite sim time >= 0")
    return round(t * 1e9)


@dataclass(frozen=True)
class RecorderConfig:
    """What the recorder writes, and how often.

    Attributes:
        joint_states_hz: rate of ``/joint_states`` [Hz]; None: every control period;
            0: off.
        tf_hz: rate of the links' poses on ``/tf`` [Hz]; 0: off.
        camera_hz: rate of each camera's image and info [Hz]; 0 (default): off
            (rendering is the costliest part of a run).
        cameras: the cameras to record; None: every camera of the backend.
        flush_period_s: sim time between flushes to disk [s]: what a killed run loses at
            most.
        skin_hz: rate of ``/skin/pressures`` [Hz]; None: every control period; 0: off.
        scene_hz: rate of the OPC's people, objects and their markers (and of the
            ground truth a run adds) [Hz]; 0: off.
        exclude: topics never written (``("/tf",)``); writes to them are dropped.
    """

    joint_states_hz: float | None = None
    tf_hz: float = 10.0
    camera_hz: float = 0.0
    cameras: tuple[str, ...] | None = None
    flush_period_s: float = 1.0
    skin_hz: float | None = None
    scene_hz: float = 10.0
    exclude: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        rates = {"tf_hz": self.tf_hz, "camera_hz": self.camera_hz, "scene_hz": self.scene_hz}
        if self.joint_states_hz is not None:
            rates["joint_states_hz"] = self.joint_states_hz
        if self.skin_hz is not None:
            rates["skin_hz"] = self.skin_hz
        object.__setattr__(self, "exclude", tuple(self.exclude))
        for name, value in rates.items():
            if not (math.isfinite(value) and value >= 0):
                raise BagConfigError(f"{name} = {value!r} must be a finite rate >= 0 [Hz]")
        if not (math.isfinite(self.flush_period_s) and self.flush_period_s > 0):
            raise BagConfigError(
                f"flush_period_s = {self.flush_period_s!r} must be a finite time > 0 [s]")
        if self.cameras is not None:
            object.__setattr__(self, "cameras", tuple(self.cameras))


class _Backend(Protocol):
    """The part of :class:`~pps_bt.robot.RobotBackend` the recorder reads."""

    @property
    def time(self) -> float: ...

    @property
    def camera_names(self) -> tuple[str, ...]: ...

    def link_poses(self) -> dict[str, np.ndarray]: ...

    def camera(self, name: str, depth: bool = False) -> Any: ...

    def skin_pressures(self) -> dict[str, float]: ...


class _Observation(Protocol):
    @property
    def time(self) -> float: ...

    @property
    def q(self) -> Mapping[str, float]: ...

    @property
    def dq(self) -> Mapping[str, float]: ...


class _Rate:
    """Due on the first period at or after each multiple of ``1 / hz`` [s]."""

    def __init__(self, hz: float | None) -> None:
        self.period_s = None if hz is None else (math.inf if hz == 0 else 1.0 / hz)
        self.next_s = math.inf if hz == 0 else -math.inf

    def due(self, now_s: float) -> bool:
        if self.period_s is None:
            return True
        if self.period_s == math.inf or now_s < self.next_s - 1e-9:
            return False
        step = self.period_s
        self.next_s = (math.floor(now_s / step + 1e-9) + 1) * step
        return True


def walk_tree(root: py_trees.behaviour.Behaviour) -> list[tuple[py_trees.behaviour.Behaviour, int]]:
    """Every node of a tree depth first, parents before children, with its parent's index
    in the list (-1 for the root)."""
    out: list[tuple[py_trees.behaviour.Behaviour, int]] = []
    stack: list[tuple[py_trees.behaviour.Behaviour, int]] = [(root, -1)]
    while stack:
        node, parent = stack.pop()
        index = len(out)
        out.append((node, parent))
        stack.extend((child, index) for child in reversed(node.children))
    return out


def _joint_state_cdr(ns: int, names: tuple[str, ...], pos: np.ndarray,
                     vel: np.ndarray | None) -> bytes:
    return CdrWriter().header(ns).strings(names).f64s(pos).f64s(
        () if vel is None else vel).f64s(()).bytes()


def _entity_cdr(ns: int, time_s: float, seq: int, kind: str, id_: int,
                payload: Mapping[str, Any], changed: Sequence[str], source: str) -> bytes:
    return CdrWriter().header(ns).f64(time_s).u64(seq).string(kind).u64(id_).string(
        str(payload.get("name", ""))).string(str(payload.get("kind", ""))).strings(
        [str(c) for c in changed]).string(json.dumps(payload, sort_keys=True)).string(
        source).bytes()


def _pps_cdr(ns: int, p: Any) -> bytes:
    pos, n = np.asarray(p.p_root, dtype=float), np.asarray(p.n_root, dtype=float)
    return CdrWriter().header(ns, ROOT_FRAME).string(str(p.side)).string(
        str(p.part)).string(str(p.link)).f64(float(p.activation)).point(
        float(pos[0]), float(pos[1]), float(pos[2])).point(
        float(n[0]), float(n[1]), float(n[2])).boolean(bool(p.tactile)).bytes()


def _command_cdr(ns: int, arm: str, command: Any) -> bytes:
    status = command.status
    return CdrWriter().header(ns).string(arm).strings(
        [str(n) for n in command.joint_names]).f64s(command.qdot).f64s(
        command.lower).f64s(command.upper).f64s(command.q_ref).string(
        str(getattr(status, "name", status))).string(str(command.message)).u32(
        int(command.active_points)).bytes()


def _clock_cdr(ns: int, time_s: float) -> bytes:
    return CdrWriter().header(ns).f64(time_s).bytes()


def _skin_cdr(ns: int, pressures: Mapping[str, float]) -> bytes:
    pressed = [(k, v) for k, v in pressures.items() if v > 0.0]
    return CdrWriter().header(ns).strings([k for k, _ in pressed]).f32s(
        [v for _, v in pressed]).u32(len(pressures)).bytes()


class _TFBatch:
    """The ``/tf`` messages of one frame set between two hand-overs, encoded together on
    the writer (one vectorised pass over all of them: quaternions and bytes)."""

    def __init__(self, encoder: TFEncoder) -> None:
        self.encoder = encoder
        self.times: list[int] = []
        self.positions: list[np.ndarray] = []
        self.rotations: list[np.ndarray] = []
        self._out: list[bytes] | None = None

    def add(self, ns: int, p: np.ndarray, R: np.ndarray) -> Callable[[], bytes]:
        """Keep one message ((N, 3) positions and (N, 3, 3) or (N, 9) rotations, owned by
        the batch from now on); returns the function that gives its bytes."""
        self.times.append(ns)
        self.positions.append(p)
        self.rotations.append(R)
        return functools.partial(self.get, len(self.times) - 1)

    def get(self, k: int) -> bytes:
        if self._out is None:
            p, R = np.stack(self.positions), np.stack(self.rotations)
            if not (np.isfinite(p).all() and np.isfinite(R).all()):
                raise BagConfigError(f"the poses of {self.encoder.names} must be finite "
                                     "(4, 4) matrices")
            self._out = self.encoder.encode_parts(self.times, p, R)
        return self._out[k]


@dataclass(frozen=True)
class LinkSource:
    """A faster way than ``backend.link_poses()`` to read the robot links' poses each
    period (a simulator's own arrays), for :meth:`BagRecorder.on_period`.

    Attributes:
        names: the links, in the order :attr:`read` gives them (the names of
            ``link_poses()``).
        read: ``() -> (positions (N, 3) [m], rotations (N, 9) row-major or (N, 3, 3))``
            in ``root_link``, fresh arrays (the recorder keeps them until the flush).
    """

    names: tuple[str, ...]
    read: Callable[[], tuple[np.ndarray, np.ndarray]]


class BagRecorder:
    """Writes one rosbag2 bag (see the module docstring for topics and types).

    Args:
        path: the bag folder to create (it must not exist; missing parents are made).
        storage: ``"mcap"`` (default) or ``"sqlite3"``.
        config: topics and rates.
        backend: the robot, read by :meth:`on_period` (links, cameras) and used as the
            clock of :meth:`on_tick`; None: :meth:`on_period` records joint states only.
        clock: sim time [s] for the hooks that carry no time (:meth:`on_tick`); default:
            ``backend.time``.
        links: read the links' poses for ``/tf`` from here rather than from
            ``backend.link_poses()`` (the same poses, without building a dict of
            matrices every period).

    Use it as a runtime callback: ``runtime.add_reactive(recorder.on_period, name="bag")``,
    ``bt.add_post_tick_handler(recorder.on_tick)``, ``recorder.watch_opc(opc)``; then
    :meth:`close` (or ``with BagRecorder(...) as recorder:``).
    """

    def __init__(self, path: str | os.PathLike[str], storage: Storage = "mcap", *,
                 config: RecorderConfig | None = None, backend: _Backend | None = None,
                 clock: Callable[[], float] | None = None,
                 links: LinkSource | None = None) -> None:
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagConfigError(f"storage {storage!r} is not one of {sorted(plugins)}")
        self.path = Path(path)
        if self.path.exists():
            raise BagConfigError(f"{self.path} exists already; record into a new folder")
        self.storage: Storage = storage
        self.config = config or RecorderConfig()
        self.backend = backend
        if clock is None and backend is not None:
            def clock() -> float:
                return float(backend.time)
        self._clock = clock
        self._links = links
        self._store = typestore()
        self._topics = dict(STANDARD_TOPICS)
        self._connections: dict[str, Any] = {}
        self._lock = threading.RLock()
        self._writer = Writer(self.path, version=9, storage_plugin=plugins[storage])
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagConfigError(f"cannot create the bag {self.path}: {exc}") from exc
        self._writer.set_custom_data("pps_bt.format", BAG_FORMAT)
        self._closed = False
        self._unsubscribe: list[Callable[[], None]] = []
        self._joint_rate = _Rate(self.config.joint_states_hz)
        self._tf_rate = _Rate(self.config.tf_hz)
        self._camera_rate = _Rate(self.config.camera_hz)
        self._skin_rate = _Rate(self.config.skin_hz)
        self._scene_rate = _Rate(self.config.scene_hz)
        self._excluded = frozenset(self.config.exclude)
        self._opc: OPC | None = None
        self._tf_encoders: dict[tuple[str, ...], TFEncoder] = {}
        self._tf_batches: dict[tuple[str, ...], _TFBatch] = {}
        self._route: dict[str, str | None] = {}  # topic -> type, None: excluded
        self._joint_names: tuple[str, ...] = ()
        for type_name in {*self._topics.values(), "sensor_msgs/msg/Image",
                          "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/PointCloud2"}:
            # rosbags generates each type's serialiser on first use (~10 ms a type): here
            # once per process, not inside a control period
            self._store.get_msgdef(type_name)
        self._last_flush_s = -math.inf
        self._ticks = 0
        self._pending: list[_Entry] = []
        self._error: tuple[str, Exception] | None = None  # what failed on the writer
        self.writer_cpu_s = 0.0
        """CPU time spent serialising and writing [s] (the writer thread's, for MCAP)."""
        self._jobs: queue.SimpleQueue[tuple[list[_Entry], bool, threading.Event | None]
                                      | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        if storage == "mcap":
            self._thread = threading.Thread(target=self._writer_loop, daemon=True,
                                            name=f"bag writer {self.path.name}")
            self._thread.start()
        self.counts: dict[str, int] = {}
        """Messages written so far, per topic."""

    # ------------------------------------------------------------------ topics
    @property
    def topics(self) -> dict[str, str]:
        """Every topic this recorder may write -> its ROS 2 type name."""
        return dict(self._topics)

    def add_topic(self, topic: str, type_name: str) -> None:
        """Allow ``topic`` with a standard or pps-bt type (``std_msgs/msg/String``)."""
        if type_name not in self._store.types:
            raise BagConfigError(f"unknown message type {type_name!r}; known e.g. "
                                 f"std_msgs/msg/String, {msgtype('DialogueLine')}")
        if not topic.startswith("/"):
            raise BagConfigError(f"topic {topic!r} must start with '/'")
        known = self._topics.get(topic)
        if known is not None and known != type_name:
            raise BagConfigError(f"topic {topic} already carries {known}, not {type_name}")
        self._topics[topic] = type_name

    def set_metadata(self, key: str, value: str) -> None:
        """Keep ``value`` in the bag's ``custom_data`` as ``pps_bt.<key>`` (written to
        ``metadata.yaml`` on close; :attr:`BagReader.custom_data` reads it back)."""
        if not key or not key.replace("_", "").replace(".", "").isalnum():
            raise BagConfigError(f"metadata key {key!r} must be letters, digits, _ and .")
        with self._lock:
            self._writer.set_custom_data(f"pps_bt.{key}", str(value))

    def message(self, type_name: str, **fields: Any) -> Any:
        """A message of ``type_name`` (a standard or pps-bt type) built from ``fields``."""
        return self._store.types[type_name](**fields)

    def write(self, topic: str, message: Any, time_s: float) -> None:
        """Write one message (a typestore message object) on a known topic at sim time
        ``time_s`` [s]. The message is serialised later, on the writer (keep it as it
        is: do not change it after the call).

        Raises:
            UnknownTopicError: the topic is not one of :attr:`topics` (see
                :meth:`add_topic`).
            BagConfigError: a non-finite or negative stamp, a closed recorder, or a
                message of another type than the topic's.
        """
        type_name = self._known(topic)
        if type_name is None:
            return
        if getattr(message, "__msgtype__", None) != type_name:
            raise BagConfigError(f"topic {topic} carries {type_name}, got "
                                 f"{getattr(message, '__msgtype__', type(message).__name__)}")
        self._put(topic, type_name, stamp_ns(time_s),
                  functools.partial(self._store.serialize_cdr, message, type_name))

    def write_raw(self, topic: str, data: bytes, time_s: float) -> None:
        """Write one message already serialised to CDR (as :meth:`write`, without the
        type check: the caller vouches that ``data`` is the topic's type)."""
        type_name = self._known(topic)
        if type_name is not None:
            self._put(topic, type_name, stamp_ns(time_s), data)

    def _known(self, topic: str) -> str | None:
        """The topic's type; None when it is excluded; raises for an unknown topic."""
        type_name = self._topics.get(topic)
        if type_name is None:
            raise UnknownTopicError(
                f"topic {topic!r} is not recorded; known: {sorted(self._topics)} "
                "(add_topic(topic, type) adds one)")
        return None if topic in self._excluded else type_name

    def _later(self, topic: str, ns: int, make: _Payload) -> None:
        """Queue a message: its bytes, or ``make()`` that builds them on the writer (from
        values the caller captured: copies, or frozen objects)."""
        with self._lock:
            if self._closed:
                raise BagConfigError(f"the recorder of {self.path} is closed")
            self._put_locked(topic, ns, make)

    def _put_locked(self, topic: str, ns: int, data: _Payload) -> None:
        """:meth:`_later` with the lock held and the recorder open."""
        type_name = self._route.get(topic, "")
        if type_name == "":
            type_name = self._route[topic] = self._known(topic)
        if type_name is not None:
            self._pending.append((topic, type_name, ns, data))
            counts = self.counts
            counts[topic] = counts.get(topic, 0) + 1

    def _later_msg(self, topic: str, ns: int, build: Callable[[], Any]) -> None:
        """Queue a message object that ``build()`` makes on the writer (and serialises)."""
        type_name = self._known(topic)
        if type_name is None:
            return
        store = self._store

        def make() -> bytes | memoryview:
            data: bytes | memoryview = store.serialize_cdr(build(), type_name)
            return data
        self._put(topic, type_name, ns, make)

    def _put(self, topic: str, type_name: str, ns: int, data: _Payload) -> None:
        """Queue one message (its bytes, or a function that makes them on the writer)."""
        with self._lock:
            if self._closed:
                raise BagConfigError(f"the recorder of {self.path} is closed")
            self._pending.append((topic, type_name, ns, data))
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def _write_batch(self, batch: list[_Entry], flush_file: bool) -> None:
        """Serialise and write ``batch`` in order (on the writer thread for MCAP), then
        put the file on disk when ``flush_file``."""
        t0 = time.thread_time()
        try:
            for topic, type_name, ns, data in batch:
                try:
                    raw = data if isinstance(data, bytes | memoryview) else data()
                except Exception as exc:  # noqa: BLE001 - this message only: the rest go on
                    with self._lock:
                        self.counts[topic] -= 1
                        if not self.counts[topic]:
                            del self.counts[topic]
                    if self._error is None:
                        self._error = (f"a message on {topic} at {ns} ns", exc)
                    continue
                connection = self._connections.get(topic)
                if connection is None:
                    connection = self._writer.add_connection(topic, type_name,
                                                             typestore=self._store)
                    self._connections[topic] = connection
                self._writer.write(connection, ns, raw)
            if flush_file:
                # rosbags (0.10, 0.11) has no public flush: close the pending MCAP chunk,
                # or commit the SQLite transaction, through the storage plugin's members
                storage: Any = self._writer.storage
                if self.storage == "mcap":
                    if storage.chunk.bio.tell():
                        storage.close_chunk()
                    storage.bio.flush()  # to the OS: survives a killed process (no
                    # fsync: a power cut may lose the last flush; fsync costs ms per call)
                else:
                    storage.conn.commit()
        except Exception as exc:  # noqa: BLE001 - raised on the caller's next flush/close
            if self._error is None:
                self._error = ("the storage", exc)
        finally:
            self.writer_cpu_s += time.thread_time() - t0

    def _writer_loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            batch, flush_file, done = job
            self._write_batch(batch, flush_file)
            if done is not None:
                done.set()

    def _hand_over(self, flush_file: bool, wait: bool) -> None:
        """Give the pending messages to the writer (MCAP: the writer thread; SQLite: here,
        as its connection belongs to this thread); ``wait`` until they are written."""
        done: threading.Event | None = None
        with self._lock:
            batch, self._pending = self._pending, []
            self._tf_batches = {}  # the next messages start new batches
            if self._thread is None:
                self._write_batch(batch, flush_file)
            else:
                done = threading.Event() if wait else None
                self._jobs.put((batch, flush_file, done))
        if done is not None:
            done.wait()
        self._raise_error()

    def _raise_error(self) -> None:
        if self._error is not None:
            (what, exc), self._error = self._error, None
            raise BagConfigError(
                f"writing the bag {self.path} failed on {what}: {exc!r}; it was left out "
                "(give each field of a message the type its definition says)") from exc

    def _header_ns(self, ns: int, frame_id: str = "") -> Any:
        stamp = self.message("builtin_interfaces/msg/Time", sec=ns // 10**9,
                             nanosec=ns % 10**9)
        return self.message("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def _header(self, time_s: float, frame_id: str = "") -> Any:
        return self._header_ns(stamp_ns(time_s), frame_id)

    # ------------------------------------------------------------------ each kind
    def record_joint_state(self, time_s: float, positions: Mapping[str, float],
                           velocities: Mapping[str, float] | None = None) -> None:
        """``/joint_states``: positions [rad] (and velocities [rad/s]) by URDF joint name."""
        ns = stamp_ns(time_s)
        self._later("/joint_states", ns, self._joints(ns, positions, velocities))

    def _joints(self, ns: int, positions: Mapping[str, float],
                velocities: Mapping[str, float] | None) -> _Payload:
        names = tuple(positions)
        if names != self._joint_names:  # the same joints every period: one tuple kept
            self._joint_names = names
        n = len(names)
        pos = np.fromiter(positions.values(), dtype=float, count=n)
        vel = None
        if velocities:
            vel = (np.fromiter(velocities.values(), dtype=float, count=n)
                   if tuple(velocities) == names else
                   np.array([velocities.get(k, math.nan) for k in names], dtype=float))
        return functools.partial(_joint_state_cdr, ns, self._joint_names, pos, vel)

    def record_tf(self, time_s: float, T_root_frames: Mapping[str, np.ndarray]) -> None:
        """``/tf``: the (4, 4) pose of each named frame in ``root_link`` [m] (encoded by a
        :class:`~pps_bt.bags.fast_tf.TFEncoder` kept per frame set, in batches)."""
        names = tuple(T_root_frames)
        T = np.array(list(T_root_frames.values()), dtype=float).reshape(-1, 4, 4)
        if T.shape[0] != len(names):
            raise BagConfigError(f"the poses of {names} must be finite (4, 4) matrices")
        self._record_links(stamp_ns(time_s), names, T[:, :3, 3], T[:, :3, :3])

    def _record_links(self, ns: int, names: tuple[str, ...], p: np.ndarray, R: np.ndarray,
                      check: bool = True) -> None:
        if check and not (np.isfinite(p).all() and np.isfinite(R).all()):
            raise BagConfigError(f"the poses of {names} must be finite (4, 4) matrices")
        with self._lock:
            if self._closed:
                raise BagConfigError(f"the recorder of {self.path} is closed")
            if self._known("/tf") is None:
                return
            batch = self._tf_batches.get(names)
            if batch is None:
                encoder = self._tf_encoders.get(names)
                if encoder is None:
                    encoder = self._tf_encoders[names] = TFEncoder(ROOT_FRAME, names)
                batch = self._tf_batches[names] = _TFBatch(encoder)
            self._put_locked("/tf", ns, batch.add(ns, p, R))

    def record_camera(self, frame: Any) -> None:
        """``/<name>/image_raw`` (rgb8) and ``/<name>/camera_info`` of a
        :class:`~pps_bt.robot.CameraFrame`, and its optical frame ``<name>_optical`` on
        ``/tf`` (OpenCV convention: z out of the camera). The image is copied here and
        serialised on the writer."""
        name, time_s = str(frame.name), float(frame.time)
        image = np.array(frame.image, dtype=np.uint8, order="C", copy=True)
        h, w = image.shape[:2]
        optical = f"{name}_optical"
        for suffix, type_name in (("image_raw", "sensor_msgs/msg/Image"),
                                  ("camera_info", "sensor_msgs/msg/CameraInfo")):
            self._topics.setdefault(f"/{name}/{suffix}", type_name)
        ns = stamp_ns(time_s)
        self._later_msg(f"/{name}/image_raw", ns, lambda: self.message(
            "sensor_msgs/msg/Image", header=self._header_ns(ns, optical), height=h, width=w,
            encoding="rgb8", is_bigendian=0, step=3 * w, data=image.reshape(-1)))
        K = np.array(frame.K, dtype=np.float64)

        def info() -> Any:
            P = np.zeros((3, 4))
            P[:, :3] = K
            roi = self.message("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0,
                               height=0, width=0, do_rectify=False)
            return self.message(
                "sensor_msgs/msg/CameraInfo", header=self._header_ns(ns, optical), height=h,
                width=w, distortion_model="plumb_bob", d=np.zeros(5), k=K.reshape(-1),
                r=np.eye(3).reshape(-1), p=P.reshape(-1), binning_x=0, binning_y=0, roi=roi)
        self._later_msg(f"/{name}/camera_info", ns, info)
        self.record_tf(time_s, {optical: frame.T_root_camera})

    def record_tree(self, root: py_trees.behaviour.Behaviour, time_s: float) -> None:
        """``/tree/status``: every node's status and feedback after a tick (read here,
        serialised on the writer)."""
        ns = stamp_ns(time_s)
        tree, tick = root.name, self._ticks
        names: list[str] = []
        statuses: list[str] = []
        feedback: list[str] = []
        parent_of: list[int] = []
        stack: list[tuple[py_trees.behaviour.Behaviour, int]] = [(root, -1)]
        while stack:  # walk_tree's order, read in the same pass
            node, parent = stack.pop()
            index = len(names)
            names.append(node.name)
            statuses.append(node.status.name)
            feedback.append(str(node.feedback_message or ""))
            parent_of.append(parent)
            children = node.children
            if children:
                stack.extend((child, index) for child in reversed(children))
        parents = np.array(parent_of, dtype=np.int32)
        self._later_msg("/tree/status", ns, lambda: self.message(
            msgtype("TreeStatus"), header=self._header_ns(ns), tree=tree, tick=tick,
            names=names, statuses=statuses, feedback=feedback, parents=parents))
        self._ticks += 1

    def on_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """A py_trees post-tick handler: ``bt.add_post_tick_handler(recorder.on_tick)``
        (stamped with the recorder's clock)."""
        if self._clock is None:
            raise BagConfigError("on_tick needs a clock: give the recorder a backend or clock")
        self.record_tree(tree.root, self._clock())

    def record_opc_event(self, event: Event) -> None:
        """``/opc/events``: one OPC change, stamped with the change's store time (the
        event and its entity are frozen: their JSON is made on the writer)."""
        time_s = event.stamp.time_s
        ns = stamp_ns(time_s)
        self._later("/opc/events", ns, lambda: _entity_cdr(
            ns, float(time_s), event.seq, event.type, event.id, event.entity.to_json(),
            sorted(event.changed), event.stamp.source))

    def record_opc_state(self, opc: OPC, time_s: float) -> None:
        """``/opc/events`` of kind ``present``: every entity the store holds now (so that
        a bag started after the store replays from a full state)."""
        ns = stamp_ns(time_s)
        for payload in opc.snapshot()["entities"]:
            stamp = payload.get("stamp") or {}
            self.write_raw("/opc/events", _entity_cdr(
                ns, float(time_s), 0, "present", int(payload.get("id") or 0), payload, (),
                str(stamp.get("source", ""))), time_s)

    def watch_opc(self, opc: OPC, time_s: float | None = None) -> None:
        """Record what ``opc`` holds now (at ``time_s`` [s], default the recorder's
        clock), then every change event until :meth:`close`."""
        with self._lock:
            now = time_s if time_s is not None else (self._clock() if self._clock else 0.0)
            self.record_opc_state(opc, now)
            self._opc = opc
            self._unsubscribe.append(opc.subscribe(self.record_opc_event))

    def record_line(self, time_s: float, speaker: str, text: str) -> None:
        """``/dialogue``: one line said (``robot``) or heard (``partner``)."""
        ns = stamp_ns(time_s)
        speaker, text = str(speaker), str(text)
        self._later_msg("/dialogue", ns, lambda: self.message(
            msgtype("DialogueLine"), header=self._header_ns(ns), speaker=speaker, text=text))

    def record_pps(self, time_s: float, points: Iterable[Any]) -> None:
        """``/pps/activations``: one message per :class:`~pps_bt.pps.PPSPoint` (side,
        part, link, activation, ``p_root`` [m], ``n_root``, tactile) in ``root_link``
        (the points are frozen: encoded on the writer)."""
        ns = stamp_ns(time_s)
        for p in points:
            self._later("/pps/activations", ns, functools.partial(_pps_cdr, ns, p))

    def record_command(self, time_s: float, arm: str, command: Any) -> None:
        """``/control/command``: a :class:`~pps_bt.control.ControlCommand` (joint names,
        qdot, lower and upper bounds [rad/s], q_ref [rad], status) of one arm (frozen:
        encoded on the writer)."""
        ns = stamp_ns(time_s)
        self._later("/control/command", ns, functools.partial(_command_cdr, ns, str(arm),
                                                              command))

    def record_clock(self, time_s: float) -> None:
        """``/clock/sim``: the period's sim time as the exact float [s]."""
        ns = stamp_ns(time_s)
        self._later("/clock/sim", ns, functools.partial(_clock_cdr, ns, float(time_s)))

    def record_skin(self, time_s: float, pressures: Mapping[str, float]) -> None:
        """``/skin/pressures``: the pressed taxels (pressure > 0) of ``taxel -> [0, 1]``."""
        ns = stamp_ns(time_s)
        self._later("/skin/pressures", ns, functools.partial(_skin_cdr, ns, dict(pressures)))

    def _point(self, p: Any) -> Any:
        if p is None:
            return self._point_type(x=math.nan, y=math.nan, z=math.nan)
        return self._point_type(x=float(p[0]), y=float(p[1]), z=float(p[2]))

    @property
    def _point_type(self) -> Any:
        return self._store.types["geometry_msgs/msg/Point"]

    def _body_parts(self, time_s: float, agent: str, source: str, present: bool,
                    parts: Mapping[str, tuple[Any, float]]) -> Any:
        names = sorted(parts)
        return self.message(
            msgtype("BodyParts"), header=self._header(time_s, ROOT_FRAME), agent=agent,
            source=source, present=present, parts=names,
            positions=[self._point(parts[n][0]) for n in names],
            confidence=np.array([parts[n][1] for n in names], dtype=np.float64))

    def record_truth(self, time_s: float, parts: Mapping[str, Any], agent: str = "partner"
                     ) -> None:
        """``/truth/partner``: the simulator's true ``part -> p_root`` [m] of a person
        (for regression signals; the robot never sees it)."""
        held = {n: (np.array(p, dtype=float), 1.0) for n, p in parts.items()}
        agent = str(agent)
        self._later_msg("/truth/partner", stamp_ns(time_s), lambda: self._body_parts(
            time_s, agent, "sim", True, held))

    def record_scene(self, time_s: float, opc: OPC) -> None:
        """``/perception/people`` (one message per agent with body parts),
        ``/perception/objects`` and ``/perception/markers`` (spheres and bones for the
        people, boxes and labels for the objects, for Foxglove): the OPC as perception
        left it at ``time_s`` [s]. The entities are frozen values: only they are taken
        here; the messages are built on the writer."""
        entities = opc.all()  # one read of the store (ascending id, as agents(), objects())
        agents = [a for a in entities if isinstance(a, Agent) and a.body_parts]
        objects = [o for o in entities if isinstance(o, Object)]
        ns = stamp_ns(time_s)
        for a in agents:
            self._later_msg("/perception/people", ns, functools.partial(self._person,
                                                                        time_s, a))
        vec = self._store.types["geometry_msgs/msg/Vector3"]
        self._later_msg("/perception/objects", ns, lambda: self.message(
            msgtype("ObjectStates"), header=self._header(time_s, ROOT_FRAME),
            names=[o.name for o in objects], labels=[o.label or "" for o in objects],
            positions=[self._point(o.position) for o in objects],
            dimensions=[vec(x=d[0], y=d[1], z=d[2]) for d in
                        ((o.dimensions or (0.0, 0.0, 0.0)) for o in objects)],
            present=np.array([bool(o.present) for o in objects], dtype=np.bool_),
            holders=[str(o.properties.get("holder") or "") for o in objects]))
        self._later_msg("/perception/markers", ns, functools.partial(
            self._markers, time_s, agents, objects))

    def _person(self, time_s: float, a: Any) -> Any:
        return self._body_parts(
            time_s, a.name, a.stamp.source if a.stamp else "", bool(a.present),
            {n: (bp.position, float(bp.confidence)) for n, bp in a.body_parts.items()})

    @functools.cached_property
    def _marker_parts(self) -> Callable[[], tuple[Any, ...]]:
        """The constant parts of every marker (built once: a marker has 19 fields)."""
        types = self._store.types
        identity = types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        parts = (identity,
                 types["geometry_msgs/msg/Pose"](position=self._point((0.0, 0.0, 0.0)),
                                                 orientation=identity),
                 types["builtin_interfaces/msg/Duration"](sec=0, nanosec=200_000_000),
                 types["sensor_msgs/msg/CompressedImage"](
                     header=self._header(0.0, ROOT_FRAME), format="",
                     data=np.zeros(0, dtype=np.uint8)),
                 types["visualization_msgs/msg/MeshFile"](filename="",
                                                          data=np.zeros(0, dtype=np.uint8)))
        return lambda: parts

    def _markers(self, time_s: float, agents: Sequence[Any], objects: Sequence[Any]) -> Any:
        types = self._store.types
        header = self._header(time_s, ROOT_FRAME)
        color, vec = types["std_msgs/msg/ColorRGBA"], types["geometry_msgs/msg/Vector3"]
        identity, pose, life, empty_image, mesh = self._marker_parts()
        marker_type = types["visualization_msgs/msg/Marker"]

        def marker(ns: str, id_: int, kind: int, scale: float, rgba: tuple[float, ...],
                   points: Sequence[Any], at: Any = None, text: str = "") -> Any:
            p = pose if at is None else types["geometry_msgs/msg/Pose"](
                position=self._point(at), orientation=identity)
            return marker_type(
                header=header, ns=ns, id=id_, type=kind, action=0, pose=p,
                scale=vec(x=scale, y=scale, z=scale),
                color=color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]), lifetime=life,
                frame_locked=False, points=list(points), colors=[], texture_resource="",
                texture=empty_image, uv_coordinates=[], text=text, mesh_resource="",
                mesh_file=mesh, mesh_use_embedded_materials=False)

        markers = []
        for k, a in enumerate(agents):
            parts = {n: bp.position for n, bp in a.body_parts.items()}
            markers.append(marker(f"people/{a.name}", 2 * k, 7, 0.06, (0.2, 0.6, 1.0, 1.0),
                                  [self._point(p) for p in parts.values()]))
            bones = [self._point(parts[n]) for b in _BONES if all(x in parts for x in b)
                     for n in b]
            markers.append(marker(f"people/{a.name}", 2 * k + 1, 5, 0.015,
                                  (0.2, 0.6, 1.0, 1.0), bones))
        for k, o in enumerate(objects):
            if o.position is None:
                continue
            markers.append(marker("objects", 2 * k, 1, 0.05, (1.0, 0.6, 0.1, 0.8), [],
                                  at=o.position))
            markers.append(marker("objects", 2 * k + 1, 9, 0.04, (1.0, 1.0, 1.0, 1.0), [],
                                  at=(o.position[0], o.position[1], o.position[2] + 0.06),
                                  text=o.name))
        return self.message("visualization_msgs/msg/MarkerArray", markers=markers)

    def record_task(self, time_s: float, tree: str, object: str, line: str, recipe: str
                    ) -> None:
        """``/run/task``: a tree the run started, and the ``module:function`` recipe that
        rebuilds it (:func:`pps_bt.bags.playback.replay`)."""
        ns = stamp_ns(time_s)
        self._later_msg("/run/task", ns, lambda: self.message(
            msgtype("TaskStart"), header=self._header_ns(ns), tree=tree, object=object,
            line=line, recipe=recipe))

    def record_hand(self, time_s: float, side: str, closure: float) -> None:
        """``/control/hand_closure``: a hand closure command (0 open .. 1 closed)."""
        ns, closure = stamp_ns(time_s), float(closure)
        self._later_msg("/control/hand_closure", ns, lambda: self.message(
            msgtype("HandClosure"), header=self._header_ns(ns), side=side, closure=closure))

    def _point_stamped(self, time_s: float, p: Any) -> Any:
        return self.message("geometry_msgs/msg/PointStamped",
                            header=self._header(time_s, ROOT_FRAME), point=self._point(p))

    def record_gaze(self, time_s: float, p_root: Any) -> None:
        """``/control/gaze``: a gaze fixation point [m] (NaN: the neck released)."""
        p = None if p_root is None else tuple(float(v) for v in p_root)
        self._later_msg("/control/gaze", stamp_ns(time_s),
                        lambda: self._point_stamped(time_s, p))

    def record_cloud(self, time_s: float, name: str, points: Any,
                     viewpoint: Any = None) -> None:
        """``/perception/clouds/<name>`` (``sensor_msgs/PointCloud2``, x y z float32 in
        ``root_link`` [m]): the cloud perception gave the planner for an object, and the
        camera position it was seen from on ``/perception/viewpoint``."""
        topic = f"/perception/clouds/{name}"
        self._topics.setdefault(topic, "sensor_msgs/msg/PointCloud2")
        xyz = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
        fields = [self.message("sensor_msgs/msg/PointField", name=n, offset=4 * k,
                               datatype=7, count=1) for k, n in enumerate("xyz")]
        self.write(topic, self.message(
            "sensor_msgs/msg/PointCloud2", header=self._header(time_s, ROOT_FRAME), height=1,
            width=len(xyz), fields=fields, is_bigendian=False, point_step=12,
            row_step=12 * len(xyz), data=xyz.view(np.uint8).reshape(-1), is_dense=True),
            time_s)
        if viewpoint is not None:
            self.write("/perception/viewpoint", self._point_stamped(time_s, viewpoint), time_s)

    def record_arms(self, time_s: float, arms: Mapping[str, Any]) -> None:
        """``/control/command`` and ``/pps/activations`` of each arm's last step
        (:class:`~pps_bt.skills.ReactiveArm`: ``last_command``, ``last_points``)."""
        ns = stamp_ns(time_s)
        with self._lock:
            if self._closed:
                raise BagConfigError(f"the recorder of {self.path} is closed")
            for side, arm in arms.items():
                command = getattr(arm, "last_command", None)
                if command is not None:
                    self._put_locked("/control/command", ns, functools.partial(
                        _command_cdr, ns, str(side), command))
                for p in getattr(arm, "last_points", None) or ():
                    self._put_locked("/pps/activations", ns, functools.partial(_pps_cdr, ns, p))

    # ------------------------------------------------------------------ the loop
    def on_period(self, obs: _Observation) -> None:
        """A runtime reactive callback (``runtime.add_reactive(recorder.on_period, ...)``):
        joint states, skin, link poses, camera images and the watched OPC's scene
        (:meth:`record_scene`) at their rates, then a flush when ``flush_period_s`` has
        passed. Only values are copied here; the messages are serialised at the flush
        (on the writer thread for MCAP)."""
        now = float(obs.time)
        ns = stamp_ns(now)
        backend = self.backend
        # each rate's due() only when its next instant has come (a call costs more than
        # the comparison)
        with self._lock:
            if self._closed:
                raise BagConfigError(f"the recorder of {self.path} is closed")
            if now >= self._joint_rate.next_s - 1e-9 and self._joint_rate.due(now):
                self._put_locked("/clock/sim", ns, functools.partial(_clock_cdr, ns, now))
                self._put_locked("/joint_states", ns, self._joints(ns, obs.q, obs.dq))
            if backend is not None:
                if now >= self._tf_rate.next_s - 1e-9 and self._tf_rate.due(now):
                    links = self._links
                    if links is None:
                        self.record_tf(now, backend.link_poses())
                    else:  # the sim's own arrays: checked finite on the writer
                        self._record_links(ns, links.names, *links.read(), check=False)
                if now >= self._camera_rate.next_s - 1e-9 and self._camera_rate.due(now):
                    names = self.config.cameras
                    for name in backend.camera_names if names is None else names:
                        self.record_camera(backend.camera(name))
                if now >= self._skin_rate.next_s - 1e-9 and self._skin_rate.due(now):
                    # the runtime's observation holds this period's skin already
                    skin = getattr(obs, "skin", None) or backend.skin_pressures()
                    self._put_locked("/skin/pressures", ns, functools.partial(
                        _skin_cdr, ns, dict(skin)))
            scene = self._scene_rate
            if self._opc is not None and now >= scene.next_s - 1e-9 and scene.due(now):
                self.record_scene(now, self._opc)
        self.maybe_flush(now)

    def maybe_flush(self, now_s: float) -> None:
        """:meth:`flush` if ``flush_period_s`` [s] of sim time passed since the last."""
        if now_s - self._last_flush_s >= self.config.flush_period_s - 1e-9:
            if not self._closed:
                self._hand_over(flush_file=True, wait=False)
            self._last_flush_s = now_s

    def flush(self) -> None:
        """Put everything written so far on disk, and return when it is there: a run
        killed after this reads up to here."""
        if self._closed:
            return
        self._hand_over(flush_file=True, wait=True)

    def close(self) -> None:
        """Stop watching, write what is pending, the index and ``metadata.yaml``;
        idempotent.

        Raises:
            BagConfigError: a message could not be serialised (its fields do not fit its
                type); the bag is closed all the same.
        """
        with self._lock:
            if self._closed:
                return
            for unsubscribe in self._unsubscribe:
                unsubscribe()
            self._unsubscribe.clear()
            batch, self._pending = self._pending, []
            self._tf_batches = {}
            self._closed = True
        if self._thread is not None:
            self._jobs.put((batch, False, None))
            self._jobs.put(None)
            self._thread.join()
        else:
            self._write_batch(batch, False)
        self._writer.close()
        self._raise_error()

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

