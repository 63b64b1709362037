"""The ``pps-bt`` command.

Subcommands live next to the code they drive: each module in :data:`SUBCOMMANDS` has a
``register(subparsers)`` function that adds its parser and sets ``func`` (a callable
``(args) -> int``). Those modules import their heavy dependencies inside the handlers, so
``pps-bt --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from pps_bt.errors import PPSBTError

__all__ = ["main", "SUBCOMMANDS"]

SUBCOMMANDS: dict[str, tuple[str, ...]] = {
    # module -> the subcommands it registers
    "pps_bt.doctor": ("doctor",),
    "pps_bt.demo": ("demo",),
    "pps_bt.sim.cli": ("sim",),
    "pps_bt.knowledge.cli": ("opc",),
    "pps_bt.experiments.pps_cli": ("pps",),
    "pps_bt.experiments.experiment_cli": ("experiment",),
    "pps_bt.experiments.plan_cli": ("plan",),
    "pps_bt.experiments.grasp_cli": ("grasp",),
    "pps_bt.experiments.run_cli": ("run",),
    "pps_bt.experiments.perception_cli": ("perception",),
    "pps_bt.experiments.knowledge_fuzz": ("fuzz",),
    "pps_bt.dialogue.cli": ("intent", "dialogue"),
    "pps_bt.bags.cli": ("bag",),
    "pps_bt.bags.replay_cli": ("replay",),
    "pps_bt.campaigns.cli": ("campaign",),
    "pps_bt.experiments.learned_cli": ("train", "dataset"),
}


def _bench(args: argparse.Namespace) -> int:
    from pps_bt.experiments.bench import dumps, run_bench

    print(dumps(run_bench(args.name, quick=args.quick, seed=args.seed, trials=args.trials)))
    return 0


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every available subcommand.

    Args:
        command: build only what this subcommand needs (its own module is imported, the
            others are not: each drags in its package, up to seconds of imports); None,
            or a name no module registers: every subcommand (``pps-bt --help``).
    """
    wanted = None
    if command == "bench" or any(command in c for c in SUBCOMMANDS.values()):
        wanted = command
    parser = argparse.ArgumentParser(
        prog="pps-bt",
        description="Safe human-robot handovers on a simulated iCub "
        "(behaviour trees, PPS, mink, OMPL).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench = sub.add_parser("bench", help="run a benchmark; prints one JSON object last")
    from pps_bt.experiments.bench import BENCHES

    bench.add_argument("name", choices=sorted(BENCHES))
    bench.add_argument("--quick", action="store_true", help="a run under a minute")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument(
        "--trials", type=int, default=None, help="trials for benchmarks that take them"
    )
    bench.set_defaults(func=_bench)
    for name, commands in SUBCOMMANDS.items():
        if wanted is not None and wanted not in commands:
            continue
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and name.startswith(exc.name):
                continue  # that package is not built yet
            _register_broken(sub, commands, exc)
            continue
        except Exception as exc:  # noqa: BLE001 - one broken package must not take all down
            _register_broken(sub, commands, exc)
            continue
        module.register(sub)
    return parser


def _register_broken(
    sub: argparse._SubParsersAction,  # type: ignore[type-arg]
    commands: tuple[str, ...],
    exc: BaseException,
) -> None:
    """Keep a subcommand whose module fails to import visible, failing with the reason."""
    message = f"{type(exc).__name__}: {exc}"

    def fail(args: argparse.Namespace) -> int:
        print(
            f"pps-bt: {args.command} is unavailable, its module failed to import: {message}",
            file=sys.stderr,
        )
        return 1

    for command in commands:
        p = sub.add_parser(command, help=f"UNAVAILABLE ({message[:60]})")
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(func=fail)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pps-bt`` console script."""
    words = list(sys.argv[1:] if argv is None else argv)
    first = next((w for w in words if not w.startswith("-")), None)
    parser = build_parser(first)
    args = parser.parse_args(words)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except PPSBTError as exc:
        print(f"pps-bt: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
