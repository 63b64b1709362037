"""RecordingBackend: what crosses the backend layer goes into the bag, and nothing else
changes (the wrapped backend is told exactly what it would have been told)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pps_bt.bags import BagReader, BagRecorder, RecorderConfig, RecordingBackend
from pps_bt.behaviors.testing import ScriptedBackend
from pps_bt.errors import PPSBTError
from pps_bt.robot import RobotBackend


def _drive(robot: RobotBackend, periods: int) -> None:
    """What an arm, a skill and a tree do to the robot each period."""
    for k in range(periods):
        q = robot.joint_positions()
        robot.joint_velocities()
        robot.skin_pressures()
        robot.set_joint_references({"r_elbow": q["r_elbow"] + 0.01})
        if k == 2:
            robot.set_hand_closure("right", 0.7)
        if k == 3:
            robot.set_gaze((-0.4, 0.1, 0.2))
        if k == 4:
            robot.set_gaze(None)
        robot.step()


def test_commands_pass_through_unchanged_and_only_attached_it_records(tmp_path: Path) -> None:
    plain, wrapped = ScriptedBackend(), ScriptedBackend()
    layer = RecordingBackend(wrapped)
    assert isinstance(layer, RobotBackend)
    _drive(plain, 3)
    _drive(layer, 3)  # not attached: passes things on, records nothing
    recorder = BagRecorder(tmp_path / "bag", config=RecorderConfig(tf_hz=0.0),
                           backend=wrapped)
    layer.attach(recorder)
    _drive(plain, 6)
    _drive(layer, 6)
    layer.detach()
    _drive(layer, 2)
    recorder.close()
    _drive(plain, 2)
    assert wrapped.refs_log == plain.refs_log and wrapped.gaze_log == plain.gaze_log
    assert wrapped.hand_log == plain.hand_log and wrapped.q == plain.q
    assert layer.time == plain.time and layer.inner is wrapped
    bag = BagReader(tmp_path / "bag")
    # the six attached periods, at the clock values they began at
    joints = list(bag.messages("/joint_states"))
    assert [round(m.time_s, 6) for m in joints] == [round(0.02 * k, 6) for k in range(3, 9)]
    elbow = [float(m.message.position[list(m.message.name).index("r_elbow")]) for m in joints]
    assert np.allclose(np.diff(elbow), 0.01)  # what the period read: before its step
    hands = [(round(m.time_s, 6), m.message.side, m.message.closure)
             for m in bag.messages("/control/hand_closure")]
    assert hands == [(0.1, "right", pytest.approx(0.7))]  # the attached run's k == 2
    gaze = [(round(m.time_s, 6), m.message.point.x) for m in bag.messages("/control/gaze")]
    assert gaze[0] == (0.12, pytest.approx(-0.4)) and gaze[1][0] == 0.14
    assert math.isnan(gaze[1][1])  # released


def test_a_period_nobody_read_is_read_at_step(tmp_path: Path) -> None:
    robot = ScriptedBackend()
    with BagRecorder(tmp_path / "bag", config=RecorderConfig(tf_hz=0.0),
                     backend=robot) as recorder:
        layer = RecordingBackend(robot, recorder)
        for _ in range(4):
            layer.joint_positions(["r_elbow"])  # a subset is not the period's reading
            robot.q["r_elbow"] += 0.1  # moved behind the layer's back
            layer.step()
    bag = BagReader(tmp_path / "bag")
    elbow = [float(m.message.position[list(m.message.name).index("r_elbow")])
             for m in bag.messages("/joint_states")]
    assert elbow == pytest.approx([0.9, 1.0, 1.1, 1.2])


class _StrictHand(ScriptedBackend):
    def set_hand_closure(self, side: str, closure: float) -> None:
        if not 0.0 <= closure <= 1.0:
            raise PPSBTError(f"closure {closure} not in [0, 1]")
        super().set_hand_closure(side, closure)


def test_a_refused_command_is_not_recorded(tmp_path: Path) -> None:
    robot = _StrictHand()
    with BagRecorder(tmp_path / "bag", config=RecorderConfig(tf_hz=0.0),
                     backend=robot) as recorder:
        layer = RecordingBackend(robot, recorder)
        with pytest.raises(PPSBTError, match="not in"):
            layer.set_hand_closure("left", 1.5)
        layer.set_hand_closure("left", 0.5)
        layer.step()
    closures = [m.message.closure for m in BagReader(tmp_path / "bag").messages(
        "/control/hand_closure")]
    assert closures == [0.5] and robot.hand_log == [(0.0, "left", 0.5)]
