r"""Aggregation of taxel activations into one point per body part (thesis Eq. 3.3).

For each body part (hand, forearm of each arm) only the taxels whose activation exceeds
the threshold (0.2) count. Their positions and normals are averaged with the activations
as weights and the part's activation is their maximum:

.. math::
    P_C = \frac{\sum_i a_i p_i}{\sum_i a_i}, \quad
    n_C = \frac{\sum_i a_i n_i}{\lVert \sum_i a_i n_i \rVert}, \quad
    a_{PPS} = \max_i a_i .

(The thesis prints the means with a factor 1/k; DESIGN.md §3 asks for activation-weighted
means, which keep P_C on the skin whatever the activations' size.) Should the weighted
normals cancel (threats from opposite sides of a forearm), n_C falls back to the normal
of the most active taxel.
"""

from __future__ import annotations

import math

import numpy as np

from pps_bt.pps.pps_point import PPSPoint, trusted_point
from pps_bt.pps.skin_state import SkinState

__all__ = ["aggregate"]

MIN_NORMAL = 1e-9  # below this norm of the weighted normals, n_C falls back


def aggregate(skin: SkinState, activation: np.ndarray, threshold: float = 0.2,
              tactile: bool = False) -> tuple[PPSPoint, ...]:
    """One :class:`PPSPoint` per body part with a taxel above ``threshold``.

    Args:
        skin: posed taxels (positions, normals in the robot root frame).
        activation: (N,) activation of each taxel in [0, 1].
        threshold: taxels at or below it are ignored (0.2 in the thesis).
        tactile: flag copied into the points.

    Returns:
        Points in the order of ``skin.layout.parts``, only for parts with an active taxel.
    """
    layout = skin.layout
    a = np.asarray(activation, dtype=float)
    W = layout.part_onehot * (a * (a > threshold))
    # per part: columns 0:3 sum a p, 3:6 sum a n, 8 sum a (features are [p, n, ., ., 1]);
    # the few per-part numbers are finished in plain Python, cheaper than more array calls
    rows = (W @ skin.features).tolist()
    a_max = W.max(axis=1).tolist()
    out = []
    for k, row in enumerate(rows):
        total = row[8]
        if total <= 0.0:
            continue
        nx, ny, nz = row[3], row[4], row[5]
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm > MIN_NORMAL:
            n = np.array((nx / norm, ny / norm, nz / norm))
        else:
            n = skin.n_root[int(W[k].argmax())].copy()
        p = np.array((row[0] / total, row[1] / total, row[2] / total))
        p.setflags(write=False)
        n.setflags(write=False)
        side, part = layout.parts[k]
        out.append(trusted_point(side, part, layout.part_links[k], p, n, a_max[k], tactile))
    return tuple(out)
