"""``pps-bt bag info BAG``, ``pps-bt bag opc BAG --at T``, ``pps-bt bag tree BAG --at T``.

``info`` lists the topics (type, message count) and the time span; ``opc`` prints the OPC
rebuilt from the recorded events at sim time T [s] as a JSON snapshot (the form of
``pps-bt opc at``); ``tree`` prints the tree's last recorded tick at or before T. A bag
salvaged from a killed run is read up to its last flush, and ``info`` says so.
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
