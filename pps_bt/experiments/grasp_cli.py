"""``pps-bt grasp``: one pick (and place) of a Table 2 prop in the simulation, with pictures.

Writes into ``--out``: ``grasp.mp4`` (overview camera), ``grasp.png`` (the cloud the skill
was given, the fitted superquadric over it, the grasp candidates as palm positions with
their approach directions, the chosen pose's axes) and ``report.json`` (what the skills
said, what the ground truth says; see :func:`pps_bt.experiments.grasp_trial.pick_trial`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["register", "run_grasp"]


def _picture(path: Path, trial: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P = np.asarray(trial["cloud_points"])
    sq = trial.get("superquadric")
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*P.T, s=4, c="tab:blue", label=f"cloud ({len(P)} points)")
    if sq is not None:
        S = sq.sample_surface(600, seed=0)
        ax.scatter(*S.T, s=2, c="tab:orange", alpha=0.35, label="fitted superquadric")
    chosen = trial.get("candidate")
    if chosen is not None:
        T = chosen.T_root_hand
        for k, col in enumerate(("r", "g", "b")):
            ax.quiver(*T[:3, 3], *(0.05 * T[:3, k]), color=col)
        ax.scatter(*chosen.T_root_pregrasp[:3, 3], c="k", marker="x", s=40, label="pre-grasp")
        ax.scatter(*T[:3, 3], c="k", marker="o", s=40,
                   label=f"chosen: {chosen.side} hand, {chosen.approach}")
    for c in trial.get("candidates", ())[:30]:
        p = c.T_root_hand[:3, 3]
        d = c.T_root_hand[:3, 2] * (1 if c.side == "right" else -1)
        ax.quiver(*p, *(0.02 * d), color="grey", alpha=0.5, linewidth=0.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{trial['prop']} (seed {trial['seed']}, {trial['cloud']} cloud): "
                 f"{trial.get('verdict', 'none')}")
    c0 = P.mean(axis=0)
    for setter, i in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setter(c0[i] - 0.12, c0[i] + 0.12)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_grasp(prop: str, seed: int, out: Path, cloud: str = "true", video: bool = True,
              fps: int = 15, target: str = "table") -> dict[str, Any]:
    """Run one pick and place and write its video, picture and report into ``out``."""
    import imageio.v2 as imageio

    from pps_bt.experiments.grasp_trial import pick_trial
    from pps_bt.grasping import grasp_candidates
    from pps_bt.sim import World, WorldConfig
    from pps_bt.sim.arena import TABLE_TOP_Z
    from pps_bt.sim.props import prop_spec

    prop_spec(prop)  # an unknown prop raises, listing the known ones
    out.mkdir(parents=True, exist_ok=True)
    world = World(WorldConfig(seed=seed, props=(prop,), eyes=True))
    writer = imageio.get_writer(out / "grasp.mp4", fps=fps, macro_block_size=1) if video else None
    state = {"next": 0.0}

    def frame() -> None:
        if writer is not None and world.time + 1e-9 >= state["next"]:
            writer.append_data(world.render("overview", 640, 480))
            state["next"] += 1.0 / fps

    trial = pick_trial(world, prop, seed, cloud, place=True, each=frame, target=target)
    if writer is not None:
        writer.close()
    if trial.get("superquadric") is not None:
        trial["candidates"] = grasp_candidates(trial["superquadric"],
                                               table_z_m=TABLE_TOP_Z).candidates
    if "cloud_points" in trial:
        _picture(out / "grasp.png", trial)
    report = {k: v for k, v in trial.items()
              if k not in ("superquadric", "candidate", "candidates", "cloud_points")}
    sq = trial.get("superquadric")
    if sq is not None:
        report["superquadric"] = {"sizes_m": np.round(sq.sizes, 4).tolist(),
                                  "exponents": np.round(sq.exponents, 3).tolist(),
                                  "center_m": np.round(sq.center, 4).tolist()}
    c = trial.get("candidate")
    if c is not None:
        report["chosen"] = {"side": c.side, "approach": c.approach, "score": round(c.score, 4),
                            "T_root_hand": np.round(c.T_root_hand, 4).tolist()}
    report["files"] = sorted({p.name for p in out.iterdir()} | {"report.json"})
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    world.close()
    return report


def _run(args: argparse.Namespace) -> int:
    report = run_grasp(args.prop, args.seed, Path(args.out), args.cloud, not args.no_video,
                       target=args.target)
    print(json.dumps({k: report.get(k) for k in (
        "prop", "seed", "cloud", "grasp_status", "verdict", "held_truth", "place_status",
        "placed_truth", "files")}, indent=2))
    return 0


def register(sub: Any) -> None:
    """Add the ``grasp`` subcommand."""
    p = sub.add_parser("grasp", help="one pick and place of a Table 2 prop in sim: video, "
                                     "fitted superquadric and candidates (PNG), JSON report")
    p.add_argument("--prop", default="octopus",
                   help="octopus, duck, bottle, ladybug or box")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/grasp", help="output directory")
    p.add_argument("--cloud", choices=("true", "perceived"), default="true",
                   help="the prop's points: its true geometry or what perception tracks")
    p.add_argument("--target", choices=("table", "basket"), default="table",
                   help="where to place it: 8 cm across Table 2, or into the basket")
    p.add_argument("--no-video", action="store_true", help="skip the video")
    p.set_defaults(func=_run)
