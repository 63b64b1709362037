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
from collections.abc import Mapping, Sequence

import numpy as np

from pps_bt.pps.errors import PPSValueError
from pps_bt.pps.pps_point import PPSPoint, trusted_point
from pps_bt.pps.skin_state import SkinState

__all__ = ["DEFAULT_ADJACENCY_M", "MIN_NORMAL_SUM", "neighbour_lists", "pressure_vector",
           "super_contacts"]

DEFAULT_ADJACENCY_M = 0.025

MIN_NORMAL_SUM = 1e-9
"""Shortest pressure-weighted normal sum that is normalised; a group whose normals cancel
takes the normal of its most pressed taxel instead."""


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
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if not math.isfinite(v) or v < 0.0:
            raise PPSValueError(
                f"pressure of taxel {name!r} is {value}; it must be finite and >= 0"
            )
        out[skin.layout.index(name)] = v / full_scale
    return np.minimum(out, 1.0)


def neighbour_lists(neighbours: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """Adjacency lists (taxel -> neighbour indices) of an (N, N) bool adjacency matrix."""
    return tuple(tuple(np.flatnonzero(row).tolist()) for row in np.asarray(neighbours, dtype=bool))


def super_contacts(skin: SkinState, pressure: np.ndarray,
                   neighbours: np.ndarray | Sequence[Sequence[int]],
                   threshold: float = 0.0) -> tuple[PPSPoint, ...]:
    """Merge adjacent pressed taxels into tactile PPS points.

    Args:
        skin: posed skin.
        pressure: (N,) normalised pressure in [0, 1] (:func:`pressure_vector`).
        neighbours: (N, N) bool adjacency (:meth:`SkinLayout.neighbours`) or its
            :func:`neighbour_lists`.
        threshold: a taxel is pressed when its pressure exceeds this.

    Returns:
        One point per connected group of pressed taxels, ordered by body part and then
        by the group's first taxel.
    """
    layout = skin.layout
    adjacency = neighbour_lists(neighbours) if isinstance(neighbours, np.ndarray) else neighbours
    values = np.asarray(pressure, dtype=float).tolist()
    pressed = {i for i, v in enumerate(values) if v > threshold}
    groups: list[list[int]] = []
    seen: set[int] = set()
    for seed in sorted(pressed):
        if seed in seen:
            continue
        seen.add(seed)
        members, frontier = [seed], [seed]
        while frontier:
            for j in adjacency[frontier.pop()]:
                if j in pressed and j not in seen:
                    seen.add(j)
                    members.append(j)
                    frontier.append(j)
        groups.append(sorted(members))
    part_index = layout.part_index.tolist()
    out = []
    for members in sorted(groups, key=lambda m: (part_index[m[0]], m[0])):
        rows = skin.features[members].tolist()  # [p, n, ...] per member
        w = [values[i] for i in members]
        total = sum(w)
        p = np.array([sum(wi * r[k] for wi, r in zip(w, rows, strict=True)) / total
                      for k in range(3)])
        n_sum = [sum(wi * r[k] for wi, r in zip(w, rows, strict=True)) for k in range(3, 6)]
        norm = math.sqrt(sum(x * x for x in n_sum))
        if norm > MIN_NORMAL_SUM:
            n = np.array([x / norm for x in n_sum])
        else:
            n = np.array(rows[max(range(len(w)), key=w.__getitem__)][3:6])
        p.setflags(write=False)
        n.setflags(write=False)
        part_i = part_index[members[0]]
        side, part = layout.parts[part_i]
        out.append(trusted_point(side, part, layout.part_links[part_i], p, n, max(w), True))
    return tuple(out)
