"""``pps-bt plan``: build the workspace map and look at plans.

* ``pps-bt plan workspace --out DIR``: ESTIMATE-WORKSPACE (cached) and the picture of
  Fig. 5.4 (reachable hand positions coloured by manipulability).
* ``pps-bt plan demo --seed N --out DIR``: one tabletop scene, one plan of Algorithm 3,
  a picture of the boxes and the hand, midpoint and elbow paths, and the plan as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``plan`` subcommand to the ``pps-bt`` parser."""
    parser = subparsers.add_parser(
        "plan", help="multiple-Cartesian-point planner: workspace map, demo plan"
    )
    sub = parser.add_subparsers(dest="plan_command", metavar="ACTION", required=True)
    ws = sub.add_parser("workspace", help="estimate (or load) the reachable space; write Fig. 5.4")
    ws.add_argument("--out", type=Path, default=Path("runs/planning"), help="output directory")
    ws.add_argument("--side", choices=("right", "left"), default="right")
    ws.add_argument("--no-torso", action="store_true", help="arm joints only (7 DoF)")
    ws.add_argument("--samples", type=int, default=200_000)
    ws.set_defaults(func=_workspace)
    demo = sub.add_parser("demo", help="plan in one seeded tabletop scene and plot it")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--out", type=Path, default=Path("runs/planning"), help="output directory")
    demo.set_defaults(func=_demo)


def _workspace(args: argparse.Namespace) -> int:
    from pps_bt.experiments.plan_plots import plot_workspace
    from pps_bt.planning.workspace import estimate_workspace

    ws = estimate_workspace(side=args.side, with_torso=not args.no_torso, samples=args.samples)
    args.out.mkdir(parents=True, exist_ok=True)
    path = plot_workspace(ws, args.out / f"workspace_{ws.side}.png")
    lo, hi = ws.bounds_m
    print(
        f"workspace {ws.side} arm{' + torso' if ws.with_torso else ''}: {int(ws.hand.sum())} hand "
        f"voxels, {int(ws.mp.sum())} midpoint voxels of {ws.resolution_m} m, bounds "
        f"{lo.round(2).tolist()} .. {hi.round(2).tolist()} m; picture {path}"
    )
    return 0


def _demo(args: argparse.Namespace) -> int:
    from pps_bt.experiments.plan_plots import plot_plan
    from pps_bt.planning.multipoint_planner import MultiPointPlanner
    from pps_bt.planning.ompl_rrtstar import seed_ompl
    from pps_bt.planning.scene import tabletop_scene
    from pps_bt.planning.supervisor import trajectory_from_plan

    seed_ompl(args.seed)
    scene = tabletop_scene(args.seed)
    plan = MultiPointPlanner(seed=args.seed).plan(scene)
    args.out.mkdir(parents=True, exist_ok=True)
    picture = plot_plan(scene, plan, args.out / f"plan_seed{args.seed}.png")
    record: dict[str, Any] = {
        "seed": args.seed,
        "status": plan.status.value,
        "message": plan.message,
        "plan_time_s": plan.plan_time_s,
        "replans": plan.replans,
        "via_points_m": {k: v.tolist() for k, v in plan.via_points.items()},
    }
    if plan.success:
        traj = trajectory_from_plan(plan)
        record["cost_hand_m"] = plan.cost_hand_m
        record["cost_elbow_m"] = plan.cost_elbow_m
        record["times_s"] = traj.times_s.tolist()
    (args.out / f"plan_seed{args.seed}.json").write_text(json.dumps(record, indent=1))
    print(
        f"seed {args.seed}: {plan.status.value} in {plan.plan_time_s * 1000:.1f} ms, "
        f"{len(plan.hand_m)} via points, hand cost {plan.cost_hand_m:.3f} m, elbow cost "
        f"{plan.cost_elbow_m:.3f} m; picture {picture}"
        + (f" ({plan.message})" if plan.message else "")
    )
    return 0 if plan.success else 1
