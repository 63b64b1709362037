"""The perception node: every perception stage at its own rate, on a robot's observations.

The runtime calls :meth:`PerceptionNode.tick` once per control period; the node runs only
the stages that are due at that simulated (or real) time and returns, so it never holds
the control loop for more than one stage's work, and never waits for anything. A vision
frame (every ``vision_period_s``, 30 Hz by default) is:

1. the eye images from the :class:`~pps_bt.robot.RobotBackend` (left with depth when
   asked, right when a stereo source needs it); missing, stale, black or saturated frames
   are counted by reason and skipped (the OPC's lifetimes then expire what is not seen);
2. the depth source (:class:`~pps_bt.perception.depth_map.DepthSource`) -> a DepthMap;
3. the people source (:class:`~pps_bt.perception.skeleton.SkeletonSource`: detector +
   lifting, or the oracle) -> tracked :class:`Skeleton3D`;
4. the skeletons into the OPC (:class:`~pps_bt.perception.opc_writer.SkeletonWriter`);
5. every extra :class:`PerceptionStage` due (objects, touch, ...), each given the same
   :class:`VisionInputs`.

Extra stages plug in through :meth:`PerceptionNode.add_stage` with their own period (the
skin's 10 ms for touch; None: every vision frame). A stage runs at most once per tick, on
the first tick at or after each multiple of its period.
"""

from __future__ import annotations

import time as _time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC
from pps_bt.perception.depth_map import DepthMap, DepthSource
from pps_bt.perception.keypoints import image_fault
from pps_bt.perception.opc_writer import SkeletonWriter
from pps_bt.perception.skeleton import Skeleton3D, SkeletonSource
from pps_bt.robot.backend import CameraFrame, RobotBackend

__all__ = ["NodeConfig", "PerceptionNode", "PerceptionStage", "VisionInputs", "FRAME_FAULTS"]

FRAME_FAULTS: tuple[str, ...] = (
    "missing_frame", "stale_frame", "black_frame", "saturated_frame", "flat_frame",
    "no_depth", "no_person",
)
"""Why a vision frame gave nobody (counted in :attr:`PerceptionNode.frame_failures`)."""


@dataclass(frozen=True, eq=False)
class VisionInputs:
    """What a :class:`PerceptionStage` gets: the latest perception of the world.

    Attributes:
        now: the time of the tick [s].
        time: when the images below were taken [s] (NaN before the first good frame).
        left: the left eye's frame (with depth when the node asks for it), or None.
        right: the right eye's frame, or None when the node does not read it.
        depth: the left eye's depth map, or None.
        skeletons: the people of that frame, as tracked (already in the OPC).
        opc: the store to write to.
        robot: the backend (joints, link poses, skin pressures for a touch stage).
        fresh: True on the tick that produced these images, False when a stage with its
            own period runs between vision frames.
        agents: skeleton track id -> the OPC agent it was written as (``"partner"``).
    """

    now: float
    time: float
    left: CameraFrame | None
    right: CameraFrame | None
    depth: DepthMap | None
    skeletons: tuple[Skeleton3D, ...]
    opc: OPC
    robot: RobotBackend
    fresh: bool = True
    agents: Mapping[str, str] = field(default_factory=dict)


@runtime_checkable
class PerceptionStage(Protocol):
    """One extra perception component the node runs (objects, touch, ...).

    ``process(inputs)`` reads what it needs from :class:`VisionInputs` and writes its
    results to ``inputs.opc``. It must return quickly (work longer than a period belongs
    in a worker it polls) and must not raise on expected conditions (nothing seen).
    """

    def process(self, inputs: VisionInputs) -> None: ...


@dataclass(frozen=True)
class NodeConfig:
    """Rates and cameras of the node.

    Attributes:
        vision_period_s: period of the vision frames [s] (30 Hz).
        left_camera: the camera people are detected in and depth maps belong to.
        right_camera: the second camera for a stereo source; None: the left frame is
            passed to the depth source in its place (a depth camera ignores it).
        left_depth: ask the backend for the left eye's depth image (a depth camera, the
            renderer's depth; the stand-in detector uses it for occlusion).
        max_frame_age_s: a frame older than this at the tick is stale [s].
        lifetime_s: how long a person outlives their last sighting in the OPC [s].
    """

    vision_period_s: float = 1.0 / 30.0
    left_camera: str = "left_eye"
    right_camera: str | None = None
    left_depth: bool = True
    max_frame_age_s: float = 0.1
    lifetime_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("vision_period_s", "max_frame_age_s", "lifetime_s"):
            value = getattr(self, name)
            if not (value > 0 and value < float("inf")):
                raise ConfigurationError(f"{name} = {value} must be a finite time > 0 [s]")


@dataclass
class _Scheduled:
    stage: PerceptionStage
    period_s: float | None
    name: str
    next_due: float = 0.0
    wall_s: list[float] = field(default_factory=list)


