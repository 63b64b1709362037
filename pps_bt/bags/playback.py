"""Playback: a recorded run served as a :class:`~pps_bt.robot.RobotBackend`, and replay.

:class:`BagPlayback` plays a bag back as the robot: its clock is the bag's sim time,
advanced one control period per :meth:`~BagPlayback.step` (as fast as possible, or at
real time), with seek and a time window. Observations come from the recording, held from
the last sample at or before the clock (zero-order hold): joints from ``/joint_states``,
link and camera poses from ``/tf``, eye images and intrinsics from ``/<camera>/image_raw``
and ``/<camera>/camera_info``, skin from ``/skin/pressures``. Commands
(:meth:`~BagPlayback.set_joint_references`, hand closure, gaze) are **recorded, not
executed**: playback is open loop, so what the robot sees next is what it saw in the run,
whatever replayed code commands. :attr:`BagPlayback.issued` keeps them for the report.

:func:`replay` drives the same knowledge, tree, skill and controller code as the run
against a playback, without the simulator, and writes the replayed run as a new bag:

* ``level="opc"`` (perception level): the recorded OPC events of perception
  (:class:`OpcFeed`; the tree's own writes, sources ``tree*``, are left to the replayed
  tree) are applied to a fresh OPC at their times;
* ``level="sensor"``: the people are perceived again by a
  :class:`~pps_bt.perception.PerceptionNode` on the recorded left-eye frames (an oracle
  people source over the recorded ``/truth/partner``, gated by each frame as a camera
  is). With both eyes recorded, the objects are perceived again too, by the object stage
  of the recipe's module (its ``object_stage()``) on depth from the recorded stereo pair,
  and the recorded object events are not applied; relations (and, with one eye, the
  objects) come from the recorded events. The bag must hold the eye images.

Each task the run started (``/run/task``) is rebuilt by its recipe (``module:function``,
a :data:`TreeRecipe`; or the tree named by ``tree``) and run by a
:class:`~pps_bt.behaviors.Runtime` from the time it started; the partner's recorded
lines are heard at their times. The :class:`ReplayReport` compares the replayed commands
with the recorded ones (per joint max and median difference of the references) and each
tree's outcome with the recorded one, and says that the replay is open loop.

Frames and units: robot root frame [m], radians, sim time [s].
"""

from __future__ import annotations

import bisect
import copy
import dataclasses
import importlib
import json
import math
import os
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import py_trees
from scipy.spatial.transform import Rotation

from pps_bt.bags.errors import BagConfigError, BagError
from pps_bt.bags.fast_tf import TFEncoder
from pps_bt.bags.folder import remove_bag
from pps_bt.bags.reader import BagReader
from pps_bt.bags.recorder import BAG_FORMAT, ROOT_FRAME, BagRecorder, RecorderConfig
from pps_bt.bags.recording_backend import RecordingBackend
from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC, entity_from_json
from pps_bt.robot.backend import CameraFrame

__all__ = [
    "BagPlayback", "IssuedCommand", "OpcFeed", "RecordedTask", "ReplayError",
    "ReplayReport", "ReplayResult", "ReplaySetup", "TREE_ALIASES", "TreeRecipe",
    "TaskOutcome", "JointDifference", "check_format", "recorded_tasks", "replay",
]

Level = Literal["opc", "sensor"]
_EPS = 1e-9
_TREE_SOURCES = ("tree",)
"""OPC sources the tree writes itself (``tree``, ``tree.pps_context``): not replayed."""


class ReplayError(BagError):
    """A bag cannot be replayed as asked (a topic or recipe missing, an older format)."""


@dataclass(frozen=True)
class IssuedCommand:
    """A command replayed code gave the playback (recorded, not executed).

    Attributes:
        time_s: the playback clock when it was given [s].
        kind: ``joints`` (references [rad]), ``hand`` (closure [0, 1]) or ``gaze``
            (fixation point [m]; empty: released).
        values: ``joint -> rad``, ``side -> closure``, or ``x, y, z -> m``.
    """

    time_s: float
    kind: str
    values: Mapping[str, float]


def _pose(t: Any) -> np.ndarray:
    q = t.transform.rotation
    p = t.transform.translation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = (p.x, p.y, p.z)
    return T


class _Held:
    """Samples of one stream at sorted times: the last one at or before t.

    The index found last is kept: a clock that moves one period at a time finds the same
    sample or the next one, without a search (what ``np.searchsorted(times, t + eps,
    side="right") - 1`` returns, as a bisection does on a jump)."""

    def __init__(self, times: Sequence[float], values: Sequence[Any]) -> None:
        self.times = np.asarray(times, dtype=float)
        self._times: list[float] = self.times.tolist()
        self.values = list(values)
        self._k = -1

    def at(self, t: float) -> Any:
        if not self.values:
            return None
        return self.values[max(self.index(t), 0)]

    def index(self, t: float) -> int:
        ts, k, x = self._times, self._k, t + _EPS
        n = len(ts)
        for j in (k, k + 1):
            if (j < 0 or (j < n and ts[j] <= x)) and (j + 1 >= n or x < ts[j + 1]):
                self._k = j
                return j
        self._k = bisect.bisect_right(ts, x) - 1
        return self._k


