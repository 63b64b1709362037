"""Recording a dialogue run (:class:`~pps_bt.experiments.handover.HandoverRun`) to a bag.

Recording is one layer: the run drives the robot through ``run.backend``, a
:class:`~pps_bt.bags.RecordingBackend` over the sim, and :func:`attach_recorder` attaches
a :class:`~pps_bt.bags.BagRecorder` to it before the run starts. What crosses the
backend is recorded there: hand closure and gaze commands as they are given, and each
control period, at the backend's ``step()``, the joint states, the links' TF (every
period by default: the replayed skills read them), the skin and the OPC's people and
objects with their markers (10 Hz). What the backend cannot see is the run's, recorded by
one reactive callback (registered last, so it sees the arms' state of the same period):
each arm's controller command with its velocity bounds and the PPS points that shaped
them (``ReactiveArm.last_points``), the partner's ground truth (10 Hz), each task the run
starts (``/run/task`` with the recipe :data:`RECIPE`) and the dialogue lines; the point
clouds the planner is given are recorded as the factory hands them over. The OPC's change
events are recorded as they happen; the run adds ``recorder.on_tick`` to each task's tree.
Close the recorder when the run ends (a killed run keeps what was flushed, up to 1 s of
sim time before the kill).

The recipe itself, :func:`pps_bt.experiments.replay_tree.handover_tree`, lives beside the
run it rebuilds (it needs :mod:`pps_bt.experiments.handover`, which imports this module).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pps_bt.bags import BagRecorder, RecorderConfig, Storage
from pps_bt.bags.errors import BagConfigError
from pps_bt.bags.folder import remove_bag
from pps_bt.bags.recorder import LinkSource
from pps_bt.bags.recording_backend import RecordingBackend

if TYPE_CHECKING:
    from pps_bt.experiments.handover import HandoverRun

__all__ = ["RECIPE", "attach_recorder", "default_config"]

RECIPE = "pps_bt.experiments.replay_tree:handover_tree"
"""The recipe ``/run/task`` names: :func:`pps_bt.experiments.replay_tree.handover_tree`."""



def default_config(control_dt: float) -> RecorderConfig:
    """What ``pps-bt run`` records: joints, skin and the links' TF every control period
    (``control_dt`` [s]; the replayed skills read them), the scene at 10 Hz, no images."""
    return RecorderConfig(tf_hz=1.0 / control_dt)


def attach_recorder(run: HandoverRun, path: str | os.PathLike[str], *,
                    storage: Storage = "mcap", config: RecorderConfig | None = None,
                    name: str = "bag") -> BagRecorder:
    """Record ``run`` into the bag folder ``path`` (an earlier bag there is replaced).

    Args:
        run: the run, built and not yet started.
        path: the bag folder (``runs/<dialogue>/bag``).
        storage: ``"mcap"`` or ``"sqlite3"``.
        config: topics and rates (default: :func:`default_config`).
        name: the name of the runtime callback.

    Returns:
        The recorder; add ``recorder.on_tick`` as a post-tick handler of each tree the
        run ticks, and close it when the run ends.
    """
    backend = getattr(run, "backend", None)
    if not isinstance(backend, RecordingBackend):
        raise BagConfigError(
            f"the run's backend is {type(backend).__name__}, not a RecordingBackend: build "
            "the run's arms and runtime over run.backend = RecordingBackend(world), so that "
            "what they command passes the recording layer")
    bag_path = Path(path)
    remove_bag(bag_path)
    bag_path.parent.mkdir(parents=True, exist_ok=True)
    world = run.world
    dt = float(getattr(world, "control_dt", 0.02))
    recorder = BagRecorder(bag_path, storage, config=config or default_config(dt),
                           backend=world, links=_link_source(world))
    recorder.set_metadata("control_dt", repr(dt))
    recorder.set_metadata("tree_recipe", RECIPE)
    settings = getattr(run, "settings", None)
    if settings is not None:
        recorder.set_metadata("seed", str(settings.seed))
        recorder.set_metadata("perception", str(settings.perception))
    script = getattr(run, "script", None)
    if script is not None:
        recorder.set_metadata("dialogue", str(script.name))
    recorder.watch_opc(run.opc)
    factory = getattr(run, "factory", None)
    if factory is not None:
        _record_clouds(recorder, factory, world)
    truth = _truth(world)
    truth_rate = _Every(recorder.config.scene_hz)
    dialogue = getattr(run, "dialogue", None)
    said: set[tuple[float, str, str]] = set()
    last_task: list[Any] = [None]

    def step(obs: Any) -> None:
        now = float(obs.time)
        task = getattr(dialogue, "running", None)
        if task is not None and task is not last_task[0]:
            recorder.record_task(now, task.tree, task.object, task.line, RECIPE)
        last_task[0] = task
        recorder.record_arms(now, run.arms)
        for line in run.conversation.transcript():
            key = (line.time_s, line.speaker, line.text)
            if key not in said:
                said.add(key)
                recorder.record_line(line.time_s, line.speaker, line.text)
        if truth is not None and truth_rate.due(now):
            recorder.record_truth(now, truth(now))

    run.runtime.add_reactive(step, name=name)
    backend.attach(recorder)  # the robot's I/O: commands as given, each period at step()
    return recorder


def _link_source(world: Any) -> LinkSource | None:
    """The sim's robot links read straight from MuJoCo's arrays (``data.xpos``,
    ``data.xmat`` of the ``icub/`` bodies: what ``World.link_poses()`` builds its
    matrices from, in its order); None for another backend, or if the two disagree."""
    model, data = getattr(world, "model", None), getattr(world, "data", None)
    if model is None or data is None or not hasattr(world, "link_poses"):
        return None
    bodies = [(model.body(i).name, i) for i in range(model.nbody)]
    picked = [(name.removeprefix("icub/"), i) for name, i in bodies
              if name.startswith("icub/") and name != "icub/"]
    names = tuple(n for n, _ in picked)
    ids = np.array([i for _, i in picked], dtype=np.intp)
    poses = world.link_poses()
    if names != tuple(poses) or not all(
            np.array_equal(poses[n][:3, 3], data.xpos[i]) for n, i in picked):
        return None

    def read() -> tuple[np.ndarray, np.ndarray]:
        return data.xpos[ids], data.xmat[ids]  # fancy indexing: fresh copies

    return LinkSource(names, read)


class _Every:
    """Due on the first period at or after each multiple of ``1 / hz`` [s] (0: never)."""

    def __init__(self, hz: float) -> None:
        self.period_s = 1.0 / hz if hz > 0 else None
        self.next_s = -1.0

    def due(self, now_s: float) -> bool:
        if self.period_s is None or now_s < self.next_s - 1e-9:
            return False
        self.next_s = (int(now_s / self.period_s + 1e-9) + 1) * self.period_s
        return True


def _truth(world: Any) -> Any:
    """``t -> part -> p_root`` of the sim's partner (None for a backend without one)."""
    human = getattr(world, "human", None)
    if human is None or not hasattr(human, "parts"):
        return None
    from pps_bt.experiments.bench_perception import part_truth

    return lambda t: part_truth(human.parts(t))


def _record_clouds(recorder: BagRecorder, factory: Any, world: Any) -> None:
    """The object clouds the planner reads (and the viewpoint they were seen from)."""
    clouds, viewpoint = factory.clouds, factory.viewpoint

    def cloud(name: str) -> np.ndarray:
        points = clouds(name)
        recorder.record_cloud(float(world.time), name, points, viewpoint())
        return np.asarray(points)

    factory.clouds = cloud
