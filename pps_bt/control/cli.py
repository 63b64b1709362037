"""``pps-bt experiment NAME --out DIR --seed N [--runs N]``: the controller's experiments."""

from __future__ import annotations

import argparse
import json

__all__ = ["register"]


def _experiment(args: argparse.Namespace) -> int:
    import math

    from pps_bt.control.experiments import run_experiment

    vc = None if args.avoidance_speed is None else math.radians(args.avoidance_speed)
    summary = run_experiment(args.name, args.out, seed=args.seed, runs=args.runs,
                             with_torso=args.torso, avoidance=not args.no_avoidance,
                             avoidance_speed=vc)
    print(json.dumps({"experiment": summary["experiment"], "runs": summary["runs"],
                      "out": str(args.out), **summary["aggregate"]}))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``experiment`` subcommand."""
    from pps_bt.control.experiments import SCENARIOS

    p = subparsers.add_parser(
        "experiment", help="run a reactive-controller experiment in sim (plots + JSON summary)")
    p.add_argument("name", choices=sorted(SCENARIOS))
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=int, default=1, help="seeded runs (seed, seed+1, ...)")
    p.add_argument("--torso", action="store_true", help="control 10 DoF (arm + torso)")
    p.add_argument("--no-avoidance", action="store_true",
                   help="baseline: the controller ignores PPS and touch (points only logged)")
    p.add_argument("--avoidance-speed", type=float, default=None, metavar="DEG_S",
                   help="V_C of Eq. 3.4 [deg/s] (default: the published 50)")
    p.set_defaults(func=_experiment)
