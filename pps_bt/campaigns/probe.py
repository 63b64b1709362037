"""The ``probe`` trial kind: a trial that only draws from its seed.

It runs in microseconds, imports nothing heavy and can be told to sleep, crash, kill its
worker or hang, so it checks a backend end to end (a new Ray cluster, the time limit) and
measures the runner's own cost per trial (``pps-bt bench campaign``). Its outcome is a
pure function of the seed and parameters: the same on every backend and worker.
"""

from __future__ import annotations

import os
import random
import time

from pps_bt.campaigns.errors import CampaignConfigError
from pps_bt.campaigns.trial import SubtaskVerdict, TrialOutcome

__all__ = ["PROBE_SUBTASKS", "probe_trial"]

PROBE_SUBTASKS = ("first", "second", "third")
"""The probe's sub-tasks, in order."""


def probe_trial(seed: int, p_success: float = 0.8, sleep_s: float = 0.0,
                crash: bool = False, die: bool = False, hang: bool = False) -> TrialOutcome:
    """Draw the probe's outcome from ``seed``.

    Each sub-task of :data:`PROBE_SUBTASKS` succeeds with probability
    ``p_success ** (1/3)`` until one fails (so the task succeeds with ``p_success``).

    Args:
        seed: the trial's seed.
        p_success: the task's success probability, in [0, 1].
        sleep_s: wall-clock time to sleep first [s] (a stand-in for real work).
        crash: raise ``RuntimeError`` (a bug in a trial).
        die: end the worker process abruptly with exit code 3 (a segfault, an OOM kill).
        hang: never return (a deadlock): the runner's time limit must end it.

    Returns:
        the outcome, with metrics ``value_m`` (uniform in [0, 1) m) and ``cost_s``
        (exponential, mean 1 s).
    """
    if not 0.0 <= p_success <= 1.0:
        raise CampaignConfigError(f"p_success = {p_success} must be in [0, 1]")
    if sleep_s < 0:
        raise CampaignConfigError(f"sleep_s = {sleep_s} must be >= 0")
    rng = random.Random(seed)
    if sleep_s:
        time.sleep(sleep_s)
    if crash:
        raise RuntimeError(f"probe {seed} crashed, as asked")
    if die:
        os._exit(3)
    while hang:
        time.sleep(1.0)
    p_each = p_success ** (1.0 / len(PROBE_SUBTASKS))
    verdicts: dict[str, SubtaskVerdict] = {}
    for name in PROBE_SUBTASKS:
        if verdicts and list(verdicts.values())[-1] != "success":
            verdicts[name] = "not reached"
        else:
            verdicts[name] = "success" if rng.random() < p_each else "failed"
    failed = [n for n, v in verdicts.items() if v == "failed"]
    return TrialOutcome(
        success=not failed, subtasks=verdicts,
        metrics={"value_m": rng.random(), "cost_s": rng.expovariate(1.0)},
        failure=f"{failed[0]} failed (drawn)" if failed else "")
