"""``pps-bt replay BAG [--tree NAME] [--check SCENARIO.yaml] [--level opc|sensor] [--out DIR]``.

Replays a recorded run without the simulator (:func:`pps_bt.bags.playback.replay`): the
recorded tree (or ``--tree``) runs again over the bag, open loop; the replayed run is
written as a new bag in ``--out`` with ``replay.json``, and a short report compares the
commands and the tree outcomes with the recorded ones. ``--check`` runs a scenario file
(:mod:`pps_bt.bags.scenario`) on the replayed bag when a ``--tree`` was given, on the
recorded bag otherwise; the exit status is 1 when a check fails, 2 when the bag cannot
be replayed.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _check(scenario_path: str, bag_path: Path) -> int:
    try:
        scenario = importlib.import_module("pps_bt.bags.scenario")
    except ModuleNotFoundError as exc:
        if exc.name == "pps_bt.bags.scenario":
            print("--check needs pps_bt.bags.scenario (the scenario checker), which is not "
                  "installed in this pps-bt: no check was run", file=sys.stderr)
            return 2
        raise
    report = scenario.check_bag(scenario.load_scenario(Path(scenario_path)), bag_path)
    print(report.format())
    return 0 if report.passed else 1


def _replay(args: argparse.Namespace) -> int:
    from pps_bt.bags.errors import BagError
    from pps_bt.bags.playback import replay

    out = Path(args.out) if args.out else Path(args.bag).resolve().parent / "replay"
    try:
        result = replay(args.bag, tree=args.tree, level=args.level, out=out,
                        realtime=args.realtime, start_s=args.start, end_s=args.end)
    except BagError as exc:
        print(f"pps-bt replay: {exc}", file=sys.stderr)
        return 2
    print(result.report.format())
    print(f"replayed bag: {result.bag_path}")
    status = 0
    if args.check:
        status = _check(args.check, result.bag_path if args.tree else Path(args.bag))
    return status


def register(subparsers: Any) -> None:
    """Add the ``replay`` subcommand to the ``pps-bt`` parser."""
    p = subparsers.add_parser("replay", help="replay a recorded run without the simulator "
                              "(open loop) and compare it with the recording")
    p.add_argument("bag", help="bag folder (or its .mcap / .db3 file)")
    p.add_argument("--tree", default=None,
                   help="the tree to run (give, receive, give_tree, receive_tree); default: "
                   "the one each task recorded")
    p.add_argument("--level", choices=("opc", "sensor"), default="opc",
                   help="opc: recorded OPC events; sensor: people perceived again from the "
                   "recorded eye images (the bag must hold them)")
    p.add_argument("--check", default=None, metavar="SCENARIO.yaml",
                   help="check a scenario on the replayed bag (with --tree) or the recorded one")
    p.add_argument("--out", default=None,
                   help="folder for the replayed bag and replay.json (default: next to BAG)")
    p.add_argument("--realtime", action="store_true", help="pace the replay to the wall clock")
    p.add_argument("--start", type=float, default=None, help="window start [s, sim time]")
    p.add_argument("--end", type=float, default=None, help="window end [s, sim time]")
    p.set_defaults(func=_replay)
