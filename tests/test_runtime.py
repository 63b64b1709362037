"""The runtime's loop: rates counted on a scripted backend, the worker's deterministic
visibility, repeatable traces, stop within one control period, the time limit."""

from __future__ import annotations

import math
import time

import py_trees
import pytest
from behaviors_cases import FailureReason, give_world, scripted

from pps_bt.behaviors import (
    BehaviorConfigError,
    RunJob,
    Runtime,
    SkillBehaviour,
    SkillSpec,
    give_tree,
    guarded_by_stop,
)
from pps_bt.behaviors.testing import Line, Outcome, ScriptedBackend, ScriptedSkill, ScriptedSpeech
from pps_bt.knowledge import OPC
from pps_bt.skills.skill import SkillStatus


class Counting(py_trees.behaviour.Behaviour):
    def __init__(self, log, clock):
        super().__init__("count")
        self.log, self.clock = log, clock

    def update(self):
        self.log.append(("tick", self.clock()))
        return py_trees.common.Status.RUNNING


def test_control_every_period_tree_at_10_hz_perception_at_its_rate():
    w = scripted()
    log = []
    b = w.backend
    w.runtime.add_reactive(lambda obs: log.append(("reactive", obs.time)), name="arm")
    w.runtime.add_perception(lambda now: log.append(("vision", now)), name="vision",
                             period_s=1 / 30)
    w.runtime.add_perception(lambda now: log.append(("touch", now)), name="touch")
    result = w.runtime.run(Counting(log, lambda: b.time), time_limit_s=1.0)
    assert result.outcome == "time_limit" and result.end_s == pytest.approx(1.0)
    assert result.periods == 50 and w.runtime.calls("arm") == 50
    ticks = [t for k, t in log if k == "tick"]
    assert ticks == pytest.approx([0.1 * k for k in range(11)])     # 0.0 ... 1.0 s
    assert result.ticks == 11 and result.tick_stats.count == 11
    assert 0 <= result.tick_stats.p50_s <= result.tick_stats.p99_s <= result.tick_stats.max_s
    assert [t for t, _ in result.tick_record] == pytest.approx(ticks)
    assert max(c for _, c in result.tick_record) == result.tick_stats.max_s
    vision = [t for k, t in log if k == "vision"]
    expected = sorted({round(0.02 * math.ceil(k / 30 / 0.02 - 1e-9), 9) for k in range(31)})
    assert vision == pytest.approx(expected)                         # first period >= k/30
    assert len(vision) == 31 and w.runtime.calls("touch") == 51
    # within a period: perception, then the tick, then the reactive path
    first = [k for k, t in log if t == 0.0]
    assert first == ["vision", "touch", "tick", "reactive"]
    with pytest.raises(BehaviorConfigError, match="registered"):
        w.runtime.calls("nothing")


def test_the_reactive_path_runs_every_period_even_while_the_tree_waits():
    w = scripted()
    skill = ScriptedSkill("reach", [Outcome(12)])
    node = SkillBehaviour("Reach", SkillSpec(lambda ctx: skill, lambda inputs: None))
    result = w.runtime.run(node, time_limit_s=5.0)
    assert result.outcome == "success"
    assert skill.steps == 12 and skill.step_times == pytest.approx([0.02 * k for k in range(12)])
    assert result.end_s == pytest.approx(0.3)                        # next tick after 0.24 s


@pytest.mark.parametrize("threads", [0, 1])
def test_a_job_is_visible_at_its_declared_time_however_long_it_takes(threads):
    w = scripted(threads=threads)
    seen = []

    def slow():
        time.sleep(0.05)                                             # wall time only
        return "plan"

    node = RunJob("Plan", lambda inputs: slow, 0.35, on_done=lambda v: seen.append(
        (v, w.backend.time)) or None)
    result = w.runtime.run(node, time_limit_s=5.0)
    assert result.outcome == "success"
    assert seen == [("plan", pytest.approx(0.4))]                   # first tick after 0.35 s
    w.runtime.close()


def _give_trace(threads):
    w, skills = give_world(grasp=[Outcome(4, FailureReason.MISSED), Outcome(5)], threads=threads)
    result = w.runtime.run(give_tree(skills), time_limit_s=30.0)
    w.runtime.close()
    return result


def test_a_run_repeated_gives_the_identical_trace():
    first, second = _give_trace(1), _give_trace(1)
    assert first.trace == second.trace and first.transcript == second.transcript
    assert first.end_s == second.end_s and len(first.trace) > 30
    assert _give_trace(0).trace == first.trace                      # threads or not


def _hold_world():
    w = scripted()
    skill = ScriptedSkill("reach", [Outcome(1000)])
    hooks = []
    w.runtime.add_reactive(lambda obs: None, name="arm", on_stop=lambda: hooks.append(
        w.backend.time))
    node = SkillBehaviour("Reach", SkillSpec(lambda ctx: skill, lambda inputs: None))
    return w, skill, hooks, node


