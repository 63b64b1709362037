r"""Aggregation of taxel activations into one point per body part (thesis Eq. 3.3).

For each body part (hand, forearm of each arm) only the taxels whose activation exceeds
the threshold (0.2) count. Their positions and normals are averaged with the activations
as weights and the part's activation is their maximum:

.. math::
    P_C = \frac{\sum_i a_i p_i}{\sum_i a_i}, \quad
    n_C = \frac{\sum_i a_i n_i}{\lVert \sum_i a_i n_i \rVert}, \quad
    a_{PPS} = \max_i a_i .

(The thesis prints the means with a factor 1/k; normalising by the summed activation is
what keeps P_C on the skin, as the robotology implementation does.) Should the weighted
normals cancel (threats from opposite sides of a forearm), n_C falls back to the normal
of the most active taxel.
"""

from __future__ import annotations

import numpy as np

from pps_bt.pps.pps_point import PPSPoint, trusted_point
from pps_bt.pps.skin_state import SkinState

__all__ = ["aggregate"]

_MIN_NORMAL = 1e-9
_TINY = 1e-300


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
    # per part: columns 0:3 sum a p, 3:6 sum a n, 8 sum a (features are [p, n, ., ., 1])
    G = W @ skin.features
    active = np.flatnonzero(G[:, 8]).tolist()
    if not active:
        return ()
    P = G[:, 0:3] / np.maximum(G[:, 8:9], _TINY)
    N = G[:, 3:6]
    norms = np.sqrt(np.einsum("ij,ij->i", N, N))
    peaks = W.argmax(axis=1)
    if (norms[active] <= _MIN_NORMAL).any():
        flat = np.flatnonzero(norms <= _MIN_NORMAL)
        N[flat] = skin.n_root[peaks[flat]]
        norms[flat] = 1.0
    N /= np.maximum(norms, _TINY)[:, None]
    P.setflags(write=False)
    N.setflags(write=False)
    a_max = W[layout.part_range, peaks].tolist()
    parts, links = layout.parts, layout.part_links
    return tuple(trusted_point(*parts[k], links[k], P[k], N[k], a_max[k], tactile) for k in active)
