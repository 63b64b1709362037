"""``pps-bt fuzz knowledge --minutes N [--seed S]``: the OPC's fuzzers with a large budget.

Runs the three hypothesis fuzzers of :mod:`pps_bt.experiments.knowledge_fuzzers` (the store
machine with a reopen after every accepted write, the query fuzzer, the damaged-file
fuzzer) in rounds until the time is up, each round with its own seed drawn from ``--seed``
(so a run is repeatable), about 60 % of the time on the store machine. Prints one JSON
line per round and one JSON object last: how many cases each fuzzer tried and the
failures found (a failure also prints hypothesis' minimal example; the exit status is 1).
The test suite runs the same fuzzers with a small budget (``tests/test_knowledge_fuzz.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
import traceback
import warnings
from typing import Any

__all__ = ["register", "run"]

_ROUND = {"store": 10, "queries": 1000, "files": 60}
"""Examples per fuzzer and round (a round takes some 15 s on a 2-core machine)."""

_STEPS = 25
"""Steps of one store-machine program."""


def run(minutes: float, seed: int = 0, echo: bool = True) -> dict[str, Any]:
    """Fuzz for ``minutes``; returns the summary (see the module docstring)."""
    from hypothesis import HealthCheck, Verbosity, given, settings
    from hypothesis import seed as hypothesis_seed
    from hypothesis.stateful import run_state_machine_as_test

    from pps_bt.experiments import knowledge_fuzzers as fuzzers

    # a damaged file's bytes are a long repr in a failure report; hypothesis warns of it
    warnings.filterwarnings("ignore", message="Generating overly large repr")

    base = settings(
        database=None,
        deadline=None,
        derandomize=False,
        suppress_health_check=list(HealthCheck),
        verbosity=Verbosity.normal,
    )

    def store(round_seed: int) -> None:
        machine = type("StoreMachineRound", (fuzzers.StoreMachine,), {})
        hypothesis_seed(round_seed)(machine)
        run_state_machine_as_test(
            machine,
            settings=settings(base, max_examples=_ROUND["store"], stateful_step_count=_STEPS),
        )

    def queries(round_seed: int) -> None:
        @hypothesis_seed(round_seed)
        @settings(base, max_examples=_ROUND["queries"])
        @given(fuzzers.query_texts())
        def fuzz(text: str) -> None:
            fuzzers.check_query(fuzzers.query_store(), text)

        fuzz()

    def files(round_seed: int) -> None:
        @hypothesis_seed(round_seed)
        @settings(base, max_examples=_ROUND["files"])
        @given(fuzzers.file_edits())
        def fuzz(case: tuple[str, dict[str, bytes]]) -> None:
            fuzzers.check_file(case[1])

        fuzz()

    plan = [("store", store), ("store", store), ("store", store), ("queries", queries),
            ("files", files)]  # fmt: skip
    start = time.monotonic()
    deadline = start + 60.0 * minutes
    failures: list[dict[str, Any]] = []
    rounds = 0
    while time.monotonic() < deadline and not failures:
        for slot, (name, fuzz) in enumerate(plan):
            if time.monotonic() >= deadline:
                break
            round_seed = (seed * 1_000_003 + rounds) * 8 + slot
            try:
                fuzz(round_seed)
            except Exception as exc:  # noqa: BLE001 - a finding, reported with its seed
                frames = traceback.extract_tb(exc.__traceback__)[-4:]
                failures.append(
                    {
                        "fuzzer": name,
                        "seed": round_seed,
                        "error": f"{type(exc).__name__}: {exc}"[:2000],
                        "where": [f"{f.filename}:{f.lineno} {f.name}" for f in frames],
                        "example": "\n".join(getattr(exc, "__notes__", []))[:4000],
                    }
                )
                break
        rounds += 1
        if echo:
            print(json.dumps({"round": rounds, "elapsed_s": round(time.monotonic() - start, 1),
                              "cases": dict(fuzzers.COUNTS)}), flush=True)  # fmt: skip
    counts = dict(fuzzers.COUNTS)
    return {
        "fuzz": "knowledge",
        "cases": counts,
        "cases_total": counts["store_steps"] + counts["queries"] + counts["files"],
        "failures": failures,
        "elapsed_s": time.monotonic() - start,
        "config": {
            "minutes": minutes,
            "seed": seed,
            "rounds": rounds,
            "examples_per_round": _ROUND,
            "store_steps_per_program": _STEPS,
            "load_average_1min_end": os.getloadavg()[0],
            "cpu_count": os.cpu_count(),
        },
    }


def _fuzz(args: argparse.Namespace) -> int:
    result = run(args.minutes, seed=args.seed)
    print(json.dumps(result, sort_keys=True))
    return 1 if result["failures"] else 0


def register(subparsers: Any) -> None:
    """Add the ``fuzz`` subcommand to the ``pps-bt`` parser."""
    fuzz = subparsers.add_parser(
        "fuzz", help="run a package's fuzzers with a large budget; prints one JSON object last"
    )
    fuzz.add_argument("target", choices=["knowledge"], help="what to fuzz")
    fuzz.add_argument("--minutes", type=float, default=1.0, help="time budget [min]")
    fuzz.add_argument("--seed", type=int, default=0, help="seed of the rounds' seeds")
    fuzz.set_defaults(func=_fuzz)


if __name__ == "__main__":  # python -m pps_bt.experiments.knowledge_fuzz knowledge --minutes 1
    import sys

    parser = argparse.ArgumentParser(prog="pps-bt")
    register(parser.add_subparsers(dest="command"))
    parsed = parser.parse_args(["fuzz", *sys.argv[1:]])
    sys.exit(parsed.func(parsed))
