"""Where the iCub's skin taxels sit: the layout that touch sensing and PPS share.

Forearms: the URDF has 24 fixed frames per forearm, ``{r,l}_forearm_skin_K`` with
K in :data:`FOREARM_TAXEL_IDS`; frame K sits at skin taxel 12K+3 with z along the skin
normal, i.e. exactly the 24 receptive-field centres per forearm of thesis §3.2.3.
Palms: 5 representative taxels per hand (no URDF frames), in the hand DH frame
(``{r,l}_hand_dh_frame``), on its z = 0 plane. In both DH frames the fingers point along
+x and the thumb lies at -y; the right palm faces +z and the left palm faces -z (the left
hand is the right one mirrored through its z = 0 plane), so the left normal is -z.
Fingertips (optional, ``fingertips=True``): one receptive field per fingertip, placed for
the open hand in the same DH frame (:data:`FINGERTIP_TAXELS_RIGHT`), a body part of
their own (``"fingertips"``, on the hand link) so that Eq. 3.3 does not average the
palm's normal with theirs. The thesis puts PPS on palms and forearms only, but the open fingers
reach 9 cm past the palm taxels and are what a person's head meets first (measured in
``pps-bt experiment modulated-target``). With the fingers closed the fields stay where the
open fingertips would be, i.e. at or beyond the real ones.
Positions are in metres, in the frame of the moving link that carries them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.robot.icub import Side, fixed_frame

__all__ = [
    "FINGERTIP_TAXELS_RIGHT",
    "FOREARM_TAXEL_IDS",
    "PALM_TAXELS_RIGHT_XY",
    "BodyPart",
    "Taxel",
    "taxels",
    "all_taxels",
]

FOREARM_TAXEL_IDS: tuple[int, ...] = (*range(18), 19, 22, 24, 25, 28, 29)
# Right palm, hand DH frame, (x, y) [m] at z = 0, normal +z (robotology skin layout).
PALM_TAXELS_RIGHT_XY: tuple[tuple[float, float], ...] = (
    (-0.0059, 0.0162),
    (-0.0049, 0.0012),
    (-0.0199, 0.0122),
    (-0.0049, -0.0143),
    (-0.0304, 0.0122),
)

# Right fingertips, hand DH frame, open hand: (name, position [m], outward normal). One
# receptive field per fingertip, on the rim between pad and tip of each distal phalanx,
# facing halfway between the palm side (+z) and along the digit (the thumb, which
# stands up from the palm, mostly palm side).
FINGERTIP_TAXELS_RIGHT: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]],
                              ...] = (
    ("thumb", (-0.0711, -0.016, 0.0561), (0.139, 0.0, 0.990)),
    ("index", (0.0903, 0.0215, -0.0012), (0.7071, 0.0, 0.7071)),
    ("middle", (0.0903, 0.0072, -0.0012), (0.7071, 0.0, 0.7071)),
    ("ring", (0.0903, -0.0072, -0.0012), (0.7071, 0.0, 0.7071)),
    ("little", (0.0810, -0.0215, -0.0012), (0.7071, 0.0, 0.7071)),
)

BodyPart = Literal["hand", "forearm", "fingertips"]




@dataclass(frozen=True)
class Taxel:
    """One skin taxel (a PPS receptive-field centre).

    Attributes:
        name: unique name, e.g. ``r_forearm_skin_7`` or ``r_palm_2``.
        side: ``"right"`` or ``"left"``.
        part: body part the taxel belongs to (``"hand"`` or ``"forearm"``).
        link: moving link (MuJoCo body, pinocchio joint child) that carries it.
        p_link: (3,) position in the link frame [m].
        n_link: (3,) unit outward skin normal in the link frame.
        skin_id: index of the taxel on its skin patch (12K+3 on the forearm, 0..4 on the palm).
    """

    name: str
    side: Side
    part: BodyPart
    link: str
    p_link: np.ndarray = field(repr=False)
    n_link: np.ndarray = field(repr=False)
    skin_id: int

    def __post_init__(self) -> None:
        p = readonly(self.p_link)
        n = readonly(self.n_link)
        if (
            p.shape != (3,)
            or n.shape != (3,)
            or not (np.isfinite(p).all() and np.isfinite(n).all())
        ):
            raise ConfigurationError(
                f"taxel {self.name}: p_link and n_link must be finite (3,) vectors"
            )
        norm = float(np.linalg.norm(n))
        if not 0.99 < norm < 1.01:
            raise ConfigurationError(f"taxel {self.name}: normal has norm {norm:.3f}, must be unit")
        object.__setattr__(self, "p_link", p)
        object.__setattr__(self, "n_link", readonly(n / norm))


@functools.cache
def taxels(side: Side, part: BodyPart) -> tuple[Taxel, ...]:
    """The taxels of one body part of one arm, in a fixed order.

    Args:
        side: ``"right"`` or ``"left"``.
        part: ``"hand"`` (the 5 palm taxels), ``"forearm"`` (24) or ``"fingertips"`` (5,
            optional: see the module docstring).
    """
    if side not in ("right", "left"):
        raise ConfigurationError(f"unknown side {side!r}: use 'right' or 'left'")
    s = side[0]
    if part == "forearm":
        out = []
        for k in FOREARM_TAXEL_IDS:
            link, T = fixed_frame(f"{s}_forearm_skin_{k}")
            out.append(
                Taxel(
                    f"{s}_forearm_skin_{k}", side, "forearm", link, T[:3, 3], T[:3, 2], 12 * k + 3
                )
            )
        return tuple(out)
    if part in ("hand", "fingertips"):
        link, T = fixed_frame(f"{s}_hand_dh_frame")
        sign = 1.0 if side == "right" else -1.0
        out = []
        if part == "hand":
            for i, (x, y) in enumerate(PALM_TAXELS_RIGHT_XY):
                p = T[:3, :3] @ np.array([x, y, 0.0]) + T[:3, 3]
                out.append(Taxel(f"{s}_palm_{i}", side, "hand", link, p, sign * T[:3, 2], i))
            return tuple(out)
        mirror = np.array([1.0, 1.0, sign])
        for i, (finger, xyz, nrm) in enumerate(FINGERTIP_TAXELS_RIGHT):
            p = T[:3, :3] @ (mirror * np.array(xyz)) + T[:3, 3]
            n = T[:3, :3] @ (mirror * np.array(nrm))
            out.append(Taxel(f"{s}_fingertip_{finger}", side, "fingertips", link, p, n, i))
        return tuple(out)
    raise ConfigurationError(
        f"unknown body part {part!r}: use 'hand', 'forearm' or 'fingertips'")


def all_taxels(fingertips: bool = False) -> tuple[Taxel, ...]:
    """All 58 taxels: right hand, right forearm, left hand, left forearm; with
    ``fingertips`` each arm's 5 fingertip fields follow its forearm's (68 in all)."""
    parts: tuple[BodyPart, ...] = (("hand", "forearm", "fingertips") if fingertips
                                   else ("hand", "forearm"))
    return tuple(t for side in ("right", "left") for part in parts for t in taxels(side, part))
