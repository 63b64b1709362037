"""``pps-bt bench dialogue``: the intent parser on the dialogue test set.

On every case of ``pps_bt/dialogue/data/intents.yaml`` (requests of every kind with
politeness, synonyms, word order and typos, and lines to refuse):

* ``intent_accuracy_pct``: cases read right (kind, object and, where given, refusal);
* ``refusal_accuracy_pct``: of the cases that must be refused, those refused;
* ``wrong_action_count``: lines read as an action (give, put, take, teach) other than
  the labelled one: the error that matters most (0 is the goal);
* ``parse_p50_us`` / ``parse_p99_us``: time per line with the parser's typo cache warm
  (every line parsed once before); ``parse_cold_p50_us`` / ``parse_cold_p99_us``: the
  same with the cache emptied before each line (first sight of every word);
  ``parse_cpu_p50_us`` / ``parse_cpu_p99_us``: warm, in this thread's CPU time (on a
  shared machine the wall-clock p99 is mostly time spent waiting for a core).

The baseline, in the same process on the same lines: a naive keyword matcher (the first
cue word found decides the kind, the first exact object name the object; no typos, no
refusal reasons, no negation), with the same accuracy and time figures and the ratios
``accuracy_gain_pct`` (parser minus baseline) and ``parse_cost_x`` (parser p50 over
baseline p50). Times are wall-clock on this machine; the config has the load average.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from typing import Any

from pps_bt.dialogue import DEFAULT_OBJECTS, Intent, IntentParser, load_cases, score
from pps_bt.dialogue.testset import TEST_SET, IntentCase

__all__ = ["run", "keyword_intent"]

_ACTIONS = ("give", "put_in_basket", "take", "teach")
_KEYWORDS: tuple[tuple[str, str], ...] = (
    ("stop", "stop"), ("basket", "put_in_basket"), ("this is", "teach"),
    ("take", "take"), ("give", "give"), ("hand", "give"), ("pass", "give"),
    ("bring", "give"), ("have", "give"), ("hello", "greet"), ("hi", "greet"))


def keyword_intent(text: str) -> Intent:
    """The baseline: the first keyword found decides the kind, the first object name
    found (exact word) the object."""
    low = text.lower()
    words = [w.strip(".,!?;") for w in low.split()]
    kind = next((k for key, k in _KEYWORDS if key in low), "unknown")
    obj = next((name for w in words for name in DEFAULT_OBJECTS if w == name), None)
    if kind == "teach" and obj is None and words:
        obj = words[-1]
    if kind in ("stop", "greet", "unknown"):
        obj = None
    return Intent(kind, obj, 1.0 if kind != "unknown" else 0.0)  # type: ignore[arg-type]


def _times_us(fn: Callable[[str], Intent], cases: list[IntentCase], repeats: int,
              before: Callable[[], None] | None = None,
              clock: Callable[[], int] = time.perf_counter_ns) -> list[float]:
    out: list[float] = []
    for _ in range(repeats):
        for case in cases:
            if before is not None:
                before()
            t0 = clock()
            fn(case.text)
            out.append((clock() - t0) / 1e3)
    return out


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _wrong_actions(fn: Callable[[str], Intent], cases: list[IntentCase]) -> int:
    wrong = 0
    for case in cases:
        got = fn(case.text)
        if got.kind in _ACTIONS and not case.accepts(got):
            wrong += 1
    return wrong


def run(quick: bool = False, seed: int = 0, trials: int | None = None) -> dict[str, Any]:
    """Run the benchmark; see the module docstring (``trials``: timing repeats)."""
    repeats = trials if trials is not None else (3 if quick else 30)
    load0 = os.getloadavg()[0]
    cases = load_cases()
    parser = IntentParser()
    refusals = [c for c in cases if c.kind == "unknown"]
    result = score(parser, cases)
    refused = score(parser, refusals)
    _times_us(parser.parse, cases, 1)  # warm the typo cache
    warm = _times_us(parser.parse, cases, repeats)
    cpu = _times_us(parser.parse, cases, repeats, clock=time.thread_time_ns)

    cold = _times_us(parser.parse, cases, max(1, repeats // 3), before=parser.clear_cache)
    base = score(keyword_intent, cases)
    base_refused = score(keyword_intent, refusals)
    base_t = _times_us(keyword_intent, cases, repeats)
    p50, base_p50 = statistics.median(warm), statistics.median(base_t)
    return {
        "bench": "dialogue",
        "metrics": {
            "intent_accuracy_pct": round(result.accuracy_pct, 2),
            "refusal_accuracy_pct": round(refused.accuracy_pct, 2),
            "wrong_action_count": _wrong_actions(parser.parse, cases),
            "parse_p50_us": round(p50, 1),
            "parse_p99_us": round(_pct(warm, 0.99), 1),
            "parse_cpu_p50_us": round(statistics.median(cpu), 1),
            "parse_cpu_p99_us": round(_pct(cpu, 0.99), 1),
            "parse_cold_p50_us": round(statistics.median(cold), 1),
            "parse_cold_p99_us": round(_pct(cold, 0.99), 1),
            "cases_count": len(cases),
        },
        "baseline": {
            "keyword_intent_accuracy_pct": round(base.accuracy_pct, 2),
            "keyword_refusal_accuracy_pct": round(base_refused.accuracy_pct, 2),
            "keyword_wrong_action_count": _wrong_actions(keyword_intent, cases),
            "keyword_parse_p50_us": round(base_p50, 2),
            "keyword_parse_p99_us": round(_pct(base_t, 0.99), 2),
            "accuracy_gain_pct": round(result.accuracy_pct - base.accuracy_pct, 2),
            "parse_cost_x": round(p50 / base_p50, 1) if base_p50 > 0 else 0.0,
        },
        "config": {
            "test_set": str(TEST_SET.relative_to(TEST_SET.parents[3])),
            "repeats": repeats, "quick": quick, "seed": seed,
            "baseline": "first keyword decides the kind, first exact object name the object",
            "loadavg_1min": round(load0, 2),
            "failures": [c.text for c, _ in result.failures],
        },
    }
