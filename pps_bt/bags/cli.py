"""``pps-bt bag info BAG``, ``pps-bt bag opc BAG --at T``, ``pps-bt bag tree BAG --at T``,
``pps-bt bag export BAG --topic T --csv [--out FILE]``.

``info`` lists the topics (type, message count) and the time span; ``opc`` prints the OPC
rebuilt from the recorded events at sim time T [s] as a JSON snapshot (the form of
``pps-bt opc at``); ``tree`` prints the tree's last recorded tick at or before T. A bag
salvaged from a killed run is read up to its last flush, and ``info`` says so.
``export`` writes one topic as CSV, one row per message with its fields flattened
(:mod:`pps_bt.bags.export`).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register"]


def _info(args: argparse.Namespace) -> int:
    from pps_bt.bags.reader import BagReader

    bag = BagReader(args.bag)
    state = "complete" if bag.complete else "salvaged (no metadata.yaml: the writer was " \
        "killed; read up to its last flush)"
    print(f"bag:      {bag.path}")
    print(f"storage:  {bag.storage}, {state}")
    print(f"messages: {bag.message_count}")
    if bag.message_count:
        print(f"time:     {bag.start_s:.3f} s .. {bag.end_s:.3f} s (sim time)")
    width = max((len(t) for t in bag.topics), default=0)
    for topic in sorted(bag.topics):
        print(f"  {topic:<{width}}  {bag.counts[topic]:>7}  {bag.topics[topic]}")
    return 0


def _opc(args: argparse.Namespace) -> int:
    from pps_bt.bags.reader import BagReader
    from pps_bt.bags.time_travel import opc_at

    json.dump(opc_at(BagReader(args.bag), args.at), sys.stdout, indent=1, sort_keys=True)
    sys.stdout.write("\n")
    return 0


def _tree(args: argparse.Namespace) -> int:
    from pps_bt.bags.reader import BagReader
    from pps_bt.bags.time_travel import tree_at

    state = tree_at(BagReader(args.bag), args.at)
    if state is None:
        print(f"no tree tick recorded at or before t = {args.at} s", file=sys.stderr)
        return 1
    print(state.render())
    return 0


def _export(args: argparse.Namespace) -> int:
    from pps_bt.bags.errors import BagError
    from pps_bt.bags.export import write_csv
    from pps_bt.bags.reader import BagReader

    try:
        bag = BagReader(args.bag)
        if args.out:
            with open(args.out, "w", encoding="utf-8", newline="") as f:
                write_csv(bag, args.topic, f, start_s=args.start, end_s=args.end)
        else:
            write_csv(bag, args.topic, sys.stdout, start_s=args.start, end_s=args.end)
    except BagError as exc:
        print(f"pps-bt bag export: {exc}", file=sys.stderr)
        return 2
    return 0


def register(subparsers: Any) -> None:
    """Add the ``bag`` subcommand and its actions to the ``pps-bt`` parser."""
    bag = subparsers.add_parser("bag", help="inspect a recorded run (rosbag2 / MCAP bag)")
    actions = bag.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    info = actions.add_parser("info", help="topics, types, counts and time span")
    info.add_argument("bag", help="bag folder (or its .mcap / .db3 file)")
    info.set_defaults(func=_info)
    opc = actions.add_parser("opc", help="what the robot believed at a time (JSON snapshot)")
    opc.add_argument("bag", help="bag folder (or its .mcap / .db3 file)")
    opc.add_argument("--at", type=float, required=True, help="sim time [s]")
    opc.set_defaults(func=_opc)
    tree = actions.add_parser("tree", help="the tree's state at a time")
    tree.add_argument("bag", help="bag folder (or its .mcap / .db3 file)")
    tree.add_argument("--at", type=float, required=True, help="sim time [s]")
    tree.set_defaults(func=_tree)
    export = actions.add_parser("export", help="one topic as CSV (a row per message)")
    export.add_argument("bag", help="bag folder (or its .mcap / .db3 file)")
    export.add_argument("--topic", required=True, help="the topic (pps-bt bag info lists them)")
    export.add_argument("--csv", action="store_true", required=True,
                        help="CSV output (the one format for now)")
    export.add_argument("--out", default=None, help="file to write (default: stdout)")
    export.add_argument("--start", type=float, default=None, help="window start [s]")
    export.add_argument("--end", type=float, default=None, help="window end [s]")
    export.set_defaults(func=_export)
    from pps_bt.bags.samples import add_samples_parser  # pps-bt bag samples --out tests/bags
    add_samples_parser(actions)