class PerceptionNode:
    """Runs perception on a backend and writes the OPC (see the module docstring).

    Args:
        robot: the backend whose cameras (and skin) are read.
        opc: the store people (and what the extra stages find) are written to.
        people: the people source (:class:`KeypointSkeletons` or :class:`OracleSkeletons`).
        depth: the depth source, or None (an oracle people source needs none).
        config: rates and cameras.
        stages: extra stages run every vision frame (see :meth:`add_stage` for others).

    Attributes:
        frame_failures: reason -> vision frames that gave nobody for it
            (:data:`FRAME_FAULTS`).
        part_failures: reason -> keypoints not lifted or changed (``low_confidence``,
            ``no_depth``, ``bone_clamped``, ...), summed over frames.
        frames: vision frames attempted.
        last: the latest :class:`VisionInputs` (None before the first frame).
        timings: stage -> wall-clock seconds per call (``camera``, ``depth``, ``people``,
            ``opc``, then the extra stages by name).
    """

    def __init__(self, robot: RobotBackend, opc: OPC, people: SkeletonSource,
                 depth: DepthSource | None = None, config: NodeConfig | None = None,
                 stages: Sequence[PerceptionStage] = ()) -> None:
        self.config = cfg = config or NodeConfig()
        names = tuple(robot.camera_names)
        for cam in (cfg.left_camera, cfg.right_camera):
            if cam is not None and cam not in names:
                raise ConfigurationError(f"no camera {cam!r} on this robot; cameras: {list(names)}")
        self.robot = robot
        self.opc = opc
        self.people = people
        self.depth = depth
        self.writer = SkeletonWriter(opc, lifetime_s=cfg.lifetime_s)
        self.frame_failures: Counter[str] = Counter()
        self.part_failures: Counter[str] = Counter()
        self.frames = 0
        self.last: VisionInputs | None = None
        self.timings: dict[str, list[float]] = {
            k: [] for k in ("camera", "depth", "people", "opc")}
        self._next_vision = 0.0
        self._stages: list[_Scheduled] = []
        for stage in stages:
            self.add_stage(stage)

    def add_stage(self, stage: PerceptionStage, period_s: float | None = None,
                  name: str | None = None) -> None:
        """Run ``stage`` every ``period_s`` [s] (None: after every vision frame)."""
        if not isinstance(stage, PerceptionStage):
            raise ConfigurationError(
                f"{type(stage).__name__} is not a PerceptionStage (it needs process(inputs))")
        if period_s is not None and not (period_s > 0 and period_s < float("inf")):
            raise ConfigurationError(f"period_s = {period_s} must be a finite time > 0 [s]")
        label = name or type(stage).__name__
        if label in self.timings:
            raise ConfigurationError(f"a stage named {label!r} is already in the node")
        self._stages.append(_Scheduled(stage, period_s, label))
        self.timings[label] = []

    def _timed(self, key: str, t0: float) -> None:
        self.timings[key].append(_time.perf_counter() - t0)

    def _frames(self, now: float) -> tuple[CameraFrame, CameraFrame | None] | str:
        cfg = self.config
        t0 = _time.perf_counter()
        try:
            left = self.robot.camera(cfg.left_camera, depth=cfg.left_depth)
            right = (self.robot.camera(cfg.right_camera) if cfg.right_camera is not None
                     else None)
        except ConfigurationError:
            raise
        except Exception:  # noqa: BLE001 - a camera that fails is a missing frame, not a crash
            return "missing_frame"
        finally:
            self._timed("camera", t0)
        if left is None:
            return "missing_frame"
        if now - left.time > cfg.max_frame_age_s:
            return "stale_frame"
        fault = image_fault(left.image)
        if fault is not None:
            return fault
        return left, right

    def _vision(self, now: float) -> VisionInputs | None:
        self.frames += 1
        got = self._frames(now)
        if isinstance(got, str):
            self.frame_failures[got] += 1
            self.writer.opc.expire()
            return None
        left, right = got
        depth = None
        if self.depth is not None:
            t0 = _time.perf_counter()
            depth = self.depth.process(left, right if right is not None else left)
            self._timed("depth", t0)
        t0 = _time.perf_counter()
        skeletons = tuple(self.people.process(left, depth))
        self._timed("people", t0)
        for sk in skeletons:
            self.part_failures.update(sk.rejected.values())
        if depth is not None and not depth.valid.any():
            self.frame_failures["no_depth"] += 1
        elif not skeletons:
            self.frame_failures["no_person"] += 1
        t0 = _time.perf_counter()
        self.writer.write(skeletons)
        self._timed("opc", t0)
        agents = {sk.person: name for sk in skeletons
                  if (name := self.writer.agent_name(sk.person)) is not None}
        return VisionInputs(now, left.time, left, right, depth, skeletons, self.opc,
                            self.robot, True, agents)

    def tick(self, now: float | None = None) -> list[str]:
        """Run what is due at ``now`` [s] (default: the backend's clock); returns the
        stages that ran (``"vision"`` and the extra stages' names)."""
        t = float(self.robot.time if now is None else now)
        ran: list[str] = []
        fresh = False
        if t >= self._next_vision - 1e-9:
            ran.append("vision")
            inputs = self._vision(t)
            if inputs is not None:
                self.last, fresh = inputs, True
            self._next_vision = self._advance(self._next_vision, self.config.vision_period_s, t)
        for sched in self._stages:
            due = fresh if sched.period_s is None else t >= sched.next_due - 1e-9
            if not due:
                continue
            if sched.period_s is not None:
                sched.next_due = self._advance(sched.next_due, sched.period_s, t)
            inputs = self._inputs(t, fresh)
            t0 = _time.perf_counter()
            sched.stage.process(inputs)
            self.timings[sched.name].append(_time.perf_counter() - t0)
            ran.append(sched.name)
        return ran

    def step(self) -> list[str]:
        """:meth:`tick` at the backend's time."""
        return self.tick()

    def _inputs(self, now: float, fresh: bool) -> VisionInputs:
        last = self.last
        if last is None:
            return VisionInputs(now, float("nan"), None, None, None, (), self.opc, self.robot,
                                False)
        return VisionInputs(now, last.time, last.left, last.right, last.depth, last.skeletons,
                            self.opc, self.robot, fresh, last.agents)

    @staticmethod
    def _advance(due: float, period: float, now: float) -> float:
        """The first multiple of ``period`` after ``now`` (no drift, no catch-up bursts)."""
        k = max(int((now - due) // period) + 1, 1)
        return due + k * period
