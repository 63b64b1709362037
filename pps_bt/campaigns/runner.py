"""Run trials on a local process pool or a Ray cluster: :func:`run_trials`.

Both backends keep a fixed set of workers (``workers`` processes, or Ray actors of one
CPU each) that each run one trial at a time (:func:`~pps_bt.campaigns.worker.execute`),
so a worker's imports and caches (a planner's workspace map, a compiled kernel) are paid
once, not per trial. A trial that raises is recorded ``crashed`` with its traceback; a
worker that dies (segfault, OOM kill) is recorded ``crashed`` for the trial it ran and
replaced; a trial past its ``time_limit_s`` (wall clock, counted from when its worker
took it) is recorded ``timeout``, its worker killed and replaced. The campaign goes on.

The results are the same for the same trials on either backend and any number of
workers: a trial depends on its kind, parameters and seed only (the worker also seeds
``random`` and ``numpy.random`` from the seed before each trial).

``workers=0`` runs the trials in the calling process instead, one after another, through
the same :func:`~pps_bt.campaigns.worker.execute` (so a crash is still recorded with its
traceback and the results are the same): for a debugger's breakpoints, a profiler, or a
test that patches the code a trial calls. Nothing can stop a trial there, so the time
limit is only reported: a trial that ran past it warns (:class:`TimeLimitWarning`) and
keeps its result. The calling process' ``random`` and ``numpy.random`` are reseeded by
each trial.

With a ``journal`` (a JSONL file, :class:`~pps_bt.campaigns.journal.Journal`), each
result is on disk as soon as it arrives, and the trials already in it are not run again:
a restarted campaign resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import multiprocessing.connection
import os
import socket
import subprocess
import sys
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from pps_bt.campaigns.errors import BackendError, CampaignConfigError
from pps_bt.campaigns.journal import Journal, read_journal
from pps_bt.campaigns.trial import Trial, TrialResult

__all__ = ["CAMPAIGN_FILE", "ResultCallback", "TimeLimitWarning", "run_campaign", "run_trials"]

ResultCallback = Callable[[TrialResult], None]

_KILL_GRACE_S = 2.0  # after SIGTERM, before SIGKILL


def _timeout_result(trial: Trial, index: int, started: float, worker: str) -> TrialResult:
    return TrialResult(
        trial, index, "timeout",
        traceback=f"TimeoutError: the trial ran past its time limit of {trial.time_limit_s:g} s;"
                  f" its worker ({worker}) was killed and replaced",
        wall_s=time.perf_counter() - started, worker=worker, finished_at=time.time())


def _died_result(trial: Trial, index: int, started: float, worker: str, why: str
                 ) -> TrialResult:
    return TrialResult(
        trial, index, "crashed",
        traceback=f"WorkerDied: {why} while running the trial; it was replaced",
        wall_s=time.perf_counter() - started, worker=worker, finished_at=time.time())


class _Backend(Protocol):
    def idle(self) -> int: ...
    def submit(self, index: int, trial: Trial) -> None: ...
    def poll(self, timeout_s: float) -> list[TrialResult]: ...
    def close(self) -> None: ...


@dataclass
class _Job:
    index: int
    trial: Trial
    started: float  # perf_counter when the worker took it

    @property
    def deadline(self) -> float:
        return self.started + self.trial.time_limit_s


# ------------------------------------------------------------------------------ local
@dataclass
class _Slot:
    name: str
    process: Any
    conn: Any
    ready: bool = False
    job: _Job | None = None

    @property
    def label(self) -> str:
        return f"{self.name} pid {self.process.pid}"


class _LocalPool:
    """Worker processes, each a fresh interpreter (``python -m pps_bt.campaigns.worker``)
    that talks to this one over a socket pair: no state is inherited from this process,
    and a script that starts a campaign needs no ``if __name__ == "__main__"`` guard (the
    worker never imports it). The workers get this process' ``sys.path``."""

    def __init__(self, workers: int) -> None:
        self._slots = [self._start(f"local-{i}") for i in range(workers)]

    @staticmethod
    def _start(name: str) -> _Slot:
        ours, theirs = socket.socketpair()
        fd = theirs.fileno()
        process = subprocess.Popen(
            [sys.executable, "-m", "pps_bt.campaigns.worker", str(fd), name,
             json.dumps(sys.path)], pass_fds=(fd,))
        theirs.close()
        return _Slot(name, process, multiprocessing.connection.Connection(ours.detach()))

    def _replace(self, slot: _Slot) -> None:
        self._stop(slot)
        fresh = self._start(slot.name)
        slot.process, slot.conn, slot.ready, slot.job = fresh.process, fresh.conn, False, None

    @staticmethod
    def _stop(slot: _Slot) -> None:
        if slot.process.poll() is None:
            slot.process.terminate()
            try:
                slot.process.wait(_KILL_GRACE_S)
            except subprocess.TimeoutExpired:
                slot.process.kill()
                slot.process.wait()
        slot.conn.close()

    def idle(self) -> int:
        return sum(s.ready and s.job is None for s in self._slots)

    def submit(self, index: int, trial: Trial) -> None:
        slot = next(s for s in self._slots if s.ready and s.job is None)
        slot.job = _Job(index, trial, time.perf_counter())
        slot.conn.send({**trial.to_json(), "index": index})

    def poll(self, timeout_s: float) -> list[TrialResult]:
        now = time.perf_counter()
        deadlines = [s.job.deadline for s in self._slots if s.job is not None]
        wait_s = max(0.0, min([timeout_s, *(d - now for d in deadlines)]))
        multiprocessing.connection.wait([s.conn for s in self._slots], wait_s)
        out: list[TrialResult] = []
        for slot in self._slots:
            out.extend(self._check(slot))
        return out

    def _check(self, slot: _Slot) -> list[TrialResult]:
        message: Any = None
        dead = False
        try:
            if slot.conn.poll():
                message = slot.conn.recv()
        except (EOFError, OSError):
            dead = True  # the worker's end closed: it exited or was killed
        if message == "ready":
            slot.ready = True
            return []
        if message is not None and slot.job is not None:
            slot.job = None
            return [TrialResult.from_json(message)]
        if dead:
            job, label, was_ready = slot.job, slot.label, slot.ready
            try:
                code = slot.process.wait(_KILL_GRACE_S)
            except subprocess.TimeoutExpired:
                code = None
            self._replace(slot)
            if job is None:
                if not was_ready:
                    raise BackendError(f"a local worker exited (code {code}) before it was "
                                       "ready: see its error output above")
                return []
            return [_died_result(job.trial, job.index, job.started, label,
                                 f"the worker process exited with code {code}")]
        if slot.job is not None and time.perf_counter() > slot.job.deadline:
            job, label = slot.job, slot.label
            self._replace(slot)
            return [_timeout_result(job.trial, job.index, job.started, label)]
        return []

    def close(self) -> None:
        for slot in self._slots:
            if slot.job is None and slot.process.poll() is None:
                try:
                    slot.conn.send(None)
                except OSError:
                    pass
        for slot in self._slots:
            if slot.job is None:
                try:
                    slot.process.wait(_KILL_GRACE_S)
                except subprocess.TimeoutExpired:
                    pass
            self._stop(slot)


