"""The worker: results visible at their declared backend time, never earlier, never later."""

import threading
import time

import pytest

from pps_bt.skills.worker import JobStatus, Worker, WorkerConfigError


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_slow_job_is_waited_for_at_its_time_not_taken_late():
    clock = Clock()
    worker = Worker(clock, threads=1)
    release = threading.Event()

    def slow():
        release.wait(5.0)
        return "plan"

    job = worker.submit(slow, latency_s=0.5, name="plan")
    clock.t = 0.49
    assert job.poll() is JobStatus.RUNNING  # before its time: running, whatever the thread
    clock.t = 0.5
    threading.Timer(0.2, release.set).start()
    t0 = time.perf_counter()
    assert job.poll() is JobStatus.DONE and job.value == "plan"  # joined at its time
    assert time.perf_counter() - t0 >= 0.1  # the join waited (wall time) for the thread
    worker.shutdown()


def test_a_hung_job_fails_after_its_wall_timeout():
    clock = Clock()
    worker = Worker(clock, threads=1)
    never = threading.Event()
    job = worker.submit(lambda: never.wait(3.0), latency_s=0.1, wall_timeout_s=0.05)
    clock.t = 0.2
    assert job.poll() is JobStatus.FAILED
    assert isinstance(job.error, TimeoutError) and "still busy" in str(job.error)
    never.set()
    worker.shutdown()


def test_bad_settings_are_refused():
    worker = Worker(Clock(), threads=0)
    with pytest.raises(WorkerConfigError, match="latency_s"):
        worker.submit(lambda: 1, latency_s=-1.0)
    with pytest.raises(WorkerConfigError, match="wall_timeout_s"):
        worker.submit(lambda: 1, latency_s=0.1, wall_timeout_s=0.0)
    with pytest.raises(WorkerConfigError, match="threads"):
        Worker(Clock(), threads=-1)
