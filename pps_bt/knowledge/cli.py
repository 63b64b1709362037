"""``pps-bt opc``: inspect an OPC database file from the shell.

``pps-bt opc dump DB`` prints the stored state as a snapshot (JSON), ``pps-bt opc ask DB
"kind == object and valence < 0"`` the matching entities (a JSON list), ``pps-bt opc at DB
--time 12.4`` the state at a past instant (databases written with ``history=True``) and
``pps-bt opc history DB`` the recorded changes as JSON lines. The database is opened
read-only and never modified: lifetimes are not applied (the writer's clock is not known
here), and a database still held by a running writer reports that it is locked.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register"]


def _open(path: str) -> Any:
    from pps_bt.knowledge.store import OPC

    return OPC(path, read_only=True)


def _print(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=1, sort_keys=True) + "\n")


def _dump(args: argparse.Namespace) -> int:
    with _open(args.db) as opc:
        _print(opc.snapshot())
    return 0


def _ask(args: argparse.Namespace) -> int:
    with _open(args.db) as opc:
        _print([entity.to_json() for entity in opc.ask(args.query)])
    return 0


def _at(args: argparse.Namespace) -> int:
    with _open(args.db) as opc:
        _print(opc.at(args.time))
    return 0


def _history(args: argparse.Namespace) -> int:
    from pps_bt.knowledge.history import dumps_records

    with _open(args.db) as opc:
        sys.stdout.write(dumps_records(opc.history()))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``opc`` subcommand and its actions to the ``pps-bt`` parser."""
    opc = subparsers.add_parser("opc", help="inspect an OPC (knowledge store) database")
    actions = opc.add_subparsers(dest="opc_command", metavar="ACTION", required=True)
    dump = actions.add_parser("dump", help="print every stored entity as a JSON snapshot")
    dump.add_argument("db", help="OPC database file")
    dump.set_defaults(func=_dump)
    ask = actions.add_parser("ask", help="print the entities a query selects (JSON list)")
    ask.add_argument("db", help="OPC database file")
    ask.add_argument("query", help='e.g. "kind == object and valence < 0"')
    ask.set_defaults(func=_ask)
    at = actions.add_parser("at", help="print the state at a past instant (history databases)")
    at.add_argument("db", help="OPC database file written with history=True")
    at.add_argument("--time", type=float, required=True, help="store clock time [s]")
    at.set_defaults(func=_at)
    history = actions.add_parser("history", help="print every recorded change as JSON lines")
    history.add_argument("db", help="OPC database file written with history=True")
    history.set_defaults(func=_history)
