"""The benchmark runner behind ``pps-bt bench NAME``.

A benchmark is a module with ``run(quick: bool, seed: int, trials: int | None) -> dict``
returning ``{"bench", "metrics", "baseline", "config"}``: ``metrics`` and ``baseline`` are
flat ``name -> number`` maps whose names end in their unit (``_ms``, ``_us``, ``_hz``,
``_fps``, ``_m``, ``_pct``, ``_x``, ...), ``config`` says what was run. The runner checks
that form and prints the object as the last line of output, so scripts can parse it.
"""

from __future__ import annotations

import importlib
import json
import math
from typing import Any

from pps_bt.errors import ConfigurationError

__all__ = ["BENCHES", "UNIT_SUFFIXES", "run_bench", "validate_result"]

BENCHES: dict[str, str] = {
    "sim": "pps_bt.experiments.bench_sim",
    "knowledge": "pps_bt.experiments.bench_knowledge",
    "pps": "pps_bt.experiments.bench_pps",
    "control": "pps_bt.experiments.bench_control",
    "planner": "pps_bt.experiments.bench_planner",
    "perception": "pps_bt.experiments.bench_perception",
    "grasp": "pps_bt.experiments.bench_grasp",
    "dialogue": "pps_bt.experiments.bench_dialogue",
    "handover": "pps_bt.experiments.bench_handover",
    "bags": "pps_bt.experiments.bench_bags",
    "campaign": "pps_bt.experiments.bench_campaign",
}

UNIT_SUFFIXES: tuple[str, ...] = (
    "_ms",
    "_us",
    "_ns",
    "_s",
    "_hz",
    "_fps",
    "_m",
    "_cm",
    "_mm",
    "_px",
    "_pct",
    "_x",
    "_count",
    "_per_s",
    "_mb",
    "_rad",
    "_deg",
    "_rad_s",
    "_bytes",
)


def validate_result(result: dict[str, Any]) -> dict[str, Any]:
    """Check that a benchmark result has the documented form; return it unchanged."""
    for key in ("bench", "metrics", "baseline", "config"):
        if key not in result:
            raise ConfigurationError(f"benchmark result lacks {key!r}")
    for section in ("metrics", "baseline"):
        for name, value in result[section].items():
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ConfigurationError(f"{section}.{name} = {value!r} is not a number")
            if not math.isfinite(float(value)):
                raise ConfigurationError(f"{section}.{name} is not finite ({value})")
            if not name.endswith(UNIT_SUFFIXES):
                raise ConfigurationError(
                    f"{section}.{name} has no unit suffix; end it with one of {UNIT_SUFFIXES}"
                )
    return result


def run_bench(
    name: str, quick: bool = False, seed: int = 0, trials: int | None = None
) -> dict[str, Any]:
    """Run the benchmark ``name`` and return its validated result."""
    if name not in BENCHES:
        raise ConfigurationError(f"unknown benchmark {name!r}; known: {sorted(BENCHES)}")
    module = importlib.import_module(BENCHES[name])
    result: dict[str, Any] = module.run(quick=quick, seed=seed, trials=trials)
    return validate_result(result)


def dumps(result: dict[str, Any]) -> str:
    """One-line JSON of a benchmark result (the last thing ``pps-bt bench`` prints)."""
    return json.dumps(result, sort_keys=False)
