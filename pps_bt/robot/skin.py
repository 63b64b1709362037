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
Back of the hand (optional, ``hand_back=True``): receptive fields on the dorsal side of the
hand link (:data:`HAND_BACK_TAXELS_RIGHT`, same DH frame, open hand): six on the back of
the palm, one on the back of each distal phalanx, two on each outer edge (palm edge and
the outermost finger's distal phalanx), one on the end of each finger, facing away
from the palm, sideways or along the finger, and eight on the bevels between those faces
(the outer fingers' end corners, back and pad side, and the palm's four long edges,
facing halfway between the faces they join); a body
part of their own (``"hand_back"``, on the hand link), so that their normals, opposite the
palm's, are not averaged with it. Without them a head coming at the back or the outer
side of the hand, not the palm, is not seen, and without the bevels a head coming
diagonally at the fingers' outer corner, 55-60 deg off each face's normal, lies outside
every sector (both measured in ``pps-bt experiment pursuit``).
Chest (optional, ``chest=True``, for 10-DoF control, where the torso can lean away): nine
receptive fields on each half of the chest's front (:data:`CHEST_TAXELS_RIGHT`, link
``chest``), the half on the robot's right side belonging to the right arm (``side``), so
each arm's controller answers for its half; in 7-DoF control no controlled joint moves
them and the controller ignores their points.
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
    "CHEST_TAXELS_RIGHT",
    "FOREARM_TAXEL_IDS",
    "HAND_BACK_TAXELS_RIGHT",
    "PALM_TAXELS_RIGHT_XY",
    "BODY_PARTS",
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

# Right back of the hand, hand DH frame, open hand: (name, position [m], outward normal),
# on the simulated hand's geometry (pps_bt.sim.hand.HandGeometry): the palm box spans
# x -0.048..0.020, y -0.031..0.031, z -0.023..0 (its back at z = -0.023); the fingers are
# capsules of radius 6.8 mm along +x at z = -0.00575, y = +0.0215 (index) .. -0.0215
# (little), their distal phalanges centred at x = 0.0775 (0.0692 for the shorter little
# finger), so their backs are at z = -0.01255 and their outer sides at y = +-0.0283; their
# tips end at x = 0.086 (0.0764) + 0.0068, where the "tip" fields face along the finger:
# a head coming at the fingers head-on is 45 deg off the fingertip fields' axes and, a
# 10 cm sphere measured at its point nearest along each normal, outside their sectors.
HAND_BACK_TAXELS_RIGHT: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]],
                              ...] = (
    ("back_0", (-0.036, 0.016, -0.023), (0.0, 0.0, -1.0)),
    ("back_1", (-0.036, -0.016, -0.023), (0.0, 0.0, -1.0)),
    ("back_2", (-0.012, 0.016, -0.023), (0.0, 0.0, -1.0)),
    ("back_3", (-0.012, -0.016, -0.023), (0.0, 0.0, -1.0)),
    ("back_4", (0.012, 0.016, -0.023), (0.0, 0.0, -1.0)),
    ("back_5", (0.012, -0.016, -0.023), (0.0, 0.0, -1.0)),
    ("back_index", (0.0775, 0.0215, -0.01255), (0.0, 0.0, -1.0)),
    ("back_middle", (0.0775, 0.0072, -0.01255), (0.0, 0.0, -1.0)),
    ("back_ring", (0.0775, -0.0072, -0.01255), (0.0, 0.0, -1.0)),
    ("back_little", (0.0692, -0.0215, -0.01255), (0.0, 0.0, -1.0)),
    ("edge_palm_index", (-0.012, 0.031, -0.0115), (0.0, 1.0, 0.0)),
    ("edge_index", (0.0775, 0.0283, -0.00575), (0.0, 1.0, 0.0)),
    ("edge_palm_little", (-0.012, -0.031, -0.0115), (0.0, -1.0, 0.0)),
    ("edge_little", (0.0692, -0.0283, -0.00575), (0.0, -1.0, 0.0)),
    ("tip_index", (0.0928, 0.0215, -0.00575), (1.0, 0.0, 0.0)),
    ("tip_middle", (0.0928, 0.0072, -0.00575), (1.0, 0.0, 0.0)),
    ("tip_ring", (0.0928, -0.0072, -0.00575), (1.0, 0.0, 0.0)),
    ("tip_little", (0.0832, -0.0215, -0.00575), (1.0, 0.0, 0.0)),
    # the bevels: on the outer fingers' end spheres (centre + 6.8 mm along the normal)
    # and on the palm box's long edges, normals halfway between the faces they join
    ("corner_back_index", (0.0899, 0.0254, -0.0097), (0.5774, 0.5774, -0.5774)),
    ("corner_back_little", (0.0803, -0.0254, -0.0097), (0.5774, -0.5774, -0.5774)),
    ("corner_pad_index", (0.0899, 0.0254, -0.0018), (0.5774, 0.5774, 0.5774)),
    ("corner_pad_little", (0.0803, -0.0254, -0.0018), (0.5774, -0.5774, 0.5774)),
    ("bevel_back_index", (-0.024, 0.031, -0.023), (0.0, 0.7071, -0.7071)),
    ("bevel_back_little", (-0.024, -0.031, -0.023), (0.0, -0.7071, -0.7071)),
    ("bevel_palm_index", (-0.024, 0.031, 0.0), (0.0, 0.7071, 0.7071)),
    ("bevel_palm_little", (-0.024, -0.031, 0.0), (0.0, -0.7071, 0.7071)),
)

