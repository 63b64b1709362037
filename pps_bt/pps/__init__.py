"""Peripersonal space (PPS): the robot's distributed collision predictor (thesis §3.2.3).

Receptive fields around the 58 skin taxels of the iCub's hands and forearms turn what the
robot sees approaching (:class:`Stimulus`: human body parts, objects) into a probability
of contact per taxel, modulated by each stimulus's valence, and then into one
:class:`PPSPoint` per body part for the reactive controller. Skin pressures become tactile
points of the same form.

Typical use, once per control period::

    pps = PeripersonalSpace()
    state = pps.evaluate(link_poses(q), stimuli_from_opc(opc))
    hand = state.point("right", "hand")   # None when nothing threatens the hand
"""

from pps_bt.pps.aggregation import aggregate
from pps_bt.pps.errors import (
    HistogramFileError,
    LinkPoseError,
    PPSError,
    PPSValueError,
    ReceptiveFieldError,
    StimulusError,
    TaxelNameError,
)
from pps_bt.pps.link_poses import LinkKinematics, link_poses
from pps_bt.pps.modulation import modulate, modulation_gain
from pps_bt.pps.opc_stimuli import (
    BODY_PART_RADII_M,
    DEFAULT_BODY_PART_RADIUS_M,
    DEFAULT_OBJECT_RADIUS_M,
    body_part_radius,
    object_radius,
    stimuli_from_opc,
)
from pps_bt.pps.peripersonal_space import PeripersonalSpace, PPSState
from pps_bt.pps.pps_point import PPSPoint, PPSPointError, PPSPoints
from pps_bt.pps.receptive_field import UNIFORM_NEGATIVE, UNIFORM_POSITIVE, ReceptiveField
from pps_bt.pps.skin_layout import SkinLayout
from pps_bt.pps.skin_state import SkinState, pose_skin
from pps_bt.pps.stimulus import Stimulus
from pps_bt.pps.tactile import (
    DEFAULT_ADJACENCY_M,
    neighbour_lists,
    pressure_vector,
    super_contacts,
)

__all__ = [
    "BODY_PART_RADII_M",
    "DEFAULT_ADJACENCY_M",
    "DEFAULT_BODY_PART_RADIUS_M",
    "DEFAULT_OBJECT_RADIUS_M",
    "UNIFORM_NEGATIVE",
    "UNIFORM_POSITIVE",
    "HistogramFileError",
    "LinkKinematics",
    "LinkPoseError",
    "PPSError",
    "PPSPoint",
    "PPSPoints",
    "PPSPointError",
    "PPSState",
    "PPSValueError",
    "PeripersonalSpace",
    "ReceptiveField",
    "ReceptiveFieldError",
    "SkinLayout",
    "SkinState",
    "Stimulus",
    "StimulusError",
    "TaxelNameError",
    "aggregate",
    "body_part_radius",
    "link_poses",
    "modulate",
    "modulation_gain",
    "neighbour_lists",
    "object_radius",
    "pose_skin",
    "pressure_vector",
    "stimuli_from_opc",
    "super_contacts",
]
