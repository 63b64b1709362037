"""Pictures of the peripersonal space: thesis Fig. 3.3 and Fig. 3.4, drawn from this code.

* :func:`plot_activation_curve` (Fig. 3.3): the histogram of the uniform receptive field
  (bars), its Parzen interpolation, the curves attenuated by 50 % (θ = -0.5) and expanded
  by 100 % (θ = +1), the 0.2 threshold and where each curve crosses it.
* :func:`plot_activation_volume` (Fig. 3.4): the activation a point stimulus would cause
  around the right forearm (max over its 24 taxels), in a cross-section and a lengthwise
  section through the forearm, nominal and attenuated by 50 %.

Matplotlib runs on the Agg backend (no display needed).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pps_bt.pps.errors import PPSValueError
from pps_bt.pps.link_poses import LinkKinematics
from pps_bt.pps.modulation import modulation_gain
from pps_bt.pps.peripersonal_space import PeripersonalSpace
from pps_bt.pps.receptive_field import ReceptiveField
from pps_bt.pps.skin_layout import SkinLayout
from pps_bt.pps.stimulus import Stimulus
from pps_bt.robot import taxels

__all__ = ["FOREARM_POSTURE", "plot_activation_curve", "plot_activation_volume", "write_figures"]

HAND_RADIUS_M = 0.035
# Right arm forward and bent, as in the thesis' front view of the forearms.
FOREARM_POSTURE: Mapping[str, float] = {
    "r_shoulder_pitch": -0.6, "r_shoulder_roll": 0.4, "r_elbow": 1.2,
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_activation_curve(path: str | Path, rf: ReceptiveField | None = None,
                          threshold: float = 0.2) -> Path:
    """Write Fig. 3.3 (activation vs distance, with modulation) to ``path`` (PNG)."""
    plt = _pyplot()
    rf = rf or ReceptiveField.uniform()
    d = np.linspace(*rf.distance_range_m, 1001)
    a = rf.parzen(d)
    total = rf.positive + rf.negative
    weights = np.divide(rf.positive, total, out=np.zeros_like(total), where=total > 0)
    if rf.has_ttc:
        weights = weights.mean(axis=1)
    fig, ax = plt.subplots(figsize=(8, 4.8), dpi=120)
    ax.bar(rf.bin_starts_m * 100, weights, width=rf.bin_width_m * 100, align="edge",
           color="pink", edgecolor="palevioletred", label="histogram pos / (pos + neg)")
    curves = [(0.0, False, "nominal (θ = 0)", "darkgreen", "-"),
              (-0.5, True, "attenuated 50 % (θ = -0.5)", "tab:blue", "--"),
              (1.0, False, "expanded 100 % (θ = +1)", "saddlebrown", "--")]
    for valence, contactable, label, colour, style in curves:
        gain = float(modulation_gain(valence, contactable))
        cross = rf.crossing_distance(threshold, gain)
        apex_to_hand = cross + rf.apex_offset_m + HAND_RADIUS_M
        ax.plot(d * 100, gain * a, style, color=colour, lw=2,
                label=f"{label}: 0.2 at {cross * 100:.1f} cm "
                      f"({apex_to_hand * 100:.1f} cm apex to hand centre)")
        ax.plot([cross * 100], [threshold], "o", color=colour)
    ax.axhline(threshold, color="black", lw=1)
    ax.set_xlim(rf.distance_range_m[0] * 100, rf.distance_range_m[1] * 100)
    ax.set_ylim(0, 2.05)
    ax.set_xlabel("stimulus distance from the skin along the normal [cm]")
    ax.set_ylabel("activation (before clipping to 1)")
    ax.set_title("Taxel receptive field: Parzen activation and valence modulation (Fig. 3.3)")
    ax.legend(fontsize=8, loc="upper right")
    top = ax.secondary_xaxis(
        "top", functions=(lambda x: x + (rf.apex_offset_m + HAND_RADIUS_M) * 100,
                          lambda x: x - (rf.apex_offset_m + HAND_RADIUS_M) * 100))
    top.set_xlabel("RF apex to the centre of a 3.5 cm hand [cm]")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out)
    plt.close(fig)
    return out


def _forearm_frame(p: np.ndarray, along: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid of taxel points and (3, 3) axes: ``along`` the forearm (elbow to wrist), the
    direction across it in which the taxels spread most, and the third."""
    centre = p.mean(axis=0)
    e0 = along / np.linalg.norm(along)
    across = (p - centre) - np.outer((p - centre) @ e0, e0)
    _, _, vt = np.linalg.svd(across)
    e1 = vt[0] - (vt[0] @ e0) * e0
    e1 /= np.linalg.norm(e1)
    return centre, np.column_stack([e0, e1, np.cross(e0, e1)])


