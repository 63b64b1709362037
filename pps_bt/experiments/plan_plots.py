"""Pictures of the planner: the workspace map (Fig. 5.4) and a plan in its scene (Fig. 5.8)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pps_bt.planning.multipoint_planner import MultiPointPlan
from pps_bt.planning.scene import Box, Scene
from pps_bt.planning.workspace import Workspace

__all__ = ["plot_plan", "plot_workspace"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_workspace(ws: Workspace, path: Path, max_points: int = 6000) -> Path:
    """Reachable hand voxels coloured by manipulability, 3D view and top view (cf. Fig. 5.4)."""
    plt = _pyplot()
    idx = np.argwhere(ws.hand & (ws.manipulability > 0))  # sampled voxels, not closing fill
    centres = ws.origin_m + (idx + 0.5) * ws.resolution_m
    manip = ws.manipulability[tuple(idx.T)]
    if len(centres) > max_points:
        pick = np.random.default_rng(0).choice(len(centres), max_points, replace=False)
        centres, manip = centres[pick], manip[pick]
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    sc = ax.scatter(centres[:, 0], centres[:, 1], centres[:, 2], c=manip, s=2, cmap="jet")
    ax.scatter([0], [0], [0], c="k", s=40, marker="x")
    ax.set_xlabel("x [m] (backwards)")
    ax.set_ylabel("y [m] (right)")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{ws.side} hand reachable space, root frame")
    ax2 = fig.add_subplot(1, 2, 2)
    order = np.argsort(centres[:, 2])
    ax2.scatter(centres[order, 1], centres[order, 0], c=manip[order], s=3, cmap="jet")
    ax2.set_xlabel("y [m]")
    ax2.set_ylabel("x [m]")
    ax2.invert_yaxis()
    ax2.set_aspect("equal")
    ax2.set_title("top view")
    fig.colorbar(sc, ax=ax2, label="manipulability sqrt(det(J J^T))", shrink=0.8)
    fig.subplots_adjust(left=0.02, right=0.95, wspace=0.25)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_box(ax: object, box: Box, colour: str, alpha: float) -> None:
    lo, hi = box.lower_m, box.upper_m
    xs = [lo[0], hi[0]]
    ys = [lo[1], hi[1]]
    zs = [lo[2], hi[2]]
    for x in xs:
        for y in ys:
            ax.plot([x, x], [y, y], zs, color=colour, alpha=alpha)  # type: ignore[attr-defined]
    for x in xs:
        for z in zs:
            ax.plot([x, x], ys, [z, z], color=colour, alpha=alpha)  # type: ignore[attr-defined]
    for y in ys:
        for z in zs:
            ax.plot(xs, [y, y], [z, z], color=colour, alpha=alpha)  # type: ignore[attr-defined]


def plot_plan(scene: Scene, plan: MultiPointPlan, path: Path) -> Path:
    """Boxes (red), goal (green) and the hand (blue), midpoint (yellow), elbow (violet) paths."""
    plt = _pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    for box in scene.obstacles:
        _draw_box(
            ax, box, "grey" if box.name == "table" else "red", 0.4 if box.name == "table" else 0.8
        )
    _draw_box(ax, scene.goal, "green", 0.9)
    for name, colour in (("hand", "blue"), ("mp", "gold"), ("elbow", "darkviolet")):
        p = plan.via_points[name]
        if len(p):
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", color=colour, ms=3, label=name)
    if len(plan.hand_m):
        for h, e in zip(plan.hand_m, plan.elbow_m, strict=True):
            ax.plot([h[0], e[0]], [h[1], e[1]], [h[2], e[2]], color="k", lw=0.6, alpha=0.5)
    ax.set_xlim(-0.6, 0.0)
    ax.set_ylim(-0.2, 0.45)
    ax.set_zlim(-0.15, 0.4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(
        f"{plan.status.value}, {plan.plan_time_s * 1000:.0f} ms, hand {plan.cost_hand_m:.2f} m, "
        f"elbow {plan.cost_elbow_m:.2f} m"
    )
    ax.legend(loc="upper left")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
