"""Long work (planning, grasp search) off the control period, visible at a deterministic time.

A job is submitted with a declared *latency* in backend time: it is RUNNING until the
backend clock reaches ``submitted_s + latency_s``, and only then is its outcome joined
and published (joining blocks wall time if the thread is not done yet, never simulated
time). So a run's decisions depend on the seed and the simulated clock only, not on how
fast the machine computes, while the tree and the skills never wait for a planner before
the declared time: they see RUNNING until then. The skills (reach, grasp) and the
behaviour tree's jobs use the same worker. A job still busy ``wall_timeout_s`` of wall
time into its join is FAILED with a :class:`TimeoutError` (a hung computation must not
hang the run).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Generic, TypeVar

from pps_bt.errors import ConfigurationError
from pps_bt.skills.skill import SkillError

__all__ = ["Job", "JobError", "JobStatus", "Worker", "WorkerConfigError"]


class JobError(SkillError):
    """A worker job's value was read before it was visible, or after it failed."""


class WorkerConfigError(SkillError, ConfigurationError):
    """A worker or a job was configured wrongly (negative threads, latency or timeout)."""

T = TypeVar("T")


class JobStatus(enum.Enum):
    """Where a job stands at the simulated time it is asked."""

    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class Job(Generic[T]):
    """One submitted piece of work (made by :meth:`Worker.submit`).

    Attributes:
        name: for logs.
        submitted_s: simulated time of the submission [s].
        ready_s: simulated time its outcome becomes visible [s].
    """

    def __init__(self, name: str, submitted_s: float, ready_s: float,
                 future: Future[T], clock: Callable[[], float],
                 wall_timeout_s: float | None = None) -> None:
        self.name = name
        self.submitted_s = submitted_s
        self.ready_s = ready_s
        self._future = future
        self._clock = clock
        self._status = JobStatus.RUNNING
        self._value: T | None = None
        self._error: BaseException | None = None
        self._wall_timeout_s = wall_timeout_s

    def _join(self) -> None:
        try:
            self._value = self._future.result(self._wall_timeout_s)  # blocks wall time only
            self._status = JobStatus.DONE
        except BaseException as error:  # noqa: BLE001 - kept and handed to the reader
            if isinstance(error, TimeoutError):
                error = TimeoutError(f"job {self.name!r} still busy {self._wall_timeout_s} s "
                                     "of wall time after it was due")
                self._future.cancel()
            self._error = error
            self._status = JobStatus.FAILED

    def poll(self, now_s: float | None = None) -> JobStatus:
        """The status at ``now_s`` [s] (default: the worker's clock); joins a due job."""
        now = self._clock() if now_s is None else now_s
        if self._status is JobStatus.RUNNING and now >= self.ready_s - 1e-9:
            self._join()
        return self._status

    @property
    def status(self) -> JobStatus:
        """:meth:`poll` at the worker's clock."""
        return self.poll()

    @property
    def value(self) -> T:
        """The job's result once DONE.

        Raises:
            JobError: not DONE yet, failed (the job's exception is chained) or cancelled.
        """
        status = self.status
        if status is JobStatus.DONE:
            return self._value  # type: ignore[return-value]
        if status is JobStatus.FAILED:
            raise JobError(f"job {self.name!r} failed: {self._error}") from self._error
        raise JobError(f"job {self.name!r} is {status.value}; read its value once DONE "
                       f"(visible at t = {self.ready_s:.3f} s)")

    @property
    def error(self) -> BaseException | None:
        """The exception the job raised (None unless FAILED)."""
        return self._error if self.status is JobStatus.FAILED else None

    def cancel(self) -> None:
        """Forget the job: its outcome is never published (a running thread finishes
        on its own; its result is dropped)."""
        if self._status is JobStatus.RUNNING:
            self._future.cancel()
            self._status = JobStatus.CANCELLED


class Worker:
    """Runs jobs off the tick; publishes each at its declared simulated time.

    Args:
        clock: the simulated clock [s] (the backend's ``time``).
        threads: worker threads; 0 runs each job inline at submission (same results,
            same visibility times: useful where threads are not wanted).
    """

    def __init__(self, clock: Callable[[], float], threads: int = 1) -> None:
        if threads < 0:
            raise WorkerConfigError(f"threads = {threads} must be >= 0")
        self._clock = clock
        self._pool = ThreadPoolExecutor(max_workers=threads) if threads else None
        self._jobs: list[Job[object]] = []

    def submit(self, fn: Callable[[], T], latency_s: float, name: str = "job",
               wall_timeout_s: float | None = None) -> Job[T]:
        """Start ``fn()``; its outcome is visible ``latency_s`` [s] of sim time later.

        Args:
            fn: the work (runs in a worker thread, or inline with ``threads=0``).
            latency_s: backend time between submission and publication [s].
            name: for logs and errors.
            wall_timeout_s: how long the join at publication may wait for a thread still
                busy [s of wall time]; None: as long as it takes.

        Raises:
            WorkerConfigError: a negative or non-finite latency or timeout.
        """
        if not (0.0 <= latency_s < float("inf")):
            raise WorkerConfigError(f"latency_s = {latency_s} must be a finite time >= 0 [s]")
        if wall_timeout_s is not None and not (0.0 < wall_timeout_s < float("inf")):
            raise WorkerConfigError(f"wall_timeout_s = {wall_timeout_s} must be > 0 [s] or None")
        if self._pool is None:
            future: Future[T] = Future()
            try:
                future.set_result(fn())
            except BaseException as error:  # noqa: BLE001 - published at ready time
                future.set_exception(error)
        else:
            future = self._pool.submit(fn)
        now = self._clock()
        job = Job(name, now, now + latency_s, future, self._clock, wall_timeout_s)
        self._jobs.append(job)  # type: ignore[arg-type]
        return job

    def poll(self, now_s: float | None = None) -> list[Job[object]]:
        """Join every job due at ``now_s`` [s]; returns the jobs published now."""
        now = self._clock() if now_s is None else now_s
        published = []
        for job in self._jobs:
            if job._status is JobStatus.RUNNING and job.poll(now) is not JobStatus.RUNNING:
                published.append(job)
        self._jobs = [j for j in self._jobs if j._status is JobStatus.RUNNING]
        return published

    @property
    def pending(self) -> int:
        """Jobs not yet published."""
        return sum(1 for j in self._jobs if j._status is JobStatus.RUNNING)

    def cancel_all(self) -> None:
        """Cancel every pending job."""
        for job in self._jobs:
            job.cancel()
        self._jobs = []

    def shutdown(self) -> None:
        """Cancel pending jobs and stop the threads (waits for a running one)."""
        self.cancel_all()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
