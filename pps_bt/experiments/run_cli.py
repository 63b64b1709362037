"""``pps-bt run DIALOGUE [--seed N] [--video] [--out DIR] [--oracle]``: one dialogue in sim.

The dialogue is a YAML file or the name of a shipped one (``give_octopus``,
``put_duck_in_basket``, ``stop_mid_task``, ``unknown_object``, ``teach_label``). The run
(:class:`~pps_bt.experiments.handover.HandoverRun`) writes ``DIR/<dialogue>/``: report.json,
report.md, timeline.png (Figs. 4.4-4.6), the trees as SVG, and with ``--video``
overview.mp4; the one-screen summary is printed last. Exit status 0 when the dialogue's
verdict passes, 1 when it fails.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register", "run_dialogue"]


def run_dialogue(dialogue: str | Path, out: Path, seed: int = 0, video: bool = False,
                 perception: str = "rgbd", time_limit_s: float = 90.0,
                 vision_period_s: float = 1.0 / 15.0, fps: float = 10.0) -> Any:
    """Run one dialogue and write its outputs into ``out / <dialogue name>``.

    Returns:
        The :class:`~pps_bt.experiments.handover.HandoverReport` (with its files).
    """
    import pps_bt.sim  # noqa: F401 - first: it picks the headless renderer before MuJoCo loads
    from pps_bt.experiments.handover import HandoverRun, RunSettings, find_script
    from pps_bt.experiments.handover_outputs import write_outputs

    script = find_script(dialogue)
    where = out / script.name
    settings = RunSettings(seed=seed, perception=perception, time_limit_s=time_limit_s,
                           vision_period_s=vision_period_s, video_fps=fps if video else 0.0)
    if where.exists():
        for old in where.iterdir():
            if old.is_file():
                old.unlink()
    run = HandoverRun(script, settings, video_path=where / "overview.mp4")
    try:
        report = run.run()
        return write_outputs(run, report, where)
    finally:
        run.close()


def _run(args: argparse.Namespace) -> int:
    from pps_bt.experiments.handover_outputs import summary

    perception = "oracle" if args.oracle else args.perception
    report = run_dialogue(args.dialogue, Path(args.out), seed=args.seed, video=args.video,
                          perception=perception, time_limit_s=args.time_limit)
    print(f"wrote {Path(args.out) / report.dialogue}: {', '.join(report.files)}")
    print(summary(report))
    return 0 if report.verdict_passed else 1


def register(sub: Any) -> None:
    """Add the ``run`` subcommand."""
    p = sub.add_parser("run", help="run a dialogue (YAML or a shipped name) in sim: report, "
                       "plots, tree, video")
    p.add_argument("dialogue", help="a dialogue file, or a shipped name (give_octopus, "
                   "put_duck_in_basket, stop_mid_task, unknown_object, teach_label)")
    p.add_argument("--seed", type=int, default=0, help="world, partner and noise seed")
    p.add_argument("--out", default="runs", help="output directory (a folder per dialogue)")
    p.add_argument("--video", action=argparse.BooleanOptionalAction, default=False,
                   help="record the overview camera (overview.mp4)")
    p.add_argument("--oracle", action="store_true",
                   help="ground truth into the OPC instead of perception (no rendering)")
    p.add_argument("--perception", default="rgbd", choices=("renderer", "rgbd", "stereo"),
                   help="the depth source of the perception node")
    p.add_argument("--time-limit", type=float, default=90.0, help="simulated seconds")
    p.set_defaults(func=_run)
