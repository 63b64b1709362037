"""``pps-bt bench knowledge``: what the OPC's safety costs, against a plain dict of dicts.

The same workload runs on the OPC in plain memory (``OPC()``), on in-memory SQLite
(``OPC(":memory:")``), on an SQLite file, and on a bare ``dict`` of ``dict`` s (no
validation, no index, no lock, no events, no persistence) in the same process, with the
same entities and updates, for 1k, 10k and 100k entities:

* ``add``: bulk insertion inside one transaction [entities/s];
* ``set``: perception-like partial updates (position + valence), one commit each [1/s];
  ``set_cpu``: the same, counted in CPU time of this process (on a shared machine it
  shows the cost without the time spent waiting for a core; ``config`` has the load);
* ``set_txn``: the same updates, 100 per transaction [1/s];
* ``ask_selective`` (~5 % of the objects: ``kind == object and valence < -0.9``) and
  ``ask_broad`` (~50 %: ``kind == object and position[2] > 0``), warm [us per ask]
  (``ask_selective_per_s``: the same as queries per second);
* ``ask_after_set``: one update then one selective ask (the index catches up) [us];
* ``get`` by id [1/s];
* ``ask_*_count``: how many entities each query returned (the OPC and the dict must agree);
* event latency: from the start of ``set`` to the subscriber's callback, median and p99 [us].

Ratios ``*_x``: ``..._set_cost_x`` = dict updates/s over OPC updates/s (how many times
slower the safe store writes), ``..._ask_speedup_x`` = dict scan time over OPC ask time.
Each figure is the median over ``trials`` repetitions.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["run", "SELECTIVE", "BROAD"]

SELECTIVE = "kind == object and valence < -0.9"
BROAD = "kind == object and position[2] > 0"
_LABELS = ("duck", "octopus", "bottle", "ladybug", "box")


def _select_selective(entity: dict[str, Any]) -> bool:
    return entity.get("kind") == "object" and entity.get("valence", 0.0) < -0.9


def _select_broad(entity: dict[str, Any]) -> bool:
    position = entity.get("position")
    return entity.get("kind") == "object" and position is not None and position[2] > 0


def _workload(n: int, updates: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    return {
        "positions": rng.uniform(-0.6, 0.6, (n, 3)).tolist(),
        "valences": rng.uniform(-1.0, 1.0, n).tolist(),
        "labels": [_LABELS[i] for i in rng.integers(0, len(_LABELS), n)],
        "targets": rng.integers(0, n, updates).tolist(),
        "new_positions": rng.uniform(-0.6, 0.6, (updates, 3)).tolist(),
        "new_valences": rng.uniform(-1.0, 1.0, updates).tolist(),
    }


def _time(fn: Callable[[], Any], repeat: int) -> float:
    """Mean seconds per call of ``fn`` over ``repeat`` calls."""
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def _run_opc(path: str | None, n: int, w: dict[str, Any], asks: int) -> dict[str, float]:
    from pps_bt.knowledge.entities import Object
    from pps_bt.knowledge.store import OPC

    clock = [0.0]
    opc = OPC(path, clock=lambda: clock[0])
    objects = [
        Object(
            name=f"object{i}",
            position=w["positions"][i],
            valence=w["valences"][i],
            label=w["labels"][i],
            present=True,
        )
        for i in range(n)
    ]
    start = time.perf_counter()
    with opc.transaction():
        ids = [opc.add(obj, source="bench") for obj in objects]
    add_s = time.perf_counter() - start
    opc.ask(SELECTIVE)  # builds the columns both queries use, once
    opc.ask(BROAD)
    targets = [ids[i] for i in w["targets"]]
    positions, valences = w["new_positions"], w["new_valences"]
    start, cpu_start = time.perf_counter(), time.process_time()
    for k, entity_id in enumerate(targets):
        clock[0] += 0.001
        opc.set(entity_id, source="bench", position=positions[k], valence=valences[k])
    set_s = (time.perf_counter() - start) / len(targets)
    set_cpu_s = (time.process_time() - cpu_start) / len(targets)
    start = time.perf_counter()
    for first in range(0, len(targets), 100):
        with opc.transaction():
            for k in range(first, min(first + 100, len(targets))):
                opc.set(targets[k], source="bench", position=positions[k], valence=valences[k])
    set_txn_s = (time.perf_counter() - start) / len(targets)
    selective_count = len(opc.ask(SELECTIVE))
    broad_count = len(opc.ask(BROAD))
    selective_s = _time(lambda: opc.ask(SELECTIVE), asks)
    broad_s = _time(lambda: opc.ask(BROAD), max(asks // 4, 5))
    k_box = [0]

    def set_then_ask() -> None:
        k = k_box[0] % len(targets)
        k_box[0] += 1
        opc.set(targets[k], source="bench", valence=valences[k])
        opc.ask(SELECTIVE)

    after_set_s = _time(set_then_ask, asks)
    get_ids = targets[: min(len(targets), 5000)]
    start = time.perf_counter()
    for entity_id in get_ids:
        opc.get(entity_id)
    get_s = (time.perf_counter() - start) / len(get_ids)
    latencies: list[float] = []
    mark = [0.0]
    unsubscribe = opc.subscribe(lambda event: latencies.append(time.perf_counter() - mark[0]))
    for k, entity_id in enumerate(targets[:2000]):
        mark[0] = time.perf_counter()
        opc.set(entity_id, source="bench", valence=valences[k])
    unsubscribe()
    opc.close()
    latencies.sort()
    return {
        "add_per_s": n / add_s,
        "set_per_s": 1.0 / set_s,
        "set_cpu_per_s": 1.0 / max(set_cpu_s, 1e-9),
        "set_txn_per_s": 1.0 / set_txn_s,
        "ask_selective_us": selective_s * 1e6,
        "ask_selective_per_s": 1.0 / selective_s,
        "ask_broad_us": broad_s * 1e6,
        "ask_selective_count": float(selective_count),
        "ask_broad_count": float(broad_count),
        "ask_after_set_us": after_set_s * 1e6,
        "get_per_s": 1.0 / get_s,
        "event_latency_median_us": latencies[len(latencies) // 2] * 1e6,
        "event_latency_p99_us": latencies[int(len(latencies) * 0.99)] * 1e6,
    }


def _run_dict(n: int, w: dict[str, Any], asks: int) -> dict[str, float]:
    store: dict[int, dict[str, Any]] = {}
    start = time.perf_counter()
    for i in range(n):
        store[i + 1] = {
            "kind": "object",
            "name": f"object{i}",
            "position": list(w["positions"][i]),
            "valence": w["valences"][i],
            "label": w["labels"][i],
            "present": True,
            "stamp": {"time_s": 0.0, "source": "bench"},
        }
    add_s = time.perf_counter() - start
    targets = [i + 1 for i in w["targets"]]
    positions, valences = w["new_positions"], w["new_valences"]
    start, cpu_start = time.perf_counter(), time.process_time()
    for k, entity_id in enumerate(targets):
        store[entity_id].update(
            position=positions[k],
            valence=valences[k],
            stamp={"time_s": k * 1e-3, "source": "bench"},
        )
    set_s = (time.perf_counter() - start) / len(targets)
    set_cpu_s = (time.process_time() - cpu_start) / len(targets)
    values = store.values()
    selective_count = sum(1 for e in values if _select_selective(e))
    broad_count = sum(1 for e in values if _select_broad(e))
    repeat = max(asks // 20, 3)
    selective_s = _time(lambda: [e for e in values if _select_selective(e)], repeat)
    broad_s = _time(lambda: [e for e in values if _select_broad(e)], repeat)
    start = time.perf_counter()
    for entity_id in targets[:5000]:
        store[entity_id]  # noqa: B018 - the lookup is what is timed
    get_s = (time.perf_counter() - start) / len(targets[:5000])
    return {
        "add_per_s": n / add_s,
        "set_per_s": 1.0 / set_s,
        "set_cpu_per_s": 1.0 / max(set_cpu_s, 1e-9),
        "ask_selective_us": selective_s * 1e6,
        "ask_selective_per_s": 1.0 / selective_s,
        "ask_broad_us": broad_s * 1e6,
        "ask_selective_count": float(selective_count),
        "ask_broad_count": float(broad_count),
        "get_per_s": 1.0 / get_s,
    }


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; see the module docstring for what is measured."""
    trials = trials if trials is not None else (1 if quick else 3)
    load_start = os.getloadavg()[0]
    sizes = (1_000, 10_000, 100_000)
    updates = 2_000 if quick else 10_000
    asks = 100 if quick else 400
    backends: dict[str, str | None] = {"memory": None, "sqlite_mem": ":memory:", "sqlite_file": ""}
    metrics: dict[str, float] = {}
    baseline: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            w = _workload(n, updates, seed)
            runs: dict[str, list[dict[str, float]]] = {name: [] for name in (*backends, "dict")}
            for trial in range(trials):
                runs["dict"].append(_run_dict(n, w, asks))
                for name, path in backends.items():
                    if quick and n == sizes[-1] and name != "memory":
                        continue  # the 100k SQLite runs take minutes on a small machine
                    if path == "":
                        path = os.path.join(tmp, f"bench_{n}_{trial}.db")
                    runs[name].append(_run_opc(path, n, w, asks))
            for name, results in runs.items():
                if not results:
                    continue
                target = baseline if name == "dict" else metrics
                for key in results[0]:
                    target[f"{name}_{n}_{key}"] = statistics.median(r[key] for r in results)
            for name in backends:
                if f"{name}_{n}_set_per_s" in metrics:
                    metrics[f"{name}_{n}_set_cost_x"] = (
                        baseline[f"dict_{n}_set_per_s"] / metrics[f"{name}_{n}_set_per_s"]
                    )
                    metrics[f"{name}_{n}_ask_speedup_x"] = (
                        baseline[f"dict_{n}_ask_selective_us"]
                        / metrics[f"{name}_{n}_ask_selective_us"]
                    )
    return {
        "bench": "knowledge",
        "metrics": metrics,
        "baseline": baseline,
        "config": {
            "sizes": list(sizes),
            "updates": updates,
            "asks": asks,
            "trials": trials,
            "seed": seed,
            "queries": {"selective": SELECTIVE, "broad": BROAD},
            "quick_skips": "SQLite at 100k" if quick else "",
            "load_average_1min_start": load_start,
            "load_average_1min_end": os.getloadavg()[0],
            "cpu_count": os.cpu_count(),
        },
    }
