"""Tactile super-contacts: skin pressures merged into PPS points (thesis §4.2.4-4.2.5).

Taxels that press at the same time and are neighbours on the skin belong to one contact.
Each group becomes one :class:`PPSPoint` with ``tactile=True``: the pressure-weighted mean
position and normal of its taxels, and the activation its highest normalised pressure.
Neighbours are taxels of the same body part within ``adjacency_m`` in the link frame; the
representative taxels sit 18-19 mm from their nearest neighbours on the forearm and
10-19 mm on the palm, the next ring at 25-32 mm, so 25 mm joins each to its first ring.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from pps_bt.pps.errors import PPSValueError
from pps_bt.pps.pps_point import PPSPoint
from pps_bt.pps.skin_state import SkinState

__all__ = ["DEFAULT_ADJACENCY_M", "pressure_vector", "super_contacts"]

DEFAULT_ADJACENCY_M = 0.025


def pressure_vector(skin: SkinState, pressures: Mapping[str, float], full_scale: float = 1.0
                    ) -> np.ndarray:
    """(N,) normalised pressure of every taxel, clipped to [0, 1], from a name -> value map.

    Args:
        skin: posed skin (for the taxel order).
        pressures: taxel name -> pressure in the unit of ``full_scale``; taxels not named
            read 0.
        full_scale: pressure that counts as activation 1.

    Raises:
        TaxelNameError: an unknown taxel name.
        PPSValueError: a NaN or negative pressure.
    """
    if not (math.isfinite(full_scale) and full_scale > 0):
        raise PPSValueError(f"full_scale must be a positive pressure, got {full_scale}")
    out = np.zeros(len(skin.layout))
    for name, value in pressures.items():
        v = float(value)
        if not math.isfinite(v) or v < 0.0:
            raise PPSValueError(
                f"pressure of taxel {name!r} is {value}; it must be finite and >= 0"
            )
        out[skin.layout.index(name)] = v / full_scale
    return np.minimum(out, 1.0)


def super_contacts(skin: SkinState, pressure: np.ndarray, neighbours: np.ndarray,
                   threshold: float = 0.0) -> tuple[PPSPoint, ...]:
    """Merge adjacent pressed taxels into tactile PPS points.

    Args:
        skin: posed skin.
        pressure: (N,) normalised pressure in [0, 1] (:func:`pressure_vector`).
        neighbours: (N, N) bool adjacency (:meth:`SkinLayout.neighbours`).
        threshold: a taxel is pressed when its pressure exceeds this.

    Returns:
        One point per connected group of pressed taxels, ordered by body part and then
        by the group's first taxel.
    """
    layout = skin.layout
    pressed = pressure > threshold
    label = np.full(len(layout), -1)
    groups: list[list[int]] = []
    for seed in np.flatnonzero(pressed):
        if label[seed] >= 0:
            continue
        label[seed] = len(groups)
        members, frontier = [int(seed)], [int(seed)]
        while frontier:
            i = frontier.pop()
            for j in np.flatnonzero(neighbours[i] & pressed & (label < 0)):
                label[j] = label[seed]
                members.append(int(j))
                frontier.append(int(j))
        groups.append(sorted(members))
    out = []
    for members in sorted(groups, key=lambda m: (layout.part_index[m[0]], m[0])):
        idx = np.array(members)
        w = pressure[idx]
        p = (w @ skin.p_root[idx]) / w.sum()
        n = w @ skin.n_root[idx]
        norm = float(np.linalg.norm(n))
        n = n / norm if norm > 1e-9 else skin.n_root[idx[w.argmax()]]
        part_i = int(layout.part_index[idx[0]])
        side, part = layout.parts[part_i]
        out.append(PPSPoint(side, part, layout.part_links[part_i], p, n, float(w.max()), True))
    return tuple(out)

