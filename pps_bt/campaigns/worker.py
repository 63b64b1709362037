"""What runs inside a worker: one trial from its JSON form to its result's JSON form.

:func:`execute` is the whole job of a worker on any backend (a local process, a Ray
actor): import the kind, seed the global generators from the trial's seed (so trial
functions that use ``random`` or ``numpy.random`` give the same result on any worker),
call the function, catch what it raises with its traceback, and measure wall time and
the worker's resident memory. :func:`local_worker_main` is the loop of a local process.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
import threading
import time
import traceback
from typing import Any

from pps_bt.campaigns.trial import Trial, TrialResult, outcome_from

__all__ = ["RayWorker", "execute", "local_worker_main", "rss_mb"]

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS")


def rss_mb() -> float:
    """This process' resident memory [MiB] (NaN where /proc is missing)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return float("nan")


def _seed_globals(seed: int) -> None:
    random.seed(seed)
    np = sys.modules.get("numpy")
    if np is not None:
        np.random.seed(seed % 2**32)


def execute(payload: dict[str, Any], worker: str) -> dict[str, Any]:
    """Run the trial of ``payload`` (``Trial.to_json()`` plus ``index``) here.

    Returns:
        the :class:`TrialResult`'s JSON form: ``ok``, or ``crashed`` with the traceback
        when the function raised or returned something that is not an outcome or not
        JSON-ready.
    """
    from pps_bt.campaigns.kinds import load_kind

    trial = Trial.from_json(payload)
    index = int(payload["index"])
    t0 = time.perf_counter()
    try:
        fn = load_kind(trial.kind)
        _seed_globals(trial.seed)
        outcome = outcome_from(fn(trial.seed, **trial.params))
        wall = time.perf_counter() - t0
        result = TrialResult.from_outcome(trial, index, outcome, wall_s=wall, worker=worker,
                                          rss_mb=rss_mb(), finished_at=time.time())
        out = result.to_json()
        json.dumps(out, allow_nan=False)  # the journal must be able to hold it
        return out
    except Exception:  # noqa: BLE001 - any failure of a trial is its result
        return TrialResult(trial, index, "crashed", traceback=traceback.format_exc(),
                           wall_s=time.perf_counter() - t0, worker=worker, rss_mb=rss_mb(),
                           finished_at=time.time()).to_json()


def _exit_with_parent(parent: int, period_s: float = 1.0) -> None:
    """End this worker once its parent is gone (killed with SIGKILL, say), even in the
    middle of a trial that hangs: no orphan keeps running."""
    while os.getppid() == parent:
        time.sleep(period_s)
    os._exit(1)


def local_worker_main(conn: Any, name: str) -> None:
    """The loop of a local worker process: ``"ready"``, then one result per trial received
    on ``conn`` (a :class:`multiprocessing.connection.Connection`), until it receives
    ``None`` or its parent goes. Interrupts are the parent's to handle (ignored here)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in _THREAD_VARS:  # one core per worker unless the user said otherwise
        os.environ.setdefault(var, "1")
    label = f"{name} pid {os.getpid()}"
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True).start()
    conn.send("ready")
    while True:
        try:
            payload = conn.recv()
        except EOFError:
            return
        if payload is None:
            return
        conn.send(execute(payload, label))


class RayWorker:
    """The body of a Ray actor that runs trials (wrapped by ``ray.remote`` in the runner)."""

    def __init__(self) -> None:
        import ray

        self.label = f"ray pid {os.getpid()} on {ray.util.get_node_ip_address()}"  # type: ignore[no-untyped-call]

    def ping(self) -> str:
        """Answers once the actor is up (its start is not charged to a trial's limit)."""
        return self.label

    def run(self, payload: dict[str, Any]) -> dict[str, Any]:
        """One trial (:func:`execute`)."""
        return execute(payload, self.label)


def _main(argv: list[str]) -> None:
    """``python -m pps_bt.campaigns.worker FD NAME SYS_PATH_JSON`` (started by the runner)."""
    from multiprocessing.connection import Connection

    fd, name, path = int(argv[0]), argv[1], json.loads(argv[2])
    sys.path[:] = [p for p in path if isinstance(p, str)]
    local_worker_main(Connection(fd), name)


if __name__ == "__main__":
    _main(sys.argv[1:])
