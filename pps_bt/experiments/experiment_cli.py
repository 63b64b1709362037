"""``pps-bt experiment NAME --out DIR --seed N [--runs N]``: the controller's experiments."""

from __future__ import annotations

import argparse
import json

__all__ = ["register"]


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split(",") if x.strip())


def _experiment(args: argparse.Namespace) -> int:
    import math

    from pps_bt.experiments.control import (
        run_experiment,
        run_head_speed_sweep,
        run_planner_tracking,
        run_rule_sweep,
    )

    if args.name == "head-speed-sweep":
        speeds = _floats(args.speeds)
        counts = tuple(int(n) for n in _floats(args.speed_runs)) if args.speed_runs else ()
        if counts and len(counts) != len(speeds):
            raise SystemExit(f"--speed-runs needs one count per speed ({len(speeds)}), "
                             f"got {args.speed_runs!r}")
        runs_at = dict(zip(speeds, counts, strict=True)) if counts else None
        sweep = run_head_speed_sweep(args.out, seed=args.seed, runs=args.runs, speeds_m_s=speeds,
                                     runs_at=runs_at, with_torso=args.torso)
        table = {f"{e['head_speed_m_s']}_m_s": {
            "runs": e["runs"],
            **{f"{mode}_min_mean_cm": [round(100 * e[mode]["head_clearance_min_m"], 1),
                                       round(100 * e[mode]["head_clearance_mean_m"], 1)]
               for mode in ("avoidance", "no_avoidance")},
            "avoidance_runs_below_15cm": e["avoidance"]["runs_below_15cm"]}
            for e in sweep["per_speed"]}
        print(json.dumps({"experiment": "head-speed-sweep", "out": str(args.out), **table}))
        return 0
    if args.name == "rule-sweep":
        sweep = run_rule_sweep(args.out, seed=args.seed, runs=args.runs, with_torso=args.torso)
        print(json.dumps({"experiment": "rule-sweep", "out": str(args.out), "runs": args.runs,
                          **{e["name"]: {"min_mean_cm": [
                              round(100 * e["head_clearance_min_m"], 1),
                              round(100 * e["head_clearance_mean_m"], 1)],
                              "runs_below_15cm": e["runs_below_15cm"]}
                             for e in sweep["variants"]}}))
        return 0
    if args.name == "pursuit":
        from pps_bt.experiments.pursuit import run_pursuit

        def show(r: dict[str, object]) -> None:
            print(json.dumps({k: r[k] for k in ("seed", "direction", "speed_m_s", "with_torso",
                                                "head_closest_m", "head_closest_body",
                                                "meets_goal", "reason")}), flush=True)

        result = run_pursuit(args.out, seed=args.seed, runs=args.runs, log=show,
                             workers=args.workers)
        s = result["summary"]
        print(json.dumps({"experiment": "pursuit", "out": str(args.out), **{
            k: s[k] for k in ("runs", "head_contact_runs", "head_contact_pct_ci95",
                              "head_closest_min_m", "runs_retreat_allowed",
                              "head_closest_min_allowed_m", "below_goal_where_allowed_pct",
                              "below_goal_where_allowed_pct_ci95",
                              "retreat_not_allowed_reasons",
                              "position_limit_excess_max_rad",
                              "commanded_bound_excess_max_rad_s")},
            "runs_below_goal_where_allowed": len(s["runs_below_goal_where_allowed"]),
            "runs_retreat_not_allowed": len(s["runs_retreat_not_allowed"])}))
        return 0
    if args.name == "planner-tracking":
        summary = run_planner_tracking(args.out, seed=args.seed, runs=args.runs,
                                       band_radius_m=args.band, track_cost=args.track_cost)
    else:
        vc = None if args.avoidance_speed is None else math.radians(args.avoidance_speed)
        overrides: dict[str, object] = {}
        if args.rule is not None:
            overrides["avoidance_rule"] = args.rule
        if args.retreat_speed is not None:
            overrides["retreat_speed"] = args.retreat_speed
        summary = run_experiment(args.name, args.out, seed=args.seed, runs=args.runs,
                                 with_torso=args.torso, avoidance=not args.no_avoidance,
                                 avoidance_speed=vc, controller=overrides,
                                 fingertips=not args.no_fingertips,
                                 perception=args.perception)
    print(json.dumps({"experiment": summary["experiment"], "runs": summary["runs"],
                      "out": str(args.out), **summary["aggregate"]}))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``experiment`` subcommand."""
    from pps_bt.experiments.control import EXPERIMENTS

    p = subparsers.add_parser(
        "experiment", help="run a reactive-controller experiment in sim (plots + JSON summary)")
    p.add_argument("name", choices=sorted(EXPERIMENTS))
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=int, default=1,
                   help="seeded runs (seed, seed+1, ...); pursuit streams them to "
                        "DIR/pursuit.jsonl and skips seeds already there")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="pursuit: worker processes running the runs (default 1: one at a "
                        "time; 0: in this process, for a debugger or profiler)")
    p.add_argument("--torso", action="store_true", help="control 10 DoF (arm + torso)")
    p.add_argument("--no-avoidance", action="store_true",
                   help="baseline: the controller ignores PPS and touch (points only logged)")
    p.add_argument("--avoidance-speed", type=float, default=None, metavar="DEG_S",
                   help="V_C of the published rule [deg/s] (default: the published 50)")
    p.add_argument("--rule", choices=("normalised", "published"), default=None,
                   help="avoidance rule (default: the controller's, normalised)")
    p.add_argument("--retreat-speed", type=float, default=None, metavar="M_S",
                   help="V_C of the normalised rule [m/s] (default: the controller's, 3)")
    p.add_argument("--no-fingertips", action="store_true",
                   help="PPS on palms and forearms only (the thesis' 58 taxels)")
    p.add_argument("--speeds", default="0.05,0.1,0.2", metavar="M_S,...",
                   help="head-speed-sweep: head approach speeds [m/s]")
    p.add_argument("--speed-runs", default="", metavar="N,...",
                   help="head-speed-sweep: runs per speed (default: --runs for each)")
    p.add_argument("--band", type=float, default=0.02, metavar="M",
                   help="planner-tracking: tolerance band of elbow and forearm midpoint [m]")
    p.add_argument("--track-cost", type=float, default=0.5, metavar="PER_M",
                   help="planner-tracking: weight pulling elbow and forearm midpoint to their "
                        "references beside the hand's 1 [1/m]; 0: the bands alone")
    p.add_argument("--perception", choices=("oracle", "rgbd", "stereo"), default=None,
                   help="static-target, modulated-target, circle: the PPS reads the partner "
                        "from an OPC a perception node fills from the eyes (oracle: ground "
                        "truth through the OPC) instead of the ground truth")
    p.set_defaults(func=_experiment)
