"""Trial functions for the campaign tests, importable by worker processes (the runner
gives its workers the test process' ``sys.path``, where pytest put ``tests/``)."""

from __future__ import annotations

import random

import numpy as np


def global_draws(seed: int, scale: float = 1.0) -> dict[str, object]:
    """Uses the global generators only: equal results on every worker prove the runner
    seeds them from the trial's seed."""
    a = random.random()
    b = float(np.random.random_sample())  # noqa: NPY002 - the global generator is the point
    return {"success": a < 0.5, "metrics": {"a_m": scale * a, "b_m": scale * b}}


def not_json(seed: int) -> dict[str, object]:
    """Returns data the journal cannot hold."""
    return {"success": True, "data": {"thing": object()}}
