"""The skin as arrays: which taxels there are, on which link, where, facing where.

:class:`SkinLayout` turns the tuple of :class:`pps_bt.robot.Taxel` (the 58 receptive-field
centres of :func:`pps_bt.robot.all_taxels`) into the stacked link-frame arrays the
vectorised evaluator needs, and names the body parts (side, part) the taxels aggregate
into. It is fixed for a robot; :class:`pps_bt.pps.skin_state.SkinState` is the posed,
per-period counterpart.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.pps.errors import TaxelNameError
from pps_bt.robot import BodyPart, Side, Taxel, all_taxels

__all__ = ["SkinLayout"]


@dataclass(frozen=True, eq=False)
class SkinLayout:
    """The taxels of the skin, stacked.

    Attributes:
        taxels: the taxels, in evaluation order (all taxels of one body part contiguous).
        names: (N,) taxel names.
        links: the distinct moving links carrying taxels, in first-use order.
        link_index: (N,) index into ``links`` of each taxel's link.
        p_link: (N, 3) taxel positions in their link frames [m].
        n_link: (N, 3) unit outward normals in their link frames.
        parts: the distinct (side, part) body parts, in first-use order.
        part_index: (N,) index into ``parts`` of each taxel's body part.
        part_links: the link of each body part (one link per part).
        part_onehot: (P, N) 1 where taxel j belongs to part i, else 0.
        part_range: (P,) ``0 .. P-1``, for indexing per part.
        pose_rows: (N, 7L) link-frame rows ``[p_link, 1, n_link]`` of each taxel, in the
            7 columns of its link, and ``pose_const`` (N, 9): with them one matrix
            product poses the whole skin (:func:`pps_bt.pps.skin_state.pose_skin`).
        pose_const: (N, 9) the posture-independent part of the taxel features
            ``[p, n, |p|², n·p, 1]``: ``[0, 0, |p_link|², n_link·p_link, 1]``.
    """

    taxels: tuple[Taxel, ...]
    names: tuple[str, ...] = field(init=False)
    links: tuple[str, ...] = field(init=False)
    link_index: np.ndarray = field(init=False, repr=False)
    p_link: np.ndarray = field(init=False, repr=False)
    n_link: np.ndarray = field(init=False, repr=False)
    parts: tuple[tuple[Side, BodyPart], ...] = field(init=False)
    part_index: np.ndarray = field(init=False, repr=False)
    part_links: tuple[str, ...] = field(init=False)
    part_onehot: np.ndarray = field(init=False, repr=False)
    part_range: np.ndarray = field(init=False, repr=False)
    pose_rows: np.ndarray = field(init=False, repr=False)
    pose_const: np.ndarray = field(init=False, repr=False)
    _by_name: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        taxels = tuple(self.taxels)
        if not taxels or not all(isinstance(t, Taxel) for t in taxels):
            raise TaxelNameError("a skin layout needs a non-empty sequence of pps_bt.robot.Taxel")
        names = tuple(t.name for t in taxels)
        if len(set(names)) != len(names):
            repeated = sorted(n for n in names if names.count(n) > 1)
            raise TaxelNameError(f"taxel names repeat: {repeated}")
        links = tuple(dict.fromkeys(t.link for t in taxels))
        parts = tuple(dict.fromkeys((t.side, t.part) for t in taxels))
        part_links = []
        for side, part in parts:
            on = {t.link for t in taxels if (t.side, t.part) == (side, part)}
            if len(on) != 1:
                raise TaxelNameError(
                    f"body part {side} {part} spans links {sorted(on)}; expected one"
                )
            part_links.append(on.pop())
        set_ = object.__setattr__
        set_(self, "taxels", taxels)
        set_(self, "names", names)
        set_(self, "links", links)
        set_(self, "link_index", readonly([links.index(t.link) for t in taxels], int))
        set_(self, "p_link", readonly(np.array([t.p_link for t in taxels])))
        set_(self, "n_link", readonly(np.array([t.n_link for t in taxels])))
        set_(self, "parts", parts)
        part_index = np.array([parts.index((t.side, t.part)) for t in taxels])
        set_(self, "part_index", readonly(part_index, int))
        set_(self, "part_links", tuple(part_links))
        onehot = np.zeros((len(parts), len(taxels)))
        onehot[self.part_index, np.arange(len(taxels))] = 1.0
        set_(self, "part_onehot", readonly(onehot))
        set_(self, "part_range", readonly(np.arange(len(parts)), int))
        rows = np.zeros((len(taxels), 7 * len(links)))
        const = np.zeros((len(taxels), 9))
        for i, t in enumerate(taxels):
            k = 7 * links.index(t.link)
            rows[i, k:k + 3] = t.p_link
            rows[i, k + 3] = 1.0
            rows[i, k + 4:k + 7] = t.n_link
            const[i, 6:9] = (t.p_link @ t.p_link, t.n_link @ t.p_link, 1.0)
        set_(self, "pose_rows", readonly(rows))
        set_(self, "pose_const", readonly(const))
        set_(self, "_by_name", {n: i for i, n in enumerate(names)})

    @classmethod
    @functools.cache
    def default(cls, fingertips: bool = False, hand_back: bool = False,
                chest: bool = False) -> SkinLayout:
        """The 58 taxels of both hands and forearms (:func:`pps_bt.robot.all_taxels`);
        +10 with ``fingertips`` (a field on each fingertip, a body part of its own), +52
        with ``hand_back`` (the back, outer edges and corners of each hand), +18 with ``chest``
        (each arm's half of the chest's front, on the link ``chest``: its pose must be
        among the link poses given to the evaluation)."""
        return cls(all_taxels(fingertips, hand_back, chest))

    def __len__(self) -> int:
        return len(self.taxels)

    def index(self, name: str) -> int:
        """Position of taxel ``name`` in the arrays; raises :class:`TaxelNameError`."""
        try:
            return self._by_name[name]
        except KeyError:
            raise TaxelNameError(
                f"unknown taxel {name!r}; taxels are named like {self.names[0]!r} .. "
                f"{self.names[-1]!r} ({len(self.names)} in all, see SkinLayout.names)"
            ) from None

    def indices(self, names: Sequence[str]) -> np.ndarray:
        """(k,) positions of several taxels."""
        return np.array([self.index(n) for n in names], dtype=int)

    def part(self, side: Side, part: BodyPart) -> int:
        """Index of body part (side, part) in :attr:`parts`."""
        try:
            return self.parts.index((side, part))
        except ValueError:
            raise TaxelNameError(f"no body part ({side!r}, {part!r}); parts are {list(self.parts)}"
                                 ) from None

    def neighbours(self, max_distance_m: float) -> np.ndarray:
        """(N, N) bool: taxels of the same body part at most ``max_distance_m`` apart.

        Distances are measured in the link frame (the skin is rigid on its link), so the
        result holds in every posture. The diagonal is False.
        """
        diff = self.p_link[:, None, :] - self.p_link[None, :, :]
        close = np.einsum("ijk,ijk->ij", diff, diff) <= max_distance_m**2
        same = self.part_index[:, None] == self.part_index[None, :]
        out = close & same
        np.fill_diagonal(out, False)
        return np.asarray(out)