class BagPlayback:
    """A recorded run as a :class:`~pps_bt.robot.RobotBackend` (see the module docstring).

    Args:
        bag: the bag (a folder, file or open :class:`BagReader`).
        start_s: where playback starts [s] (default: the first joint state).
        end_s: where it ends [s] (default: the bag's last message); :attr:`finished` then.
        realtime: pace :meth:`step` to the wall clock (default: as fast as possible).
        control_dt: the control period [s]; default: the bag's ``pps_bt.control_dt``
            metadata, else the median spacing of ``/joint_states``.

    Raises:
        ReplayError: the bag holds no ``/joint_states`` (nothing to play).
    """

    def __init__(self, bag: BagReader | str | os.PathLike[str], *, start_s: float | None = None,
                 end_s: float | None = None, realtime: bool = False,
                 control_dt: float | None = None) -> None:
        self.bag = bag if isinstance(bag, BagReader) else BagReader(bag)
        if "/joint_states" not in self.bag.topics:
            raise ReplayError(f"{self.bag.path} holds no /joint_states: playback needs the "
                              "robot's joints (record with joint_states_hz None or > 0)")
        js = list(self.bag.messages("/joint_states"))
        names = tuple(str(n) for n in js[0].message.name)
        self._joint_names = names
        self._q = _Held([m.time_s for m in js], [dict(zip(names, np.asarray(
            m.message.position, dtype=float).tolist(), strict=True)) for m in js])
        self._dq = _Held([m.time_s for m in js], [
            dict(zip(names, np.asarray(m.message.velocity, dtype=float).tolist(), strict=True))
            if len(m.message.velocity) == len(names) else dict.fromkeys(names, 0.0) for m in js])
        dt = control_dt
        if dt is None:
            meta = self.bag.custom_data.get("pps_bt.control_dt")
            dt = float(meta) if meta else (float(np.median(np.diff(self._q.times)))
                                           if len(js) > 1 else 0.02)
        if not (math.isfinite(dt) and dt > 0):
            raise BagConfigError(f"control_dt = {dt!r} must be a finite period > 0 [s]")
        self._dt = float(dt)
        links_t: list[float] = []
        links: list[tuple[tuple[str, ...], np.ndarray]] = []  # frames, (N, 4, 4) poses
        optical: dict[str, tuple[list[float], list[np.ndarray]]] = {}
        encoder: TFEncoder | None = None
        for time_s, data in (self.bag.raw("/tf") if "/tf" in self.bag.topics else ()):
            fast = encoder.decode(data) if encoder is not None else None
            if fast is not None and encoder is not None:  # the robot's links, as recorded
                links_t.append(time_s)
                links.append((encoder.names, fast[1]))
                continue
            frames = {str(t.child_frame_id): t for t in self.bag.decode("/tf", data).transforms}
            if len(frames) == 1 and next(iter(frames)).endswith("_optical"):
                name, t = next(iter(frames.items()))
                times, poses = optical.setdefault(name[: -len("_optical")], ([], []))
                times.append(time_s)
                poses.append(_pose(t))
            else:
                links_t.append(time_s)
                links.append((tuple(frames), np.array([_pose(t) for t in frames.values()])
                              .reshape(-1, 4, 4)))
                encoder = TFEncoder(ROOT_FRAME, tuple(frames))
        self._links = _Held(links_t, links)
        self._optical = {k: _Held(*v) for k, v in optical.items()}
        self._images: dict[str, _Held] = {}
        self._info: dict[str, _Held] = {}
        for topic in self.bag.topics:
            if topic.endswith("/image_raw"):
                cam = topic.strip("/").split("/")[0]
                msgs = list(self.bag.messages(topic))
                self._images[cam] = _Held([m.time_s for m in msgs], [m.message for m in msgs])
                info_topic = f"/{cam}/camera_info"
                if info_topic in self.bag.topics:
                    infos = list(self.bag.messages(info_topic))
                    self._info[cam] = _Held([m.time_s for m in infos],
                                            [np.asarray(m.message.k, dtype=float).reshape(3, 3)
                                             for m in infos])
        skin = list(self.bag.messages("/skin/pressures")) if "/skin/pressures" in \
            self.bag.topics else []
        self._skin = _Held([m.time_s for m in skin], [dict(zip(
            (str(n) for n in m.message.taxels), np.asarray(m.message.pressures, dtype=float)
            .tolist(), strict=True)) for m in skin])
        from pps_bt.robot import all_taxels

        self._taxels = tuple(t.name for t in all_taxels())
        self._skin_k = -2  # the sample _skin_full holds (-2: none yet)
        self._skin_full: dict[str, float] = {}
        first = float(self._q.times[0])
        self.start_s = first if start_s is None else float(start_s)
        self.end_s = self.bag.end_s if end_s is None else float(end_s)
        if not (math.isfinite(self.start_s) and math.isfinite(self.end_s)
                and self.start_s <= self.end_s):
            raise BagConfigError(f"window [{start_s}, {end_s}] s must be finite times with "
                                 f"start <= end inside the bag ({self.bag.start_s:.3f} .. "
                                 f"{self.bag.end_s:.3f} s)")
        # the run's own clock values (exact floats), when recorded: see step()
        self._clock: list[float] = sorted(float(m.message.time_s) for m in self.bag.messages(
            "/clock/sim")) if "/clock/sim" in self.bag.topics else []
        self.realtime = bool(realtime)
        self._t = self._exact(self.start_s)
        self._wall0: float | None = None
        self.issued: list[IssuedCommand] = []
        """Every command given, in order (never executed: playback is open loop)."""

    # ------------------------------------------------------------------ clock
    @property
    def time(self) -> float:
        """The playback clock, the bag's sim time [s]."""
        return self._t

    @property
    def control_dt(self) -> float:
        """The control period [s]."""
        return self._dt

    @property
    def finished(self) -> bool:
        """The clock has reached the window's end."""
        return self._t >= self.end_s - _EPS

    def _exact(self, t: float) -> float:
        """The recorded clock value within half a period of ``t`` (the sim's clock sums
        its steps in floating point: 9.959999999999978, not 9.96), else ``t``."""
        c = self._clock
        n = len(c)
        if not n:
            return t
        if n == 1:
            best = c[0]
        else:
            k = min(max(bisect.bisect_left(c, t), 1), n - 1)
            best = c[k - 1] if abs(c[k - 1] - t) <= abs(c[k] - t) else c[k]
        return best if abs(best - t) < 0.5 * self._dt else t

    def seek(self, time_s: float) -> None:
        """Move the clock to ``time_s`` [s] (inside the window)."""
        t = float(time_s)
        if not (math.isfinite(t) and self.start_s - _EPS <= t <= self.end_s + _EPS):
            raise BagConfigError(f"seek to {time_s!r} s: outside the window "
                                 f"[{self.start_s:.3f}, {self.end_s:.3f}] s")
        self._t = self._exact(t)
        self._wall0 = None

    def step(self) -> float:
        """Advance one control period (waiting for the wall clock when ``realtime``);
        returns the new time [s]. Nothing is applied: the recording goes on as it was."""
        self._t = self._exact(
            self.start_s + round((self._t - self.start_s) / self._dt + 1) * self._dt)
        if self.realtime:
            now = _time.perf_counter()
            if self._wall0 is None:
                self._wall0 = now - (self._t - self.start_s)
            lag = (self._t - self.start_s) - (now - self._wall0)
            if lag > 0:
                _time.sleep(lag)
        return self._t

    # ------------------------------------------------------------------ observations
    @property
    def joint_names(self) -> tuple[str, ...]:
        """The recorded joints, in the bag's order."""
        return self._joint_names

    def _pick(self, values: Mapping[str, float], names: Iterable[str] | None) -> dict[str, float]:
        if names is None:
            return dict(values)
        wanted = list(names)
        unknown = [n for n in wanted if n not in values]
        if unknown:
            raise ConfigurationError(f"joints {unknown} are not in the bag; it holds "
                                     f"{list(self._joint_names)}")
        return {n: values[n] for n in wanted}

    def joint_positions(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Recorded joint positions at the clock ``name -> rad``."""
        return self._pick(self._q.at(self._t), names)

    def joint_velocities(self, names: Iterable[str] | None = None) -> dict[str, float]:
        """Recorded joint velocities at the clock ``name -> rad/s``."""
        return self._pick(self._dq.at(self._t), names)

    def link_poses(self) -> dict[str, np.ndarray]:
        """Recorded ``link -> T_root_link`` (4, 4) [m] (the last ``/tf`` at or before
        the clock).

        Raises:
            ReplayError: the bag holds no link poses on ``/tf``.
        """
        names, T = self._link_sample()
        return dict(zip(names, T.copy(), strict=True))  # one copy; yours to change

    def _link_sample(self) -> tuple[tuple[str, ...], np.ndarray]:
        sample: tuple[tuple[str, ...], np.ndarray] | None = self._links.at(self._t)
        if sample is None:
            raise ReplayError(f"{self.bag.path} holds no link poses on /tf: record with "
                              "tf_hz > 0")
        return sample

    def hand_pose(self, side: str) -> np.ndarray:
        """Recorded ``T_root_hand`` (4, 4) of ``{r,l}_hand_dh`` [m]."""
        if side not in ("right", "left"):
            raise ConfigurationError(f"hand side {side!r} must be 'right' or 'left'")
        names, T = self._link_sample()
        name = f"{side[0]}_hand_dh"
        if name not in names:
            raise ReplayError(f"/tf of {self.bag.path} has no frame {name}")
        out: np.ndarray = T[names.index(name)].copy()
        return out

    @property
    def camera_names(self) -> tuple[str, ...]:
        """The cameras whose images the bag holds (empty without images)."""
        return tuple(sorted(self._images))

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        """The last recorded image of ``name`` at or before the clock, with its recorded
        intrinsics and optical pose (``depth`` is not recorded: asking for it raises).

        Raises:
            ConfigurationError: an unknown camera, or ``depth=True``.
            ReplayError: no image of it yet at this time.
        """
        if name not in self._images:
            raise ConfigurationError(f"no camera {name!r} in the bag; cameras: "
                                     f"{list(self.camera_names)} (record with camera_hz > 0)")
        if depth:
            raise ConfigurationError("bags hold no depth images; ask camera(name) without depth")
        k = self._images[name].index(self._t)
        if k < 0:
            raise ReplayError(f"no {name} image at or before t = {self._t:.3f} s")
        msg = self._images[name].values[k]
        stamp = float(self._images[name].times[k])
        image = np.asarray(msg.data, dtype=np.uint8).reshape(int(msg.height), int(msg.width), 3)
        K = self._info[name].at(stamp) if name in self._info else None
        T = self._optical[name].at(stamp) if name in self._optical else None
        if K is None or T is None:
            raise ReplayError(f"{name}: the bag lacks its camera_info or its optical frame "
                              f"{name}_optical on /tf")
        return CameraFrame(name, image, K, T, stamp)

    def skin_pressures(self) -> dict[str, float]:
        """Recorded ``taxel -> pressure`` [0, 1] (0 where not pressed; all 0 if the bag
        has no ``/skin/pressures``)."""
        k = self._skin.index(self._t) if self._skin.values else -1
        if k != self._skin_k:  # every taxel of the sample, built once per sample
            full = dict.fromkeys(self._taxels, 0.0)
            if self._skin.values:
                full.update(self._skin.values[max(k, 0)])
            self._skin_k, self._skin_full = k, full
        return dict(self._skin_full)

    # ------------------------------------------------------------------ commands (logged)
    def set_joint_references(self, refs: Mapping[str, float]) -> None:
        """Log joint references [rad] (not executed). Unknown names or non-finite values
        raise :class:`~pps_bt.errors.ConfigurationError`, as on the robot."""
        values = {str(k): float(v) for k, v in refs.items()}
        unknown = [k for k in values if k not in self._joint_names]
        if unknown:
            raise ConfigurationError(f"unknown joints {unknown}; known {list(self._joint_names)}")
        if not all(math.isfinite(v) for v in values.values()):
            raise ConfigurationError(f"joint references {values} must be finite [rad]")
        self.issued.append(IssuedCommand(self._t, "joints", values))

    def set_hand_closure(self, side: str, closure: float) -> None:
        """Log a hand closure (0 open .. 1 closed; not executed)."""
        if side not in ("right", "left") or not 0.0 <= float(closure) <= 1.0:
            raise ConfigurationError(f"hand closure ({side!r}, {closure!r}): side right or "
                                     "left, closure in [0, 1]")
        self.issued.append(IssuedCommand(self._t, "hand", {side: float(closure)}))

    def set_gaze(self, p_root: Sequence[float] | np.ndarray | None) -> None:
        """Log a gaze point [m] (None: released; not executed)."""
        values = {} if p_root is None else dict(zip("xyz", (float(v) for v in p_root),
                                                    strict=True))
        self.issued.append(IssuedCommand(self._t, "gaze", values))


# ---------------------------------------------------------------------------- OPC feed
class OpcFeed:
    """The recorded OPC events (``/opc/events``) applied to a live OPC as time passes.

    Entities are matched by name (the replayed store numbers them itself). Events whose
    source starts with one of ``skip_sources`` (default: the tree's own writes) are not
    applied; ``kinds`` limits the entity kinds replayed (None: all).

    Raises:
        ReplayError: the bag holds no ``/opc/events``.
    """

    def __init__(self, bag: BagReader, *, skip_sources: Sequence[str] = _TREE_SOURCES,
                 kinds: Iterable[str] | None = None) -> None:
        if "/opc/events" not in bag.topics:
            raise ReplayError(f"{bag.path} holds no /opc/events: record with "
                              "recorder.watch_opc(opc) to replay at OPC level")
        wanted = None if kinds is None else frozenset(kinds)
        self._events = [m.message for m in bag.messages("/opc/events")
                        if not str(m.message.source).startswith(tuple(skip_sources))
                        and (wanted is None or str(m.message.entity_kind) in wanted)]
        self._events.sort(key=lambda e: (float(e.time_s), int(e.seq)))
        self._times = np.array([float(e.time_s) for e in self._events])
        self._time_list: list[float] = self._times.tolist()
        # the payloads parsed once, here, rather than one by one while the clock runs
        self._payloads: list[Any] = []
        for e in self._events:
            try:
                self._payloads.append(json.loads(e.payload))
            except ValueError as exc:  # reported when the event is due, as before
                self._payloads.append(exc)
        self._next = 0
        self._reapplied = False
        self._names: dict[int, str] = {}
        self.applied = 0
        """Events applied so far."""
        self.skipped: list[str] = []
        """Events that could not be applied, with why (a relation naming a removed
        entity, ...)."""

    def seek(self, time_s: float) -> None:
        """Skip (without applying) the events before ``time_s`` [s]."""
        self._next = int(np.searchsorted(self._times, time_s - _EPS, side="left"))
        self._reapplied = True  # an event may be applied again: hand the store copies

    def apply_until(self, opc: OPC, time_s: float) -> int:
        """Apply every event stamped at or before ``time_s`` [s] not applied yet;
        returns how many were applied."""
        n = 0
        events = self._events
        times = self._time_list
        while self._next < len(events) and times[self._next] <= time_s + _EPS:
            self._apply(opc, events[self._next], self._payloads[self._next])
            self._next += 1
            n += 1
        self.applied += n
        return n

    def _apply(self, opc: OPC, ev: Any, parsed: Any) -> None:
        kind, rid = str(ev.kind), int(ev.id)
        source = str(ev.source) or "replay"
        try:
            if isinstance(parsed, ValueError):
                raise parsed
            payload = copy.deepcopy(parsed) if self._reapplied else parsed
            if kind == "removed":
                name = self._names.pop(rid, str(payload.get("name", "")))
                if name in opc:
                    opc.delete(name, source=source)
                return
            name = self._names.get(rid, str(payload.get("name", "")))
            if kind == "changed" and name in opc:
                # the changed fields only, in their JSON form (the store validates them)
                extra = payload.get("properties") or {}
                changes = {str(f): payload[f] if f in payload else extra.get(f)
                           for f in ev.changed if f not in ("id", "stamp", "kind")}
                opc.set(name, source=source, **changes)
                self._names[rid] = str(payload.get("name", name))
                return
            entity = entity_from_json(payload)
            if name not in opc:
                fresh = dataclasses.replace(entity, id=None, stamp=None)
                opc.add(fresh, source=source)
            else:
                changed = list(ev.changed) if kind == "changed" else \
                    [f for f in entity.field_names() if f != "name"] + list(entity.properties)
                props: dict[str, Any] = {}
                typed = set(entity.field_names())
                for f in changed:
                    f = str(f)
                    if f in ("id", "stamp", "kind"):
                        continue
                    props[f] = getattr(entity, f) if f in typed else entity.properties.get(f)
                if kind == "changed" and entity.name != name:
                    props["name"] = entity.name
                opc.set(name, source=source, **props)
            self._names[rid] = entity.name
        except (ConfigurationError, ValueError, KeyError, TypeError) as exc:
            self.skipped.append(f"t = {float(ev.time_s):.3f} s {kind} {ev.name!r}: {exc}")


# ---------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class RecordedTask:
    """A tree the recorded run started (``/run/task``) and how it ended.

    Attributes:
        tree: the task's tree kind (``give``, ``receive``).
        object: the task's object.
        line: the partner line that asked for it.
        recipe: ``module:function`` that builds it.
        start_s: when it started [s]; end_s: its last recorded tick [s].
        outcome: the root's status at its last recorded tick (``SUCCESS``, ``FAILURE``,
            ``RUNNING`` (cut off by a time limit or a stop), ``INVALID``), or ``not
            ticked``.
        root: the root node's name (empty when not ticked).
    """

    tree: str
    object: str
    line: str
    recipe: str
    start_s: float
    end_s: float
    outcome: str
    root: str


def recorded_tasks(bag: BagReader) -> list[RecordedTask]:
    """The tasks of a bag, in order, with their recorded outcomes.

    Raises:
        ReplayError: the bag has no ``/run/task`` (recorded by pps-bt-bag/1 or by a
            recorder not wired to a run).
    """
    if "/run/task" not in bag.topics:
        fmt = bag.format or "no pps_bt.format"
        raise ReplayError(
            f"{bag.path} ({fmt}) has no /run/task, so the trees it ran cannot be rebuilt: "
            "record the run again with this pps-bt (pps_bt.experiments.run_bag."
            "attach_recorder writes it)")
    starts = list(bag.messages("/run/task"))
    ticks = list(bag.messages("/tree/status")) if "/tree/status" in bag.topics else []
    out = []
    for k, m in enumerate(starts):
        t0 = m.time_s
        t1 = starts[k + 1].time_s if k + 1 < len(starts) else math.inf
        mine = [x for x in ticks if t0 - _EPS <= x.time_s < t1 - _EPS]
        last = mine[-1] if mine else None
        outcome = str(last.message.statuses[0]) if last is not None else "not ticked"
        out.append(RecordedTask(str(m.message.tree), str(m.message.object),
                                str(m.message.line), str(m.message.recipe), t0,
                                last.time_s if last is not None else t0, outcome,
                                str(last.message.tree) if last is not None else ""))
    return out


@dataclass
class ReplaySetup:
    """What a :data:`TreeRecipe` gets to build a task's tree.

    Attributes:
        task: the recorded task (its tree kind, object, line).
        tree: the tree asked for (``give``, ``receive``; the task's own by default).
        backend: the robot: the playback behind the replay's recording layer
            (:class:`~pps_bt.bags.RecordingBackend`; ``backend.inner`` is the playback).
        opc: the replayed OPC.
        runtime: the runtime that will run the tree (register arms on it once: see
            :attr:`shared`).
        clouds: ``object -> (N, 3)`` points [m] the run's perception gave the planner
            (recorded on ``/perception/clouds/<object>``); raises KeyError when none.
        viewpoint: the camera position of those clouds [m], or None.
        shared: kept across the tasks of one replay (a recipe keeps its arms here:
            they are built and registered once).
        arms: ``side -> arm`` whose commands and PPS points the replayed bag records.
    """

    task: RecordedTask
    tree: str
    backend: RecordingBackend
    opc: OPC
    runtime: Any
    clouds: Callable[[str], np.ndarray]
    viewpoint: Callable[[], tuple[float, float, float] | None]
    shared: dict[str, Any] = field(default_factory=dict)
    arms: dict[str, Any] = field(default_factory=dict)


TreeRecipe = Callable[[ReplaySetup], py_trees.behaviour.Behaviour]
"""Builds a task's tree over a replay (``module:function`` in ``/run/task``)."""

TREE_ALIASES: dict[str, str] = {"give_tree": "give", "receive_tree": "receive",
                                "give": "give", "receive": "receive"}
"""Tree names :func:`replay` accepts (the trees of :mod:`pps_bt.behaviors.trees`)."""


MOVED_RECIPES: dict[str, str] = {
    "pps_bt.experiments.run_bag:handover_tree": "pps_bt.experiments.replay_tree:handover_tree",
}
"""Recipes that bags of earlier pps-bt versions name, and where they live now."""


def _load_recipe(recipe: str) -> TreeRecipe:
    module, _, name = MOVED_RECIPES.get(recipe, recipe).partition(":")
    if not module or not name:
        raise ReplayError(f"tree recipe {recipe!r} is not 'module:function'")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ReplayError(f"tree recipe {recipe!r} cannot be loaded ({exc}); is the "
                          "package that recorded the bag installed?") from exc
    if not callable(fn):
        raise ReplayError(f"tree recipe {recipe!r} is not a function")
    out: TreeRecipe = fn
    return out


# ---------------------------------------------------------------------------- report
@dataclass(frozen=True)
class JointDifference:
    """Replayed vs recorded references of one joint (or hand closure, gaze).

    Attributes:
        name: the joint (``r_elbow``), ``hand:<side>`` or ``gaze``.
        samples: recorded commands compared.
        max_abs, median_abs: their differences [rad] (closure: [0, 1]; gaze: [m]).
        missing: recorded commands with no replayed one before them.
    """

    name: str
    samples: int
    max_abs: float
    median_abs: float
    missing: int


@dataclass(frozen=True)
class TaskOutcome:
    """One task: the recorded outcome and the replayed one.

    Attributes:
        tree: the tree replayed; object: its object; start_s: when it started [s].
        recorded: the recorded root status at its last tick; replayed: the replayed
            root's (``SUCCESS``, ``FAILURE``, ``RUNNING`` when cut at the recorded end).
        runtime_outcome: the replayed runtime's outcome (``success``, ``failure``,
            ``time_limit``, ``stopped``).
    """

    tree: str
    object: str
    start_s: float
    recorded: str
    replayed: str
    runtime_outcome: str

    @property
    def same(self) -> bool:
        """The replayed root ended as the recorded one did."""
        return self.recorded == self.replayed


@dataclass(frozen=True)
class ReplayReport:
    """What a replay did and how it compares with the recording.

    Attributes:
        bag: the recorded bag; level: ``opc`` or ``sensor``.
        open_loop: always True: commands were recorded and compared, not executed.
        tasks: each task's recorded and replayed outcome.
        joints: per joint (and hand, gaze) the command differences.
        sim_s: sim time replayed [s]; wall_s: wall time the runtime took to run it [s]
            (building each task's tree and arms not counted: that is ``setup_s``).
        opc_events: recorded OPC events applied; skipped_events: those that failed.
        notes: what the replay could not reproduce, said plainly.
    """

    bag: str
    level: str
    open_loop: bool
    tasks: tuple[TaskOutcome, ...]
    joints: tuple[JointDifference, ...]
    sim_s: float
    wall_s: float
    opc_events: int
    skipped_events: tuple[str, ...]
    notes: tuple[str, ...]
    setup_s: float = 0.0

    @property
    def outcomes_match(self) -> bool:
        """Every task's replayed outcome is the recorded one."""
        return all(t.same for t in self.tasks)

    @property
    def speed_x(self) -> float:
        """Sim time replayed per wall second (× real time)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.inf

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        out: dict[str, Any] = dataclasses.asdict(self)
        out["outcomes_match"] = self.outcomes_match
        return out

    def format(self) -> str:
        """The report as short text."""
        lines = [f"replay of {self.bag} at {self.level} level: OPEN LOOP (the replayed "
                 "commands were recorded and compared, not executed; what the robot saw "
                 "is the recording)",
                 f"{self.sim_s:.2f} s of sim time in {self.wall_s:.2f} s wall "
                 f"({self.speed_x:.1f}x real time; {self.setup_s:.2f} s more to build the "
                 f"trees and arms), {self.opc_events} OPC events applied",
                 "compared: every recorded command (the arms' controllers step every "
                 "control period, as in the run) against the replayed one holding at its "
                 "time"]
        for t in self.tasks:
            mark = "same" if t.same else "DIFFERENT"
            lines.append(f"task {t.tree} {t.object!r} at {t.start_s:.2f} s: recorded "
                         f"{t.recorded}, replayed {t.replayed} ({t.runtime_outcome}): {mark}")
        if self.joints:
            lines.append(f"{'command':<18} {'n':>5} {'max |d|':>9} {'median |d|':>11} "
                         f"{'missing':>7}")
            for j in self.joints:
                lines.append(f"{j.name:<18} {j.samples:>5} {j.max_abs:>9.4f} "
                             f"{j.median_abs:>11.4f} {j.missing:>7}")
        lines.extend(f"note: {n}" for n in self.notes)
        if self.skipped_events:
            lines.append(f"{len(self.skipped_events)} OPC events not applied, first: "
                         f"{self.skipped_events[0]}")
        return "\n".join(lines)


@dataclass(frozen=True)
class ReplayResult:
    """A replay's output: the replayed run's bag and the comparison report."""

    bag_path: Path
    report: ReplayReport


def _compare(recorded: Mapping[str, list[tuple[float, float]]],
             replayed: Mapping[str, list[tuple[float, float]]]) -> tuple[JointDifference, ...]:
    """Each recorded sample against the replayed value holding at its time."""
    out = []
    for name in sorted(recorded):
        rec = recorded[name]
        rep = replayed.get(name, [])
        times = np.array([t for t, _ in rep])
        values = np.array([v for _, v in rep])
        diffs, missing = [], 0
        for t, v in rec:
            k = int(np.searchsorted(times, t + _EPS, side="right")) - 1 if len(rep) else -1
            if k < 0:
                missing += 1
            else:
                diffs.append(abs(float(values[k]) - v))
        d = np.asarray(diffs)
        out.append(JointDifference(name, len(diffs), float(d.max()) if d.size else math.nan,
                                   float(np.median(d)) if d.size else math.nan, missing))
    return tuple(out)


def _recorded_commands(bag: BagReader, windows: Sequence[tuple[float, float]]
                       ) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}

    def inside(t: float) -> bool:
        return any(a - _EPS <= t <= b + _EPS for a, b in windows)

    if "/control/command" in bag.topics:
        for m in bag.messages("/control/command"):
            if inside(m.time_s):
                for name, q in zip(m.message.joint_names, m.message.q_ref, strict=True):
                    out.setdefault(str(name), []).append((m.time_s, float(q)))
    if "/control/hand_closure" in bag.topics:
        for m in bag.messages("/control/hand_closure"):
            if inside(m.time_s):
                out.setdefault(f"hand:{m.message.side}", []).append(
                    (m.time_s, float(m.message.closure)))
    return out


def _replayed_commands(issued: Sequence[IssuedCommand], recorded: Mapping[str, Any]
                       ) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}
    for c in issued:
        if c.kind == "joints":
            for name, v in c.values.items():
                if name in recorded:
                    out.setdefault(name, []).append((c.time_s, v))
        elif c.kind == "hand":
            for side, v in c.values.items():
                out.setdefault(f"hand:{side}", []).append((c.time_s, v))
    return out


# ---------------------------------------------------------------------------- replay
def check_format(bag: BagReader) -> list[str]:
    """Notes on the bag's format; raises for a bag replay cannot trust.

    Raises:
        ReplayError: a bag without pps-bt's format string (foreign), or of another
            version than :data:`~pps_bt.bags.BAG_FORMAT`.
    """
    fmt = bag.format
    if fmt is None:
        if bag.complete:
            raise ReplayError(
                f"{bag.path} has no pps_bt.format in its metadata.yaml custom_data: it was "
                "not recorded by pps-bt (a foreign rosbag2 bag); replay needs a pps-bt bag")
        return [f"{bag.path} was salvaged (no metadata.yaml): its format is not known; "
                "read up to the writer's last flush"]
    if fmt != BAG_FORMAT:
        raise ReplayError(
            f"{bag.path} is a {fmt} bag; this pps-bt reads {BAG_FORMAT} for replay "
            "(older bags lack /run/task, skin and scene topics): record the run again "
            "(pps-bt run DIALOGUE) or replay it with the pps-bt version that wrote it")
    return []


def _clouds(bag: BagReader) -> Callable[[float], Callable[[str], np.ndarray]]:
    clouds: dict[str, list[tuple[float, np.ndarray]]] = {}
    prefix = "/perception/clouds/"
    for topic in bag.topics:
        if topic.startswith(prefix):
            for m in bag.messages(topic):
                data = np.frombuffer(bytes(m.message.data), dtype=np.float32)
                clouds.setdefault(topic[len(prefix):], []).append(
                    (m.time_s, data.reshape(-1, 3).astype(float)))

    def at(now: float) -> Callable[[str], np.ndarray]:
        def cloud(name: str) -> np.ndarray:
            got = [c for t, c in clouds.get(name, []) if t <= now + _EPS]
            if not got:
                from pps_bt.behaviors import GoalUnavailable

                raise GoalUnavailable(f"the bag holds no point cloud of {name!r} by "
                                      f"t = {now:.3f} s")
            return got[-1]
        return cloud
    return at


def replay(bag: BagReader | str | os.PathLike[str], *, tree: str | None = None,
           level: Level = "opc", out: Path, realtime: bool = False,
           start_s: float | None = None, end_s: float | None = None) -> ReplayResult:
    """Replay a recorded run without the simulator (see the module docstring).

    Args:
        bag: the recorded bag.
        tree: the tree to run for every task (a name of :data:`TREE_ALIASES`); None: each
            task's recorded tree, rebuilt by its recipe.
        level: ``opc`` (recorded OPC events) or ``sensor`` (people perceived again from
            the recorded eye images).
        out: the folder the replayed run's bag (``out/bag``) and report
            (``out/replay.json``) go to (an earlier replay there is replaced).
        realtime: pace the playback to the wall clock.
        start_s, end_s: the time window [s]: tasks that start outside it are skipped.

    Raises:
        ReplayError: the bag cannot be replayed as asked (the message says what is
            missing and how to fix it).
        BagFormatError, BagNotFoundError: the bag cannot be read.
    """
    from pps_bt.behaviors import Runtime
    from pps_bt.dialogue import Conversation

    reader = bag if isinstance(bag, BagReader) else BagReader(bag)
    if level not in ("opc", "sensor"):
        raise BagConfigError(f"level {level!r} must be 'opc' or 'sensor'")
    notes = check_format(reader)
    if tree is not None and tree not in TREE_ALIASES:
        raise ReplayError(f"unknown tree {tree!r}; known: {sorted(TREE_ALIASES)}")
    tasks = recorded_tasks(reader)
    lo = -math.inf if start_s is None else float(start_s)
    hi = math.inf if end_s is None else float(end_s)
    tasks = [t for t in tasks if lo - _EPS <= t.start_s <= hi + _EPS]
    if not tasks:
        raise ReplayError(f"{reader.path} starts no task in [{lo}, {hi}] s: nothing to replay "
                          f"(tasks at {[round(t.start_s, 2) for t in recorded_tasks(reader)]})")
    for t in tasks:
        if t.outcome == "not ticked":
            raise ReplayError(f"the task {t.tree} {t.object!r} at {t.start_s:.2f} s has no "
                              "/tree/status ticks in the bag: the recording is cut short "
                              "or the tree was not recorded (bt.add_post_tick_handler("
                              "recorder.on_tick))")
    missing = [x for x in ("/joint_states", "/tf", "/opc/events") if x not in reader.topics]
    if level == "sensor" and "/left_eye/image_raw" not in reader.topics:
        missing.append("/left_eye/image_raw (record with camera_hz > 0)")
    if level == "sensor" and "/truth/partner" not in reader.topics:
        missing.append("/truth/partner")
    if missing:
        raise ReplayError(f"{reader.path} lacks {', '.join(missing)} for a {level}-level "
                          f"replay; it holds {sorted(reader.topics)}")
    recipes = {t.recipe: _load_recipe(t.recipe) for t in tasks}
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    bag_out = out_dir / "bag"
    remove_bag(bag_out, "choose another --out")
    end = min(hi, reader.end_s)
    # from the bag's start (or the window's): the arms' controllers then integrate from
    # the state the run's did, and the idle time before each task is replayed too
    playback = BagPlayback(reader, start_s=None if start_s is None else max(
        lo, reader.start_s), end_s=end, realtime=realtime)
    # the robot the replayed code drives: the playback behind the recording layer, which
    # writes the replayed run's commands and periods into its own bag
    backend = RecordingBackend(playback)
    opc = OPC(clock=lambda: backend.time)
    # sensor level with both eyes recorded: the objects too are perceived again, by the
    # object stage the recipe's module gives (object_stage()), on stereo depth
    objects = _object_stage(tasks[0].recipe) if level == "sensor" and \
        "/right_eye/image_raw" in reader.topics else None
    feed = OpcFeed(reader) if level == "opc" else OpcFeed(
        reader, kinds=("relation", "action") if objects is not None else
        ("object", "relation", "action"))
    feed.apply_until(opc, backend.time)
    if level == "sensor":
        notes.append("sensor level: people perceived again from the recorded left-eye frames "
                     "(oracle people source over /truth/partner, gated by each frame); "
                     + ("objects perceived again from the recorded stereo frames (the "
                        "recipe's object_stage on stereo depth); relations from the recorded "
                        "OPC events" if objects is not None else
                        "objects and relations from the recorded OPC events"))
        # the agents as they stood when the first task started (the robot's own agent)
        _seed_agents(reader, opc, backend.time)
    speech = Conversation()
    partner_lines = [(m.time_s, str(m.message.text)) for m in reader.messages("/dialogue")
                     if str(m.message.speaker) == "partner"] if "/dialogue" in reader.topics \
        else []
    for t_line, text in partner_lines:
        if t_line <= backend.time + _EPS:
            speech.tell(text, t_line)
    runtime = Runtime(backend, opc, speech=speech)
    told = {(t, x) for t, x in partner_lines if t <= backend.time + _EPS}

    def feed_step(now: float) -> None:
        feed.apply_until(opc, now)
        for t_line, text in partner_lines:
            if t_line <= now + _EPS and (t_line, text) not in told:
                told.add((t_line, text))
                speech.tell(text, t_line)

    runtime.add_perception(feed_step, name="bag events")
    if level == "sensor":
        _add_sensor_perception(runtime, reader, playback, opc, objects)
    recorder = BagRecorder(bag_out, config=RecorderConfig(tf_hz=0.0, joint_states_hz=0.0),
                           backend=playback)
    recorder.set_metadata("format_source", reader.format or "")
    recorder.set_metadata("replay_of", str(reader.path))
    recorder.set_metadata("replay_level", level)
    recorder.set_metadata("control_dt", repr(backend.control_dt))
    recorder.watch_opc(opc)
    truth = list(reader.messages("/truth/partner")) if "/truth/partner" in reader.topics else []
    truth_at = 0
    setup_shared: dict[str, Any] = {}
    arms: dict[str, Any] = {}
    said = [0]

    def record_step(obs: Any) -> None:
        nonlocal truth_at
        now = float(obs.time)
        while truth_at < len(truth) and truth[truth_at].time_s <= now + _EPS:
            recorder.write("/truth/partner", truth[truth_at].message, truth[truth_at].time_s)
            truth_at += 1
        recorder.record_arms(now, arms)
        lines = speech.transcript()
        for u in lines[said[0]:]:
            recorder.record_line(u.time_s, u.speaker, u.text)
        said[0] = len(lines)

    backend.attach(recorder)
    clouds_at = _clouds(reader)
    viewpoints = [(m.time_s, (m.message.point.x, m.message.point.y, m.message.point.z))
                  for m in reader.messages("/perception/viewpoint")] \
        if "/perception/viewpoint" in reader.topics else []
    outcomes: list[TaskOutcome] = []
    windows: list[tuple[float, float]] = []
    wall0 = _time.perf_counter()
    setup_wall = 0.0
    sim0 = backend.time
    try:
        for k, task in enumerate(tasks):
            if backend.time > task.start_s + _EPS:
                notes.append(f"task {task.tree} at {task.start_s:.2f} s started late, at "
                             f"{backend.time:.2f} s (the previous replayed task ran longer)")
            kind = TREE_ALIASES[tree] if tree is not None else task.tree

            def viewpoint() -> tuple[float, float, float] | None:
                got = [v for t, v in viewpoints if t <= backend.time + _EPS]
                return got[-1] if got else None

            setup = ReplaySetup(task, kind, backend, opc, runtime, clouds_at(math.inf),
                                viewpoint, setup_shared, arms)
            built = _time.perf_counter()
            root = recipes[task.recipe](setup)  # the first builds the arms (and compiles)
            setup_wall += _time.perf_counter() - built
            arms.update(setup.arms)
            if k == 0:  # after the recipe's arms: the bag then sees each period's commands
                runtime.add_reactive(record_step, name="replay bag")
            if backend.time < task.start_s - _EPS:
                # between tasks the run's arms held: step them (and the feed) until the task
                runtime.run(py_trees.behaviours.Running("Idle"),
                            time_limit_s=task.start_s - backend.time - _EPS)
            bt = py_trees.trees.BehaviourTree(root)
            bt.add_post_tick_handler(recorder.on_tick)
            recorder.record_task(backend.time, kind, task.object, task.line, task.recipe)
            next_start = tasks[k + 1].start_s if k + 1 < len(tasks) else end
            # the replayed tree may run until the next task (or the bag's end): a tree that
            # takes longer than the recorded one shows as such, not as cut at its end
            limit = max(min(next_start, end) - backend.time, backend.control_dt)
            t0 = backend.time
            result = runtime.run(bt, time_limit_s=limit + _EPS)
            windows.append((t0, backend.time))
            outcomes.append(TaskOutcome(kind, task.object, task.start_s, task.outcome,
                                        result.status, result.outcome))
    finally:
        wall = _time.perf_counter() - wall0 - setup_wall
        recorder.close()
        runtime.close()
        opc.close()
    rec_cmds = _recorded_commands(reader, windows)
    joints = _compare(rec_cmds, _replayed_commands(playback.issued, rec_cmds))
    if not rec_cmds:
        notes.append("the bag records no commands in the replayed windows: nothing compared")
    if any(t.recorded == "RUNNING" for t in outcomes):
        notes.append("a recorded task was still RUNNING at its last tick (time limit, stop "
                     "or a cut recording): the replay ran it to the same instant")
    report = ReplayReport(str(reader.path), level, True, tuple(outcomes), joints,
                          backend.time - sim0, wall, feed.applied, tuple(feed.skipped),
                          tuple(notes), setup_wall)
    (out_dir / "replay.json").write_text(json.dumps(report.to_json(), indent=1, default=str))
    return ReplayResult(bag_out, report)


def _seed_agents(bag: BagReader, opc: OPC, time_s: float) -> None:
    """Sensor level: the robot's own agent (not perceived) from the recorded state."""
    from pps_bt.bags.time_travel import opc_at

    for payload in opc_at(bag, time_s)["entities"]:
        if payload.get("kind") == "agent" and not payload.get("body_parts") and \
                payload["name"] not in opc:
            entity = entity_from_json(payload)
            opc.add(dataclasses.replace(entity, id=None, stamp=None), source="replay")


def _object_stage(recipe: str) -> Any:
    """The sensor-level object stage of a recipe's module (its ``object_stage()``), or
    None when the module gives none (objects are then replayed from the events)."""
    module = MOVED_RECIPES.get(recipe, recipe).partition(":")[0]
    try:
        make = getattr(importlib.import_module(module), "object_stage", None)
    except ImportError:
        return None
    return make() if callable(make) else None


def _add_sensor_perception(runtime: Any, bag: BagReader, backend: Any, opc: OPC,
                           objects: Any = None) -> None:
    from pps_bt.perception import NodeConfig, OracleSkeletons, PerceptionNode, StereoDepth

    truth = [(m.time_s, {str(m.message.agent): {
        str(n): np.array([p.x, p.y, p.z]) for n, p in zip(m.message.parts, m.message.positions,
                                                          strict=True)}})
             for m in bag.messages("/truth/partner")]
    held = _Held([t for t, _ in truth], [v for _, v in truth])
    people = OracleSkeletons(lambda t: held.at(t) or {}, camera="left_eye")
    images = list(bag.messages("/left_eye/image_raw"))
    period = float(np.median(np.diff([m.time_s for m in images]))) if len(images) > 1 else 0.1
    config = NodeConfig(vision_period_s=period, left_depth=False,
                        max_frame_age_s=period + 2 * backend.control_dt,
                        right_camera="right_eye" if objects is not None else None)
    node = PerceptionNode(backend, opc, people, StereoDepth() if objects is not None else None,
                          config)
    if objects is not None:
        node.add_stage(objects)
    runtime.add_perception(node.tick, name="perception")
