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
=========================  ==================================  =============================

A killed run still leaves a bag that reads up to the last flush: the recorder closes the
pending MCAP chunk (or commits the SQLite transaction) and flushes the file every
``flush_period_s`` of sim time; :class:`~pps_bt.bags.reader.BagReader` reads such a bag
(no ``metadata.yaml``, no MCAP summary) by scanning it. Frames: every pose is in the robot
root frame (URDF ``root_link``) [m]; times are sim time [s], stored as nanoseconds.
"""

from __future__ import annotations

import json
import math
import os
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import py_trees
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from scipy.spatial.transform import Rotation

from pps_bt.bags.errors import BagConfigError, UnknownTopicError
from pps_bt.bags.types import msgtype, typestore
from pps_bt.knowledge import OPC, Event

__all__ = ["BAG_FORMAT", "BagRecorder", "RecorderConfig", "STANDARD_TOPICS", "Storage",
           "stamp_ns", "walk_tree"]

BAG_FORMAT = "pps-bt-bag/1"
"""Written into the bag's ``custom_data`` (``pps_bt.format``) on close."""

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
}
"""The topics every recorder knows, with their types (cameras add two topics each)."""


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
    """

    joint_states_hz: float | None = None
    tf_hz: float = 10.0
    camera_hz: float = 0.0
    cameras: tuple[str, ...] | None = None
    flush_period_s: float = 1.0

    def __post_init__(self) -> None:
        rates = {"tf_hz": self.tf_hz, "camera_hz": self.camera_hz}
        if self.joint_states_hz is not None:
            rates["joint_states_hz"] = self.joint_states_hz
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
        self.next_s = -math.inf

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

    Use it as a runtime callback: ``runtime.add_reactive(recorder.on_period, name="bag")``,
    ``bt.add_post_tick_handler(recorder.on_tick)``, ``recorder.watch_opc(opc)``; then
    :meth:`close` (or ``with BagRecorder(...) as recorder:``).
    """

    def __init__(self, path: str | os.PathLike[str], storage: Storage = "mcap", *,
                 config: RecorderConfig | None = None, backend: _Backend | None = None,
                 clock: Callable[[], float] | None = None) -> None:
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
        self._last_flush_s = -math.inf
        self._ticks = 0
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

    def message(self, type_name: str, **fields: Any) -> Any:
        """A message of ``type_name`` (a standard or pps-bt type) built from ``fields``."""
        return self._store.types[type_name](**fields)

    def write(self, topic: str, message: Any, time_s: float) -> None:
        """Write one message (a typestore message object) on a known topic at sim time
        ``time_s`` [s].

        Raises:
            UnknownTopicError: the topic is not one of :attr:`topics` (see
                :meth:`add_topic`).
            BagConfigError: a non-finite or negative stamp, a closed recorder, or a
                message of another type than the topic's.
        """
        type_name = self._topics.get(topic)
        if type_name is None:
            raise UnknownTopicError(
                f"topic {topic!r} is not recorded; known: {sorted(self._topics)} "
                "(add_topic(topic, type) adds one)")
        if getattr(message, "__msgtype__", None) != type_name:
            raise BagConfigError(f"topic {topic} carries {type_name}, got "
                                 f"{getattr(message, '__msgtype__', type(message).__name__)}")
        ns = stamp_ns(time_s)
        data = self._store.serialize_cdr(message, type_name)
        with self._lock:
            if self._closed:
                raise BagConfigError(f"the recorder of {self.path} is closed")
            connection = self._connections.get(topic)
            if connection is None:
                connection = self._writer.add_connection(topic, type_name, typestore=self._store)
                self._connections[topic] = connection
            self._writer.write(connection, ns, data)
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def _header(self, time_s: float, frame_id: str = "") -> Any:
        ns = stamp_ns(time_s)
        stamp = self.message("builtin_interfaces/msg/Time", sec=ns // 10**9,
                             nanosec=ns % 10**9)
        return self.message("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    # ------------------------------------------------------------------ each kind
    def record_joint_state(self, time_s: float, positions: Mapping[str, float],
                           velocities: Mapping[str, float] | None = None) -> None:
        """``/joint_states``: positions [rad] (and velocities [rad/s]) by URDF joint name."""
        names = list(positions)
        vel = velocities or {}
        msg = self.message(
            "sensor_msgs/msg/JointState", header=self._header(time_s), name=names,
            position=np.array([positions[n] for n in names], dtype=np.float64),
            velocity=np.array([vel.get(n, math.nan) for n in names] if vel else [],
                              dtype=np.float64),
            effort=np.zeros(0, dtype=np.float64))
        self.write("/joint_states", msg, time_s)

    def record_tf(self, time_s: float, T_root_frames: Mapping[str, np.ndarray]) -> None:
        """``/tf``: the (4, 4) pose of each named frame in ``root_link`` [m]."""
        names = list(T_root_frames)
        T = np.asarray([T_root_frames[n] for n in names], dtype=float).reshape(-1, 4, 4)
        if T.shape[0] != len(names) or not np.isfinite(T).all():
            raise BagConfigError(f"the poses of {names} must be finite (4, 4) matrices")
        quat = Rotation.from_matrix(T[:, :3, :3]).as_quat() if names else np.zeros((0, 4))
        quat[quat[:, 3] < 0] *= -1  # x, y, z, w with w >= 0
        header = self._header(time_s, ROOT_FRAME)
        types = self._store.types
        vector, quaternion = types["geometry_msgs/msg/Vector3"], \
            types["geometry_msgs/msg/Quaternion"]
        transform, stamped = types["geometry_msgs/msg/Transform"], \
            types["geometry_msgs/msg/TransformStamped"]
        msg = self.message("tf2_msgs/msg/TFMessage", transforms=[
            stamped(header=header, child_frame_id=name, transform=transform(
                translation=vector(x=t[0][3], y=t[1][3], z=t[2][3]),
                rotation=quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))
            for name, t, q in zip(names, T.tolist(), quat.tolist(), strict=True)])
        self.write("/tf", msg, time_s)

    def record_camera(self, frame: Any) -> None:
        """``/<name>/image_raw`` (rgb8) and ``/<name>/camera_info`` of a
        :class:`~pps_bt.robot.CameraFrame`, and its optical frame ``<name>_optical`` on
        ``/tf`` (OpenCV convention: z out of the camera)."""
        name, time_s = str(frame.name), float(frame.time)
        image = np.ascontiguousarray(frame.image, dtype=np.uint8)
        h, w = image.shape[:2]
        optical = f"{name}_optical"
        for suffix, type_name in (("image_raw", "sensor_msgs/msg/Image"),
                                  ("camera_info", "sensor_msgs/msg/CameraInfo")):
            self._topics.setdefault(f"/{name}/{suffix}", type_name)
        self.write(f"/{name}/image_raw", self.message(
            "sensor_msgs/msg/Image", header=self._header(time_s, optical), height=h, width=w,
            encoding="rgb8", is_bigendian=0, step=3 * w, data=image.reshape(-1)), time_s)
        K = np.asarray(frame.K, dtype=np.float64)
        P = np.zeros((3, 4))
        P[:, :3] = K
        roi = self.message("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0,
                           height=0, width=0, do_rectify=False)
        self.write(f"/{name}/camera_info", self.message(
            "sensor_msgs/msg/CameraInfo", header=self._header(time_s, optical), height=h,
            width=w, distortion_model="plumb_bob", d=np.zeros(5), k=K.reshape(-1),
            r=np.eye(3).reshape(-1), p=P.reshape(-1), binning_x=0, binning_y=0, roi=roi),
            time_s)
        self.record_tf(time_s, {optical: frame.T_root_camera})

    def record_tree(self, root: py_trees.behaviour.Behaviour, time_s: float) -> None:
        """``/tree/status``: every node's status and feedback after a tick."""
        nodes = walk_tree(root)
        msg = self.message(
            msgtype("TreeStatus"), header=self._header(time_s), tree=root.name,
            tick=self._ticks, names=[n.name for n, _ in nodes],
            statuses=[n.status.name for n, _ in nodes],
            feedback=[str(n.feedback_message or "") for n, _ in nodes],
            parents=np.array([p for _, p in nodes], dtype=np.int32))
        self.write("/tree/status", msg, time_s)
        self._ticks += 1

    def on_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """A py_trees post-tick handler: ``bt.add_post_tick_handler(recorder.on_tick)``
        (stamped with the recorder's clock)."""
        if self._clock is None:
            raise BagConfigError("on_tick needs a clock: give the recorder a backend or clock")
        self.record_tree(tree.root, self._clock())

    def record_opc_event(self, event: Event) -> None:
        """``/opc/events``: one OPC change, stamped with the change's store time."""
        self._write_entity(event.stamp.time_s, event.seq, event.type, event.id,
                           event.entity.to_json(), sorted(event.changed), event.stamp.source)

    def _write_entity(self, time_s: float, seq: int, kind: str, id_: int,
                      payload: Mapping[str, Any], changed: Sequence[str], source: str) -> None:
        msg = self.message(
            msgtype("OpcEvent"), header=self._header(time_s), time_s=float(time_s), seq=seq,
            kind=kind, id=id_,
            name=str(payload.get("name", "")), entity_kind=str(payload.get("kind", "")),
            changed=list(changed), payload=json.dumps(payload, sort_keys=True),
            source=source)
        self.write("/opc/events", msg, time_s)

    def record_opc_state(self, opc: OPC, time_s: float) -> None:
        """``/opc/events`` of kind ``present``: every entity the store holds now (so that
        a bag started after the store replays from a full state)."""
        for payload in opc.snapshot()["entities"]:
            stamp = payload.get("stamp") or {}
            self._write_entity(time_s, 0, "present", int(payload.get("id") or 0), payload,
                               (), str(stamp.get("source", "")))

    def watch_opc(self, opc: OPC, time_s: float | None = None) -> None:
        """Record what ``opc`` holds now (at ``time_s`` [s], default the recorder's
        clock), then every change event until :meth:`close`."""
        with self._lock:
            now = time_s if time_s is not None else (self._clock() if self._clock else 0.0)
            self.record_opc_state(opc, now)
            self._unsubscribe.append(opc.subscribe(self.record_opc_event))

    def record_line(self, time_s: float, speaker: str, text: str) -> None:
        """``/dialogue``: one line said (``robot``) or heard (``partner``)."""
        self.write("/dialogue", self.message(msgtype("DialogueLine"),
                                             header=self._header(time_s), speaker=speaker,
                                             text=text), time_s)

    def record_pps(self, time_s: float, points: Iterable[Any]) -> None:
        """``/pps/activations``: one message per :class:`~pps_bt.pps.PPSPoint` (side,
        part, link, activation, ``p_root`` [m], ``n_root``, tactile) in ``root_link``."""
        for p in points:
            pos, n = np.asarray(p.p_root, dtype=float), np.asarray(p.n_root, dtype=float)
            self.write("/pps/activations", self.message(
                msgtype("PPSActivation"), header=self._header(time_s, ROOT_FRAME),
                side=str(p.side), body_part=str(p.part), link=str(p.link),
                activation=float(p.activation),
                point=self.message("geometry_msgs/msg/Point", x=pos[0], y=pos[1], z=pos[2]),
                normal=self.message("geometry_msgs/msg/Vector3", x=n[0], y=n[1], z=n[2]),
                tactile=bool(p.tactile)), time_s)

    def record_command(self, time_s: float, arm: str, command: Any) -> None:
        """``/control/command``: a :class:`~pps_bt.control.ControlCommand` (joint names,
        qdot, lower and upper bounds [rad/s], q_ref [rad], status) of one arm."""
        status = command.status
        self.write("/control/command", self.message(
            msgtype("ControlCommand"), header=self._header(time_s), arm=arm,
            joint_names=list(command.joint_names),
            qdot=np.asarray(command.qdot, dtype=np.float64),
            lower=np.asarray(command.lower, dtype=np.float64),
            upper=np.asarray(command.upper, dtype=np.float64),
            q_ref=np.asarray(command.q_ref, dtype=np.float64),
            status=str(getattr(status, "name", status)), message=str(command.message),
            active_points=int(command.active_points)), time_s)

    # ------------------------------------------------------------------ the loop
    def on_period(self, obs: _Observation) -> None:
        """A runtime reactive callback (``runtime.add_reactive(recorder.on_period, ...)``):
        joint states, link poses and camera images at their rates, then a flush when
        ``flush_period_s`` has passed."""
        now = float(obs.time)
        if self._joint_rate.due(now):
            self.record_joint_state(now, obs.q, obs.dq)
        backend = self.backend
        if backend is not None:
            if self._tf_rate.due(now):
                self.record_tf(now, backend.link_poses())
            if self._camera_rate.due(now):
                names = self.config.cameras
                for name in backend.camera_names if names is None else names:
                    self.record_camera(backend.camera(name))
        self.maybe_flush(now)

    def maybe_flush(self, now_s: float) -> None:
        """:meth:`flush` if ``flush_period_s`` [s] of sim time passed since the last."""
        if now_s - self._last_flush_s >= self.config.flush_period_s - 1e-9:
            self.flush()
            self._last_flush_s = now_s

    def flush(self) -> None:
        """Put everything written so far on disk: a run killed after this reads up to
        here."""
        with self._lock:
            if self._closed:
                return
            # rosbags (0.10, 0.11) has no public flush: close the pending MCAP chunk, or
            # commit the SQLite transaction, through the storage plugin's own members
            storage: Any = self._writer.storage
            if self.storage == "mcap":
                if storage.chunk.bio.tell():
                    storage.close_chunk()
                storage.bio.flush()  # to the OS: survives a killed process (no fsync:
                # a power cut may lose the last flush; fsync costs ms per call here)
            else:
                storage.conn.commit()

    def close(self) -> None:
        """Stop watching, write the index and ``metadata.yaml``; idempotent."""
        with self._lock:
            if self._closed:
                return
            for unsubscribe in self._unsubscribe:
                unsubscribe()
            self._unsubscribe.clear()
            self._closed = True
            self._writer.close()

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