def test_stop_from_the_api_cancels_skills_and_holds_the_arm_within_one_period():
    w, skill, hooks, node = _hold_world()
    b = w.backend

    def stop_at_half_a_second(obs):
        if obs.time >= 0.5 - 1e-9:
            w.runtime.stop("operator")

    w.runtime.add_reactive(stop_at_half_a_second, name="operator")
    result = w.runtime.run(node, time_limit_s=10.0)
    assert result.outcome == "stopped" and result.message == "operator"
    assert skill.status is SkillStatus.CANCELLED and w.runtime.cancelled == ["reach"]
    assert max(skill.step_times) < 0.5                            # never stepped after the stop
    assert hooks == [pytest.approx(0.5)]
    t_hold, refs = b.refs_log[-1]
    assert t_hold == pytest.approx(0.5) and "neck_pitch" not in refs
    assert set(refs) == {"torso_pitch", "r_shoulder_pitch", "r_elbow"}
    assert result.end_s <= 0.5 + 2 * b.control_dt


def test_a_spoken_stop_routed_by_the_tree_halts_before_the_next_period():
    speech = ScriptedSpeech([Line("please stop", 0.45)])
    w = scripted(speech=speech)
    skill = ScriptedSkill("reach", [Outcome(1000)])
    node = SkillBehaviour("Reach", SkillSpec(lambda ctx: skill, lambda inputs: None))
    result = w.runtime.run(guarded_by_stop(node), time_limit_s=10.0)
    assert result.outcome == "stopped" and "please stop" in result.message
    assert skill.status is SkillStatus.CANCELLED
    assert max(skill.step_times) == pytest.approx(0.48)              # the tick at 0.5 s stops it
    assert w.backend.refs_log[-1][0] == pytest.approx(0.5)
    assert ("Reach", "INVALID") in {(e.node, e.status) for e in result.trace}


def test_the_time_limit_interrupts_the_tree_and_cancels_its_skills():
    w, skill, _, node = _hold_world()
    result = w.runtime.run(node, time_limit_s=0.3)
    assert result.outcome == "time_limit" and skill.status is SkillStatus.CANCELLED


def test_bad_runtime_configuration_raises():
    backend = ScriptedBackend()
    with pytest.raises(BehaviorConfigError, match="shorter"):
        Runtime(backend, OPC(), tree_period_s=0.01)
    runtime = Runtime(backend, OPC())
    runtime.add_reactive(lambda obs: None, name="arm")
    with pytest.raises(BehaviorConfigError, match="arm"):
        runtime.add_reactive(lambda obs: None, name="arm")
    with pytest.raises(BehaviorConfigError, match="period_s"):
        runtime.add_perception(lambda now: None, name="v", period_s=0.0)
    with pytest.raises(BehaviorConfigError, match="time_limit_s"):
        runtime.run(py_trees.behaviours.Success("ok"), time_limit_s=0.0)


class FakeArm:
    def __init__(self, backend):
        self.backend, self.steps, self.holds = backend, [], []

    def step(self):
        self.steps.append(self.backend.time)

    def hold(self):
        self.holds.append(self.backend.time)


def test_an_arm_steps_every_period_before_the_skills_and_holds_on_stop():
    w = scripted()
    arm = FakeArm(w.backend)
    w.runtime.add_arm(arm, name="right arm")
    order = []
    skill = ScriptedSkill("reach", [Outcome(1000)])
    original = skill.step
    skill.step = lambda obs: (order.append(("skill", obs.time, len(arm.steps))), original(obs))[1]
    node = SkillBehaviour("Reach", SkillSpec(lambda ctx: skill, lambda inputs: None))
    w.at(0.3, lambda: w.runtime.stop("test"))
    result = w.runtime.run(node, time_limit_s=5.0)
    assert result.outcome == "stopped" and arm.holds == [pytest.approx(0.3)]
    assert arm.steps == pytest.approx([0.02 * k for k in range(16)])   # 0 ... 0.30 s
    assert all(n == round(t / 0.02) + 1 for _, t, n in order)       # arm first, then skill


def test_a_stop_from_another_thread_is_carried_out_by_the_loop():
    import threading

    w, skill, hooks, node = _hold_world()
    def operator(obs):
        if obs.time >= 0.2 - 1e-9 and not hooks:
            t = threading.Thread(target=w.runtime.stop, args=("console",))
            t.start()
            t.join()
            assert not hooks                         # only flagged: the loop halts

    w.runtime.add_reactive(operator, name="console")
    result = w.runtime.run(node, time_limit_s=5.0)
    assert result.outcome == "stopped" and result.message == "console"
    assert hooks == [pytest.approx(0.22)]                           # the next period
    assert skill.status is SkillStatus.CANCELLED and max(skill.step_times) == pytest.approx(0.2)


def test_tick_stats_keep_cpu_cost_and_wall_time_apart():
    from pps_bt.behaviors.errors import BehaviorConfigError
    from pps_bt.behaviors.runtime import TickStats

    stats = TickStats.of([0.001] * 99 + [0.002], walls=[0.001] * 90 + [0.030] * 10)
    assert stats.count == 100 and stats.max_s == 0.002
    assert stats.p99_s < 0.0021 and stats.wall_p99_s == pytest.approx(0.030)
    with pytest.raises(BehaviorConfigError, match="wall times"):
        TickStats.of([0.001, 0.002], walls=[0.001])
