"""``pps-bt sim``: describe and picture the simulated world."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _info(args: argparse.Namespace) -> int:
    from pps_bt.sim import World, WorldConfig

    world = World(WorldConfig(seed=args.seed, eyes=True))
    info = world.info()
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"joints ({len(info['joints'])}):")
    for j in info["joints"]:
        lo, hi = j["range_rad"]
        print(f"  {j['name']:<20} [{lo:+.3f}, {hi:+.3f}] rad{'  servoed' if j['servoed'] else ''}")
    print(f"actuators: {len(info['actuators'])}")
    print("cameras:")
    for c in info["cameras"]:
        print(
            f"  {c['name']:<16} {c['width']}x{c['height']} fovy {c['fovy_deg']:.1f} deg "
            f"f {c['K'][0][0]:.1f} px"
        )
    print("taxels:", ", ".join(f"{k} {len(v)}" for k, v in info["taxels"].items()))
    print("props:")
    for p in info["props"]:
        print(f"  {p['name']:<8} {p['colour']:<7} {p['mass_kg']:.2f} kg at {p['position_m']}")
    return 0


def _render(args: argparse.Namespace) -> int:
    import imageio.v3 as iio
    import numpy as np

    from pps_bt.sim import World, WorldConfig, motion

    world = World(WorldConfig(seed=args.seed, partner_holds="duck"))
    world.set_joint_references({"neck_pitch": -0.5})
    world.human.play(motion.offer((-0.55, 0.02, 0.18), start=0.0, speed=0.4))
    for _ in range(int(args.time / world.control_dt)):
        world.step()
    external = world.render(args.camera, 640, 480)
    eyes = [world.camera(name).image for name in world.camera_names]
    panel = np.concatenate([external, np.concatenate(eyes, axis=0)], axis=1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, panel)
    print(f"wrote {out} ({args.camera} camera, left and right eye on the right)")
    world.close()
    return 0


def register(sub: Any) -> None:
    """Add ``sim info`` and ``sim render``."""
    p = sub.add_parser("sim", help="the simulated world: describe it, picture it")
    s = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND", required=True)
    info = s.add_parser("info", help="joints, actuators, cameras, taxels and props")
    info.add_argument("--json", action="store_true", help="print JSON")
    info.add_argument("--seed", type=int, default=0)
    info.set_defaults(func=_info)
    render = s.add_parser("render", help="write a picture from an external camera and each eye")
    render.add_argument("--out", required=True, help="PNG file to write")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--camera", default="overview", choices=["overview", "top", "partner_view"])
    render.add_argument(
        "--time",
        type=float,
        default=2.0,
        help="simulated seconds to run before the picture (partner offers the duck)",
    )
    render.set_defaults(func=_render)
