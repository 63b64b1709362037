"""Retry, timeout, wait-until, ask-again, worker jobs and the scene guard, tick by tick."""

from __future__ import annotations

import py_trees
import pytest
from behaviors_cases import manual, setup_all, tick

from pps_bt.behaviors import (
    BehaviorConfigError,
    JobError,
    JobStatus,
    ObjectPresent,
    RetryWithLimit,
    RunJob,
    SceneUnchanged,
    SimTimeout,
    Worker,
    ask_again,
    say_and_fail,
    set_task,
    wait_until,
)
from pps_bt.behaviors.testing import ScriptedSpeech
from pps_bt.grasping.errors import FitError
from pps_bt.knowledge import Object

S = py_trees.common.Status


def _queue(*statuses):
    return py_trees.behaviours.StatusQueue("child", queue=list(statuses), eventually=None)


def test_retry_with_limit_retries_then_gives_up():
    m = manual()
    retries = []
    child = _queue(S.FAILURE, S.RUNNING, S.FAILURE, S.FAILURE)
    retry = RetryWithLimit(child, 3, on_retry=lambda: retries.append(1))
    retry.setup(context=m.context)
    assert [tick(retry) for _ in range(4)] == ["RUNNING", "RUNNING", "RUNNING", "FAILURE"]
    assert len(retries) == 2 and "3 attempt" in retry.feedback_message


def test_retry_stops_early_when_on_retry_says_no_more_and_passes_success():
    m = manual()
    retry = RetryWithLimit(_queue(S.FAILURE), 5, on_retry=lambda: False)
    retry.setup(context=m.context)
    assert tick(retry) == "FAILURE"
    ok = RetryWithLimit(_queue(S.FAILURE, S.SUCCESS), 2, say="Again!")
    ok.setup(context=m.context)
    assert [tick(ok), tick(ok)] == ["RUNNING", "SUCCESS"]
    assert [t for _, _, t in m.context.transcript] == ["Again!"]
    with pytest.raises(BehaviorConfigError):
        RetryWithLimit(_queue(), 0)


def test_sim_timeout_and_wait_until_use_the_simulated_clock():
    m = manual()
    slow = SimTimeout(py_trees.behaviours.Running("slow"), 0.5)
    set_task(object="duck")
    wait = wait_until(ObjectPresent(), 1.0)
    for node in (slow, wait):
        setup_all(node, m)
    assert tick(slow) == "RUNNING" and tick(wait) == "RUNNING"
    m.clock.t = 0.4
    assert tick(slow) == "RUNNING" and tick(wait) == "RUNNING"
    m.clock.t = 0.5
    assert tick(slow) == "FAILURE" and "timed out" in slow.feedback_message
    m.opc.add(Object(name="duck", position=(-0.3, 0.0, 0.0)))
    assert tick(wait) == "SUCCESS"
    m.opc.delete("duck")
    assert tick(wait) == "RUNNING"
    m.clock.t = 1.6
    assert tick(wait) == "FAILURE" and "not within 1 s" in wait.feedback_message


def test_say_and_fail_and_ask_again():
    speech = ScriptedSpeech()
    m = manual(speech=speech)
    set_task(object="duck")
    fail = say_and_fail("No {object} here.")
    ask = ask_again(ObjectPresent(), "Where is the {OBJECT}?", attempts=3)
    for node in (fail, ask):
        setup_all(node, m)
    assert tick(fail) == "FAILURE" and speech.said == [(0.0, "No duck here.")]
    assert tick(ask) == "RUNNING" and tick(ask) == "RUNNING"
    assert [t for _, t in speech.said[1:]] == ["Where is the DUCK?"] * 2
    m.opc.add(Object(name="duck", position=(-0.3, 0.0, 0.0)))
    assert tick(ask) == "SUCCESS"
    m.opc.delete("duck")
    assert [tick(ask) for _ in range(3)] == ["RUNNING", "RUNNING", "FAILURE"]


@pytest.mark.parametrize("threads", [0, 1])
def test_a_job_becomes_visible_at_its_declared_sim_time(threads):
    m = manual()
    worker = Worker(m.clock, threads=threads)
    job = worker.submit(lambda: 42, latency_s=0.3, name="plan")
    m.clock.t = 0.29
    assert job.status is JobStatus.RUNNING and worker.poll() == []
    with pytest.raises(JobError, match="running"):
        _ = job.value
    m.clock.t = 0.3
    assert worker.poll() == [job] and job.status is JobStatus.DONE and job.value == 42
    bad = worker.submit(lambda: 1 / 0, latency_s=0.1)
    m.clock.t = 0.5
    assert bad.status is JobStatus.FAILED and isinstance(bad.error, ZeroDivisionError)
    worker.shutdown()


def test_run_job_polls_the_worker_and_hands_over_the_value():
    m = manual()
    plans = []
    job = RunJob("Plan", lambda inputs: (lambda: ["a", "b"]), 0.5,
                 on_done=lambda v: plans.append(v) or None)
    empty = RunJob("Plan nothing", lambda inputs: (lambda: []), 0.1,
                   on_done=lambda v: None if v else "no candidate")

    def fit_fails():
        raise FitError("superquadric fit did not converge")

    failing = RunJob("Fit", lambda inputs: fit_fails, 0.1, on_done=lambda v: None)
    for node in (job, empty, failing):
        setup_all(node, m)
    assert tick(job) == "RUNNING" and tick(empty) == "RUNNING" and tick(failing) == "RUNNING"
    m.clock.t = 0.1
    assert tick(empty) == "FAILURE" and empty.feedback_message == "no candidate"
    assert tick(failing) == "FAILURE" and "did not converge" in failing.feedback_message
    m.clock.t = 0.4
    assert tick(job) == "RUNNING" and plans == []
    m.clock.t = 0.5
    assert tick(job) == "SUCCESS" and plans == [["a", "b"]]


def test_a_job_that_raises_a_bug_is_raised():
    m = manual()
    node = RunJob("Bug", lambda inputs: (lambda: [][1]), 0.0, on_done=lambda v: None)
    node.setup(context=m.context)
    with pytest.raises(IndexError):
        node.tick_once()


def test_scene_unchanged_fails_the_child_when_an_object_moves_or_appears():
    m = manual()
    m.opc.add(Object(name="box", position=(-0.3, 0.0, 0.0)))
    guard = SceneUnchanged(py_trees.behaviours.Running("grasp"), tolerance_m=0.05)
    guard.setup(context=m.context)
    assert tick(guard) == "RUNNING"
    m.opc.set("box", position=(-0.33, 0.0, 0.0))       # 3 cm: within tolerance
    assert tick(guard) == "RUNNING"
    m.opc.set("box", position=(-0.40, 0.0, 0.0))
    assert tick(guard) == "FAILURE" and "box" in guard.feedback_message
    assert tick(guard) == "RUNNING"                    # a new start takes the new scene
    m.opc.add(Object(name="cup", position=(-0.2, 0.1, 0.0)))
    assert tick(guard) == "FAILURE" and "cup" in guard.feedback_message