# The right half of the chest's front (root y > 0), in the frame of the link ``chest``
# (x along the root's -y, y about the root's +z, z about the root's -x, i.e. forward):
# (position [m], outward normal). The positions are where rays along the root's +x at
# y = 0.012, 0.045, 0.075 m and z = 0.09, 0.15, 0.21 m (root frame, robot at its home
# posture) meet the simulated chest mesh; the normals point away from the chest's centre
# (0.02, 0, 0.15) m, root frame (the mesh's own facets tilt by tens of degrees per cm).
CHEST_TAXELS_RIGHT: tuple[tuple[tuple[float, float, float], tuple[float, float, float]],
                          ...] = (
    ((-0.0120, 0.0166, 0.0760), (-0.095, -0.384, 0.918)),
    ((-0.0120, 0.0772, 0.0784), (-0.100, 0.099, 0.990)),
    ((-0.0120, 0.1350, 0.0537), (-0.102, 0.592, 0.799)),
    ((-0.0450, 0.0158, 0.0677), (-0.354, -0.389, 0.850)),
    ((-0.0450, 0.0765, 0.0722), (-0.370, 0.093, 0.925)),
    ((-0.0450, 0.1341, 0.0448), (-0.380, 0.582, 0.719)),
    ((-0.0750, 0.0129, 0.0388), (-0.620, -0.433, 0.655)),
    ((-0.0750, 0.0713, 0.0199), (-0.778, 0.063, 0.625)),
    ((-0.0750, 0.1316, 0.0199), (-0.642, 0.568, 0.516)),
)

BodyPart = Literal["hand", "forearm", "fingertips", "hand_back", "chest"]
BODY_PARTS: tuple[BodyPart, ...] = ("hand", "forearm", "fingertips", "hand_back", "chest")
"""Every body part a taxel can belong to."""


@dataclass(frozen=True)
class Taxel:
    """One skin taxel (a PPS receptive-field centre).

    Attributes:
        name: unique name, e.g. ``r_forearm_skin_7`` or ``r_palm_2``.
        side: ``"right"`` or ``"left"``.
        part: body part the taxel belongs to (one of :data:`BODY_PARTS`).
        link: moving link (MuJoCo body, pinocchio joint child) that carries it.
        p_link: (3,) position in the link frame [m].
        n_link: (3,) unit outward skin normal in the link frame.
        skin_id: index of the taxel on its skin patch (12K+3 on the forearm, 0..4 on the palm,
            the row of its table for the fingertips and the back of the hand).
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
        part: ``"hand"`` (the 5 palm taxels), ``"forearm"`` (24), ``"fingertips"`` (5,
            optional), ``"hand_back"`` (26, optional) or ``"chest"`` (9, the side's half of
            the chest, optional): see the module docstring.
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
    if part == "chest":
        # the left half is the right one mirrored through the chest's x = 0 plane
        flip = np.array([1.0 if side == "right" else -1.0, 1.0, 1.0])
        return tuple(Taxel(f"{s}_chest_{i}", side, "chest", "chest", flip * np.array(p),
                           flip * np.array(n), i)
                     for i, (p, n) in enumerate(CHEST_TAXELS_RIGHT))
    if part in ("hand", "fingertips", "hand_back"):
        link, T = fixed_frame(f"{s}_hand_dh_frame")
        sign = 1.0 if side == "right" else -1.0
        out = []
        if part == "hand":
            for i, (x, y) in enumerate(PALM_TAXELS_RIGHT_XY):
                p = T[:3, :3] @ np.array([x, y, 0.0]) + T[:3, 3]
                out.append(Taxel(f"{s}_palm_{i}", side, "hand", link, p, sign * T[:3, 2], i))
            return tuple(out)
        # the left hand is the right one mirrored through its DH z = 0 plane
        mirror = np.array([1.0, 1.0, sign])
        table, prefix = ((FINGERTIP_TAXELS_RIGHT, "fingertip") if part == "fingertips"
                         else (HAND_BACK_TAXELS_RIGHT, "hand"))
        for i, (where, xyz, nrm) in enumerate(table):
            p = T[:3, :3] @ (mirror * np.array(xyz)) + T[:3, 3]
            n = T[:3, :3] @ (mirror * np.array(nrm))
            out.append(Taxel(f"{s}_{prefix}_{where}", side, part, link, p, n, i))
        return tuple(out)
    raise ConfigurationError(
        f"unknown body part {part!r}: use one of {list(BODY_PARTS)}")


def all_taxels(fingertips: bool = False, hand_back: bool = False, chest: bool = False
               ) -> tuple[Taxel, ...]:
    """All taxels, arm by arm (right, then left): hand, forearm, then the optional parts.

    Args:
        fingertips: add each arm's 5 fingertip fields (+10 taxels).
        hand_back: add each arm's 26 fields on the back of the hand (+52; 120 in all with
            ``fingertips``).
        chest: add each arm's half of the chest (9 fields each, +18).

    Returns:
        58 taxels with neither option: palms (5) and forearms (24), as in the thesis.
    """
    parts: tuple[BodyPart, ...] = ("hand", "forearm", *(("fingertips",) if fingertips else ()),
                                   *(("hand_back",) if hand_back else ()),
                                   *(("chest",) if chest else ()))
    return tuple(t for side in ("right", "left") for part in parts for t in taxels(side, part))
