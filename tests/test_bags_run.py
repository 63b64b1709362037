"""attach_recorder: a dialogue run's arms, lines, joints and OPC go into its bag folder."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import py_trees
import pytest

from pps_bt.bags import BagConfigError, BagReader, RecordingBackend, opc_at
from pps_bt.behaviors import Runtime
from pps_bt.behaviors.testing import ScriptedBackend
from pps_bt.experiments.run_bag import attach_recorder
from pps_bt.knowledge import OPC, Object


@dataclass(frozen=True)
class _Command:
    joint_names: tuple[str, ...] = ("r_elbow",)
    qdot: np.ndarray = field(default_factory=lambda: np.array([0.1]))
    lower: np.ndarray = field(default_factory=lambda: np.array([-0.3]))
    upper: np.ndarray = field(default_factory=lambda: np.array([0.3]))
    q_ref: np.ndarray = field(default_factory=lambda: np.array([0.8]))
    status: str = "OK"
    message: str = ""
    active_points: int = 0


@dataclass
class _Line:
    time_s: float
    speaker: str
    text: str


def _run(tmp_path: Path) -> tuple[Any, Runtime]:
    world = ScriptedBackend()
    backend = RecordingBackend(world)  # the run drives the robot through the recording layer
    opc = OPC(history=True, clock=lambda: backend.time)
    runtime = Runtime(backend, opc, worker_threads=0)
    lines = [_Line(0.0, "partner", "give me the cup")]
    run = SimpleNamespace(world=world, backend=backend, opc=opc, runtime=runtime,
                          arms={"right": SimpleNamespace(last_command=_Command()),
                                "left": SimpleNamespace(last_command=None)},
                          conversation=SimpleNamespace(transcript=lambda: list(lines)))
    runtime.add_perception(lambda now: lines.append(_Line(now, "robot", "here")) if
                           abs(now - 0.2) < 1e-9 else None, name="say", period_s=0.1)
    opc.add(Object(name="cup", position=(-0.3, 0.0, 0.0)))
    return run, runtime


def test_a_run_records_into_its_folder_and_replaces_an_old_bag(tmp_path: Path) -> None:
    for _ in range(2):  # the second run replaces the first one's bag
        run, runtime = _run(tmp_path)
        recorder = attach_recorder(run, tmp_path / "dialogue" / "bag")
        result = runtime.run(py_trees.behaviours.Running("Idle"), time_limit_s=0.5)
        recorder.close()
        runtime.close()
    bag = BagReader(tmp_path / "dialogue" / "bag")
    assert bag.complete and result.periods == 25
    assert bag.counts["/control/command"] == 25  # the right arm only: the left has none
    assert bag.counts["/joint_states"] == 25
    assert [(m.message.speaker, m.message.text) for m in bag.messages("/dialogue")] == [
        ("partner", "give me the cup"), ("robot", "here")]
    assert [e["name"] for e in opc_at(bag, 0.1)["entities"]] == ["cup"]
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(BagConfigError, match="not a bag folder"):
        attach_recorder(run, tmp_path / "other")


def test_a_run_not_built_over_a_recording_backend_is_refused(tmp_path: Path) -> None:
    run, runtime = _run(tmp_path)
    run.backend = run.world  # arms and runtime would bypass the recording layer
    with pytest.raises(BagConfigError, match="not a RecordingBackend"):
        attach_recorder(run, tmp_path / "bag")
    runtime.close()
    assert not (tmp_path / "bag").exists()