# ------------------------------------------------------------------------------ in process
class TimeLimitWarning(UserWarning):
    """A trial run in this process (``workers=0``) took longer than its ``time_limit_s``:
    a worker pool would have killed it and recorded ``timeout``."""


class _InProcess:
    """``workers=0``: each trial runs in this process when :meth:`poll` is called, one
    after another, by the workers' own :func:`~pps_bt.campaigns.worker.execute`; its
    time limit is reported (a :class:`TimeLimitWarning`), not enforced."""

    def __init__(self) -> None:
        self._label = f"in-process pid {os.getpid()}"
        self._queue: deque[tuple[int, Trial]] = deque()

    def idle(self) -> int:
        return 0 if self._queue else 1

    def submit(self, index: int, trial: Trial) -> None:
        self._queue.append((index, trial))

    def poll(self, timeout_s: float) -> list[TrialResult]:
        from pps_bt.campaigns.worker import execute

        if not self._queue:
            return []
        index, trial = self._queue.popleft()
        result = TrialResult.from_json(execute({**trial.to_json(), "index": index},
                                               self._label))
        if result.wall_s > trial.time_limit_s:
            warnings.warn(
                f"trial {trial.group} seed {trial.seed} ran {result.wall_s:.3g} s, past its "
                f"time limit of {trial.time_limit_s:g} s (in this process it is not "
                "stopped; with workers >= 1 it would be recorded 'timeout')",
                TimeLimitWarning, stacklevel=3)
        return [result]

    def close(self) -> None:
        self._queue.clear()


# ------------------------------------------------------------------------------ ray
@dataclass
class _Actor:
    handle: Any
    pinged: Any  # the ref of its ping until it answered, then None
    label: str = ""
    job: _Job | None = None
    ref: Any = None