def plot_activation_volume(path: str | Path, posture: Mapping[str, float] | None = None,
                           rf: ReceptiveField | None = None, half_size_m: float = 0.4,
                           cells: int = 161) -> Path:
    """Write Fig. 3.4 (activation around the right forearm) to ``path`` (PNG).

    Args:
        path: output PNG.
        posture: joint positions [rad] (default :data:`FOREARM_POSTURE`).
        rf: receptive field (uniform if ``None``).
        half_size_m: half the side of each section [m].
        cells: grid cells per side.
    """
    plt = _pyplot()
    from matplotlib.patches import Polygon
    from scipy.spatial import ConvexHull

    layout = SkinLayout(taxels("right", "forearm"))
    pps = PeripersonalSpace(rf, layout=layout)
    poses = LinkKinematics(("r_forearm", "r_hand")).poses(dict(posture or FOREARM_POSTURE))
    skin = pps.pose(poses)
    centre, axes = _forearm_frame(skin.p_root, poses["r_hand"][:3, 3] - poses["r_forearm"][:3, 3])
    s = np.linspace(-half_size_m, half_size_m, cells)
    U, V = np.meshgrid(s, s)
    sections = [("cross-section", axes[:, 1], axes[:, 2], "across the forearm [m]"),
                ("lengthwise", axes[:, 0], axes[:, 1], "along the forearm, wrist -> [m]")]
    modulations = [(0.0, False, "nominal"), (-0.5, True, "attenuated 50 % (θ = -0.5)")]
    # colour scale of the thesis figure: red close, light yellow far
    fig, grid = plt.subplots(2, 2, figsize=(10, 9.5), dpi=110)
    image = None
    for row, (title, e1, e2, xlabel) in enumerate(sections):
        points = centre + U.reshape(-1, 1) * e1 + V.reshape(-1, 1) * e2
        normal = np.cross(e1, e2)
        # the skin seen in this plane: taxels near it, and the hull of all of them
        depth = (skin.p_root - centre) @ normal
        proj = np.column_stack([(skin.p_root - centre) @ e1, (skin.p_root - centre) @ e2])
        near = np.abs(depth) < 0.015
        hull = ConvexHull(proj)
        for col, (valence, contactable, label) in enumerate(modulations):
            stimuli = [Stimulus("probe", p, 0.0, valence, contactable) for p in points]
            act = pps.pair_activations(skin, stimuli).max(axis=0).reshape(U.shape)
            ax = grid[row, col]
            image = ax.imshow(np.ma.masked_less_equal(act, 0.0), origin="lower",
                              extent=(-half_size_m, half_size_m, -half_size_m, half_size_m),
                              cmap="YlOrRd", vmin=0.0, vmax=1.0)
            ax.contour(U, V, act, levels=[0.2], colors="black", linewidths=1)
            ax.add_patch(Polygon(proj[hull.vertices], closed=True, color="0.6", zorder=3))
            ax.plot(proj[near, 0], proj[near, 1], "k.", ms=4, zorder=4)
            arrows = (skin.n_root[near] @ np.column_stack([e1, e2])) * 0.04
            ax.quiver(proj[near, 0], proj[near, 1], arrows[:, 0], arrows[:, 1], color="black",
                      angles="xy", scale_units="xy", scale=1, width=0.004, zorder=5)
            ax.set_title(f"{title}, {label}", fontsize=10)
            ax.set_xlabel(xlabel)
            ax.set_ylabel("across the forearm [m]")
            ax.set_aspect("equal")
    assert image is not None
    fig.colorbar(image, ax=grid, shrink=0.7, label="activation (max over taxels); black: 0.2")
    fig.suptitle("PPS around the right forearm, point stimuli (Fig. 3.4)")
    out = Path(path)
    fig.savefig(out)
    plt.close(fig)
    return out


def write_figures(out_dir: str | Path, cells: int = 161) -> list[Path]:
    """Write both figures into ``out_dir`` (created if needed); returns their paths.

    Args:
        out_dir: output directory.
        cells: grid cells per side of each Fig. 3.4 section.
    """
    if cells < 3:
        raise PPSValueError(f"cells = {cells}: a section needs at least 3 cells per side")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [plot_activation_curve(out / "fig3_3_activation_curve.png"),
            plot_activation_volume(out / "fig3_4_forearm_volume.png", cells=cells)]
