"""What a dialogue run leaves in ``runs/<dialogue>/``: report, summary, plots, tree pictures.

* ``report.json``: the :class:`~pps_bt.experiments.handover.HandoverReport` as JSON;
* ``report.md``: the one-screen summary, the transcript, each task's sub-tasks and its
  tree (ASCII, final statuses), the figures;
* ``timeline.png``: Figs. 4.4-4.6 of the thesis over the run: the distances of the
  robot's hands and forearms to the partner's hands and head with the PPS activation
  shaded under them, the tactile contacts, the end-effector error;
* ``tree_<k>_<give|receive>.svg``: each tree with its final statuses
  (:func:`~pps_bt.behaviors.write_svg`);
* ``overview.mp4``: the overview camera (written by the run itself when asked).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from pps_bt.experiments.handover import HandoverReport, HandoverRun, Timeline

__all__ = ["plot_timeline", "summary", "write_outputs"]


def _ms(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x * 1e3:.2f} ms"


def _s(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.1f} s"


def summary(report: HandoverReport) -> str:
    """The one-screen summary of a run (plain text, a dozen lines)."""
    r = report
    lines = [f"{r.dialogue} (seed {r.seed}, perception {r.perception}, partner "
             f"{r.partner_height_m:.2f} m, interference: {r.interference}): "
             f"{'PASS' if r.verdict_passed else 'FAIL'}",
             f"  {r.sim_s:.1f} s simulated in {r.wall_s:.1f} s wall"]
    for task in r.tasks:
        row = ", ".join(f"{s.name} {s.outcome.lower()} ({_s(s.duration_s)})"
                        for s in task.subtasks)
        lines.append(f"  {task.tree} {task.object}: {task.outcome} - {row}")
    if not r.tasks:
        lines.append("  no task started")
    lines.append("  ended: " + ", ".join(f"{k} in {v}" for k, v in r.places.items()))
    lines.append(f"  closest approach to the head {r.closest_head_m * 100:.1f} cm "
                 f"(at {r.closest_head_at_s:.1f} s); head contacts {r.head_contacts}, "
                 f"periods touching the partner {r.partner_contacts}, forearm pressure "
                 f"max {r.max_forearm_pressure:.2f}")
    lines.append(f"  tree tick p50 {_ms(r.tick_p50_s)}, p99 {_ms(r.tick_p99_s)}")
    if r.stop:
        lines.append(f"  stop said {r.stop.get('said_s', math.nan):.2f} s, arm held "
                     f"{r.stop.get('stopped_s', math.nan):.2f} s, hand drift over 0.5 s "
                     f"{r.stop.get('hand_drift_0_5s_m', math.nan) * 100:.1f} cm")
    lines.append("  " + r.verdict_summary.replace("\n", "\n  "))
    return "\n".join(lines)


def plot_timeline(timeline: Timeline, path: Path, title: str,
                  marks: list[tuple[float, str]] | None = None) -> None:
    """Figs. 4.4-4.6: distances with PPS activation shading, touch, end-effector error.

    Args:
        timeline: the run's per-period record.
        path: the PNG to write.
        title: the figure's title.
        marks: ``(time_s, label)`` vertical lines (the sub-tasks' ends).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(timeline.t)
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    colours = {"head": "tab:red", "right_hand": "tab:blue", "left_hand": "tab:green"}
    for ax, part in zip(axes[:2], ("hand", "forearm"), strict=True):
        for side, style in (("right", "-"), ("left", ":")):
            robot = f"{side}_{part}"
            for human, c in colours.items():
                d = np.asarray(timeline.dist_m[f"{robot}/{human}"])
                ax.plot(t, d, style, color=c, lw=1.2,
                        label=f"robot {side} {part} - partner {human.replace('_', ' ')}")
            act = np.asarray(timeline.activation[robot])
            ax.fill_between(t, 0, act * 0.5, step="mid", color="grey" if side == "right"
                            else "orange", alpha=0.25, label=f"PPS {side} {part} (x0.5)")
        ax.set_ylabel("distance [m]")
        ax.set_ylim(0, 1.0)
        ax.legend(fontsize=6, ncol=3, loc="upper right")
        ax.set_title(f"robot {part} to the partner (surface to surface); PPS activation "
                     "shaded", fontsize=9)
    for robot, c in (("right_hand", "tab:blue"), ("right_forearm", "tab:purple"),
                     ("left_hand", "tab:green"), ("left_forearm", "tab:olive")):
        axes[2].plot(t, timeline.touch[robot], color=c, lw=1, label=robot.replace("_", " "))
    contacts = np.asarray(timeline.contacts) > 0
    if contacts.any():
        axes[2].fill_between(t, 0, 1, where=contacts, color="red", alpha=0.15, step="mid",
                             label="robot touches the partner")
    axes[2].set_ylabel("skin pressure [0-1]")
    axes[2].legend(fontsize=7, ncol=3, loc="upper right")
    axes[2].set_title("tactile contacts", fontsize=9)
    for side, c in (("right", "tab:blue"), ("left", "tab:green")):
        axes[3].plot(t, np.asarray(timeline.ee_error_m[side]) * 100, color=c, lw=1,
                     label=f"{side} hand to its reference")
        axes[3].plot(t, np.asarray(timeline.goal_error_m[side]) * 100, ":", color=c, lw=1,
                     label=f"{side} hand to its target")
    axes[3].set_ylabel("end-effector error [cm]")
    axes[3].set_yscale("symlog", linthresh=1.0)
    axes[3].legend(fontsize=7, ncol=2, loc="upper right")
    axes[3].set_xlabel("time [s]")
    for when, label in marks or []:
        for ax in axes:
            ax.axvline(when, color="k", lw=0.5, ls="--")
        axes[0].text(when, 0.95, label, rotation=90, fontsize=6, va="top", ha="right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _markdown(report: HandoverReport, files: list[str]) -> str:
    r = report
    out = [f"# {r.dialogue}: seed {r.seed}", "", "```text", summary(r), "```", "",
           "## What was said", "", "| t [s] | who | line |", "|---|---|---|"]
    out += [f"| {t:.2f} | {who} | {text} |" for t, who, text in r.transcript]
    out += ["", "## Intents", "", "| t [s] | line | intent | object | action |",
            "|---|---|---|---|---|"]
    out += [f"| {t:.2f} | {line} | {kind} | {obj} | {action} |"
            for t, line, kind, obj, action in r.intents]
    for k, task in enumerate(r.tasks):
        out += ["", f"## Task {k + 1}: {task.tree} the {task.object} ({task.outcome})", "",
                f"Asked by \"{task.line}\"; {task.start_s:.1f}-{task.end_s:.1f} s; "
                f"{task.message}", "", "| sub-task | outcome | start [s] | time [s] | note |",
                "|---|---|---|---|---|"]
        out += [f"| {s.name} | {s.outcome} | {s.start_s:.2f} | {s.duration_s:.2f} | "
                f"{s.message} |" for s in task.subtasks]
        out += ["", "```text", task.ascii.rstrip(), "```"]
        svg = f"tree_{k + 1}_{task.tree}.svg"
        if svg in files:
            out += ["", f"![tree]({svg})"]
    if r.partner_events:
        out += ["", "## The partner", "", "| t [s] | event | prop | detail |", "|---|---|---|---|"]
        out += [f"| {t:.2f} | {kind} | {prop} | {detail} |"
                for t, kind, prop, detail in r.partner_events]
    if "timeline.png" in files:
        out += ["", "## Figs. 4.4-4.6", "", "![timeline](timeline.png)"]
    if "overview.mp4" in files:
        out += ["", "Video: [overview.mp4](overview.mp4)"]
    return "\n".join(out) + "\n"


def write_outputs(run: HandoverRun, report: HandoverReport, out: Path) -> HandoverReport:
    """Write the run's files into ``out`` (created); returns the report with its files.

    ``overview.mp4`` is the run's own (written while it ran, when asked for).
    """
    from dataclasses import replace

    from pps_bt.behaviors import write_svg

    out.mkdir(parents=True, exist_ok=True)
    for k, (tree, root) in enumerate(run.trees):
        write_svg(root, out / f"tree_{k + 1}_{tree}.svg",
                  title=f"{report.dialogue}: {tree} ({report.tasks[k].outcome})")
    if run.recorder is not None and run.recorder.timeline.t:
        marks = [(s.end_s, f"{s.name} {s.outcome.lower()}") for task in report.tasks
                 for s in task.subtasks if math.isfinite(s.end_s)]
        plot_timeline(run.recorder.timeline, out / "timeline.png",
                      f"{report.dialogue}, seed {report.seed}: robot-partner distances "
                      "(Figs. 4.4-4.6)", marks)
    names = sorted(p.name for p in out.iterdir()
                   if p.name not in ("report.json", "report.md"))
    names += ["report.json", "report.md"]
    report = replace(report, files=tuple(names))
    (out / "report.md").write_text(_markdown(report, names))
    data: dict[str, Any] = report.to_json()
    (out / "report.json").write_text(json.dumps(data, indent=1))
    return report