class _RayPool:
    """Ray actors of one CPU each (``workers``, or the cluster's CPUs, at ``most``);
    ``address`` ``"auto"`` starts a local cluster unless Ray is already initialised in
    this process (then that cluster is used)."""

    def __init__(self, address: str, workers: int | None, most: int) -> None:
        try:
            import ray
        except ImportError as exc:
            raise BackendError("the Ray backend needs the 'ray' package: pip install ray") \
                from exc
        from pps_bt.campaigns.worker import RayWorker

        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            try:
                if address == "auto":
                    ray.init(num_cpus=workers, include_dashboard=False,
                             log_to_driver=False)
                else:
                    ray.init(address=address, log_to_driver=False)
            except Exception as exc:  # noqa: BLE001 - any failure to start is the backend's
                raise BackendError(f"cannot start or reach the Ray cluster {address!r}: "
                                   f"{exc}") from exc
            self._owns = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = min(most, workers if workers is not None else max(1, cpus))
        self._cls = ray.remote(num_cpus=1, max_restarts=0)(RayWorker)
        self._actors = [self._start() for _ in range(n)]

    def _start(self) -> _Actor:
        handle: Any = self._cls.remote()
        return _Actor(handle, handle.ping.remote())

    def idle(self) -> int:
        return sum(a.pinged is None and a.job is None for a in self._actors)

    def submit(self, index: int, trial: Trial) -> None:
        actor = next(a for a in self._actors if a.pinged is None and a.job is None)
        actor.job = _Job(index, trial, time.perf_counter())
        actor.ref = actor.handle.run.remote({**trial.to_json(), "index": index})

    def _replace(self, i: int) -> None:
        try:
            self._ray.kill(self._actors[i].handle, no_restart=True)
        except Exception:  # noqa: BLE001, S110 - already dead is fine
            pass
        self._actors[i] = self._start()

    def poll(self, timeout_s: float) -> list[TrialResult]:
        ray = self._ray
        now = time.perf_counter()
        deadlines = [a.job.deadline for a in self._actors if a.job is not None]
        wait_s = max(0.0, min([timeout_s, *(d - now for d in deadlines)]))
        refs = [a.pinged if a.pinged is not None else a.ref for a in self._actors
                if a.pinged is not None or a.job is not None]
        if refs:
            ray.wait(refs, num_returns=1, timeout=wait_s)
            done, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
        else:
            done = []
        ready = set(done)
        out: list[TrialResult] = []
        for i, actor in enumerate(self._actors):
            if actor.pinged is not None and actor.pinged in ready:
                try:
                    actor.label = ray.get(actor.pinged)
                except Exception as exc:  # noqa: BLE001
                    raise BackendError(f"a Ray worker failed to start: {exc}") from exc
                actor.pinged = None
            elif actor.job is not None and actor.ref in ready:
                job = actor.job
                try:
                    out.append(TrialResult.from_json(ray.get(actor.ref)))
                    actor.job = actor.ref = None
                except Exception as exc:  # noqa: BLE001 - the actor died under the trial
                    self._replace(i)
                    out.append(_died_result(job.trial, job.index, job.started,
                                            actor.label,
                                            f"{type(exc).__name__}: "
                                            f"{str(exc).split('. ')[0]}"))
            elif actor.job is not None and time.perf_counter() > actor.job.deadline:
                job, label = actor.job, actor.label
                self._replace(i)
                out.append(_timeout_result(job.trial, job.index, job.started, label))
        return out

    def close(self) -> None:
        for actor in self._actors:
            try:
                self._ray.kill(actor.handle, no_restart=True)
            except Exception:  # noqa: BLE001, S110
                pass
        if self._owns:
            self._ray.shutdown()


# ------------------------------------------------------------------------------ driver
@contextmanager
def _progress(total: int, done: int, desc: str, enabled: bool) -> Iterator[Any]:
    if not enabled:
        yield None
        return
    try:
        from tqdm import tqdm
    except ImportError:  # no bar without tqdm; the run is the same
        yield None
        return
    bar = tqdm(total=total, initial=done, desc=desc, unit="trial", file=sys.stderr,
               dynamic_ncols=True, smoothing=0.1)
    try:
        yield bar
    finally:
        bar.close()


def _check_trials(trials: Sequence[Trial]) -> None:
    seen: dict[str, int] = {}
    for i, trial in enumerate(trials):
        if not isinstance(trial, Trial):
            raise CampaignConfigError(f"trials[{i}] is a {type(trial).__name__}, not a Trial")
        if trial.id in seen:
            raise CampaignConfigError(
                f"trials[{i}] repeats trials[{seen[trial.id]}] ({trial.group}, seed "
                f"{trial.seed}): give every trial its own seed")
        seen[trial.id] = i


