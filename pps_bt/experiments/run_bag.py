"""Recording a dialogue run (:class:`~pps_bt.experiments.handover.HandoverRun`) to a bag.

:func:`attach_recorder` wires a :class:`~pps_bt.bags.BagRecorder` into a run before it
starts: one reactive callback (registered last, so it sees the arms' state of the same
control period) writes the joint states (every period), the links' TF (10 Hz), each arm's
controller command and velocity bounds, and the dialogue lines said since the previous
period (PPS points too, once :class:`~pps_bt.skills.ReactiveArm` keeps the points of its
last step as ``last_points``: it evaluates them inside ``step`` and drops them today).
The OPC's change events are recorded as they happen. The tree's ticks need the run's
``BehaviourTree``: ``bt.add_post_tick_handler(recorder.on_tick)`` where the run builds
it. Close the recorder when the run ends (a killed run keeps what was flushed, up to 1 s
of sim time before the kill).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pps_bt.bags import BagConfigError, BagRecorder, RecorderConfig, Storage

if TYPE_CHECKING:
    from pps_bt.experiments.handover import HandoverRun

__all__ = ["attach_recorder", "remove_bag"]

_BAG_FILES = (".mcap", ".db3", ".db3-journal", ".db3-wal", ".yaml")


def remove_bag(path: Path) -> None:
    """Delete the bag folder ``path`` of an earlier run (only a folder of bag files:
    ``metadata.yaml``, ``.mcap``, ``.db3``; anything else is refused)."""
    if not path.exists():
        return
    entries = list(path.iterdir()) if path.is_dir() else []
    if not path.is_dir() or any(not e.is_file() or not e.name.endswith(_BAG_FILES)
                                for e in entries):
        raise BagConfigError(f"{path} exists and is not a bag folder; move it away first")
    for entry in entries:
        entry.unlink()
    path.rmdir()


def attach_recorder(run: HandoverRun, path: str | os.PathLike[str], *,
                    storage: Storage = "mcap", config: RecorderConfig | None = None,
                    name: str = "bag") -> BagRecorder:
    """Record ``run`` into the bag folder ``path`` (an earlier bag there is replaced).

    Args:
        run: the run, built and not yet started.
        path: the bag folder (``runs/<dialogue>/bag``).
        storage: ``"mcap"`` or ``"sqlite3"``.
        config: topics and rates (default: joints every period, TF at 10 Hz, no images).
        name: the name of the runtime callback.

    Returns:
        The recorder; add ``recorder.on_tick`` as a post-tick handler of each tree the
        run ticks, and close it when the run ends.
    """
    bag_path = Path(path)
    remove_bag(bag_path)
    bag_path.parent.mkdir(parents=True, exist_ok=True)
    recorder = BagRecorder(bag_path, storage, config=config, backend=run.world)
    recorder.watch_opc(run.opc)
    said: set[tuple[float, str, str]] = set()

    def step(obs: Any) -> None:
        now = float(obs.time)
        for side, arm in run.arms.items():
            command = arm.last_command
            if command is not None:
                recorder.record_command(now, side, command)
            points = getattr(arm, "last_points", None)  # once ReactiveArm keeps them
            if points:
                recorder.record_pps(now, points)
        for line in run.conversation.transcript():
            key = (line.time_s, line.speaker, line.text)
            if key not in said:
                said.add(key)
                recorder.record_line(line.time_s, line.speaker, line.text)
        recorder.on_period(obs)

    run.runtime.add_reactive(step, name=name)
    return recorder