def run_trials(trials: Sequence[Trial], *, workers: int | None = None,
               ray: str | None = None, journal: str | Path | None = None,
               progress: bool = False, on_result: ResultCallback | None = None,
               desc: str = "trials") -> list[TrialResult]:
    """Run ``trials`` and return their results in the order of ``trials``.

    Args:
        trials: the trials (distinct: no two with the same kind, parameters and seed).
        workers: local worker processes (default: the CPUs this process may use), or
            with ``ray`` the number of Ray actors (default: the cluster's CPUs). ``0``:
            no workers, the trials run in this process one after another (for debuggers
            and profilers; time limits are only reported, see the module docstring).
        ray: None for the local process pool; ``"auto"`` for Ray on this machine (a
            local cluster started for the run and shut down after, unless Ray is
            already initialised in this process); or a cluster address
            (``"ray://head:10001"``, ``"head:6379"``).
        journal: a JSONL file: results are appended as they finish and trials already
            in it are not run again (their recorded results are returned).
        progress: show a progress bar with the ETA on stderr (tqdm).
        on_result: called in this process with each new result as it arrives.
        desc: the progress bar's label.

    Returns:
        one result per trial, ``index`` its position in ``trials``.

    Raises:
        CampaignConfigError: repeated trials, workers < 0, workers = 0 with ``ray``.
        BackendError: the backend cannot start (Ray unreachable, workers failing to start).
        KeyboardInterrupt: the run was interrupted; the results so far are in the journal.
    """
    _check_trials(trials)
    if workers is not None and workers < 0:
        raise CampaignConfigError(f"workers = {workers} must be >= 0 (0: in this process)")
    if workers == 0 and ray is not None:
        raise CampaignConfigError("workers = 0 runs the trials in this process: it cannot "
                                  "be combined with ray; give ray the number of actors")
    index_of = {t.id: i for i, t in enumerate(trials)}
    results: dict[int, TrialResult] = {}
    book = Journal(journal) if journal is not None else None
    if journal is not None:
        for old in read_journal(journal):
            if old.trial.id in index_of:
                i = index_of[old.trial.id]
                results[i] = dataclasses.replace(old, index=i, trial=trials[i])
    todo = deque(i for i in range(len(trials)) if i not in results)
    if not todo:
        return [results[i] for i in range(len(trials))]
    n_local = workers if workers is not None else max(1, len(os.sched_getaffinity(0)))
    backend: _Backend = (_RayPool(ray, workers, len(todo)) if ray is not None
                         else _InProcess() if n_local == 0
                         else _LocalPool(min(n_local, len(todo))))
    failures = sum(not r.success for r in results.values())
    try:
        with _progress(len(trials), len(results), desc, progress) as bar:
            running = 0
            while todo or running:
                while todo and backend.idle():
                    i = todo.popleft()
                    backend.submit(i, trials[i])
                    running += 1
                for result in backend.poll(0.5):
                    running -= 1
                    results[result.index] = result
                    if book is not None:
                        book.append(result)
                    failures += not result.success
                    if bar is not None:
                        bar.set_postfix_str(f"failed {failures}", refresh=False)
                        bar.update(1)
                    if on_result is not None:
                        on_result(result)
    finally:
        backend.close()
        if book is not None:
            book.close()
    return [results[i] for i in range(len(trials))]



CAMPAIGN_FILE = "campaign.json"
"""What a campaign folder was run with: name, description, source and the trial list."""


def run_campaign(campaign: Any, out_dir: str | Path, *, workers: int | None = None,
                 ray: str | None = None, progress: bool = True,
                 on_result: ResultCallback | None = None) -> list[TrialResult]:
    """Run a :class:`~pps_bt.campaigns.campaign.Campaign` into ``out_dir``, resuming what
    a previous run of it there left.

    Writes ``campaign.json`` (the trials), ``results.jsonl`` (the journal, as trials
    finish) and ``results.parquet`` (consolidated at the end, also when interrupted).
    The report is :func:`pps_bt.experiments.campaign_report.write_report` (``pps-bt
    campaign run`` writes it too).

    Args:
        campaign: the campaign; out_dir: its folder.
        workers: as :func:`run_trials` (default: the campaign's ``workers``).
        ray, progress, on_result: as :func:`run_trials`.

    Returns:
        the results, in the campaign's order.
    """
    from pps_bt.campaigns.journal import JOURNAL, PARQUET, write_parquet

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    source = Path(campaign.source).read_text(encoding="utf-8") if campaign.source and \
        Path(campaign.source).exists() else ""
    (out / CAMPAIGN_FILE).write_text(json.dumps({
        "name": campaign.name, "description": campaign.description,
        "source": campaign.source, "source_text": source,
        "trials": [t.to_json() for t in campaign.trials]}, indent=1), encoding="utf-8")
    n = workers if workers is not None else campaign.workers
    try:
        results = run_trials(campaign.trials, workers=n, ray=ray, journal=out / JOURNAL,
                             progress=progress, on_result=on_result, desc=campaign.name)
    finally:  # also when interrupted: what finished, of this campaign's trials
        ids = {t.id: i for i, t in enumerate(campaign.trials)}
        finished = [dataclasses.replace(r, index=ids[r.trial.id])
                    for r in read_journal(out / JOURNAL) if r.trial.id in ids]
        if finished:
            write_parquet(finished, out / PARQUET)
    write_parquet(results, out / PARQUET)
    return results
