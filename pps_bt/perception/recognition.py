"""Object recognition: a label and a confidence for each extracted object.

:class:`Recogniser` is the interface (the learned recogniser of §4.2.2 is a later issue);
:class:`CatalogueRecogniser` matches colour and size against a catalogue of known objects
given as plain data (:class:`KnownObject`: name, colour, dimensions), e.g. built from the
simulator's props by the experiments.

Colour is compared by hue in the CIE a*b* plane: the share of the object's chromatic
pixels whose hue lies near the known object's hue (a triangular window of
``hue_tolerance_deg``). Hue does not move when a surface is shaded or printed lighter or
darker, so a textured prop of one hue family still matches; an achromatic known object
(black, grey, white) matches the share of achromatic pixels instead. Size is compared on
the sorted horizontal extents and the height, one-sided: larger than known within a
tolerance of ``size_tolerance_rel`` of the known size plus ``size_tolerance_m``, smaller
only weakly (a camera sees part of an object: its near side, or what an occluder or the
image edge leaves of it, never more). The confidence is the product of both scores; below
``min_confidence`` the object is ``"unknown"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from pps_bt.errors import ConfigurationError
from pps_bt.perception.objects import HUE_BINS, ObjectObservation

__all__ = ["UNKNOWN", "CatalogueRecogniser", "KnownObject", "Recognition", "Recogniser",
           "colour_name", "lab_hue"]

UNKNOWN = "unknown"
"""The label of an object that matches nothing known."""


@dataclass(frozen=True)
class KnownObject:
    """An object the robot knows.

    Attributes:
        name: its label (``"duck"``).
        rgb: (3,) its dominant colour, RGB in [0, 1].
        dimensions: (3,) its bounding box upright (x, y, z) [m].
    """

    name: str
    rgb: tuple[float, float, float]
    dimensions: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip() or self.name == UNKNOWN:
            raise ConfigurationError(
                f"a known object needs a name other than {UNKNOWN!r}, got {self.name!r}")
        rgb = np.asarray(self.rgb, float)
        dims = np.asarray(self.dimensions, float)
        if rgb.shape != (3,) or not ((rgb >= 0) & (rgb <= 1)).all():
            raise ConfigurationError(f"{self.name}: rgb must be 3 values in [0, 1], got {self.rgb}")
        if dims.shape != (3,) or not (np.isfinite(dims).all() and (dims > 0).all()):
            raise ConfigurationError(
                f"{self.name}: dimensions must be 3 sizes > 0 [m], got {self.dimensions}")
        object.__setattr__(self, "rgb", tuple(float(c) for c in rgb))
        object.__setattr__(self, "dimensions", tuple(float(d) for d in dims))


@dataclass(frozen=True)
class Recognition:
    """A recogniser's answer: ``label`` (``"unknown"`` when nothing fits), its
    ``confidence`` in [0, 1] and the score of every known object."""

    label: str
    confidence: float
    scores: dict[str, float]


@runtime_checkable
class Recogniser(Protocol):
    """Anything that labels an extracted object."""

    def recognise(self, observation: ObjectObservation,
                  image: np.ndarray | None = None) -> Recognition:
        """The label of one observation (never raises on an unrecognisable object).

        Args:
            observation: the extracted object.
            image: the (H, W, 3) uint8 RGB frame its ``box_px`` is in, for recognisers
                that look at the pixels (None: recognise from the observation alone).
        """
        ...


def lab_hue(rgb: Sequence[float]) -> tuple[float, float]:
    """The CIE a*b* hue angle [deg] in [0, 360) and chroma of an RGB colour in [0, 1]
    (OpenCV's 8-bit Lab, the space :mod:`pps_bt.perception.objects` measures in)."""
    pixel = np.clip(np.round(np.asarray(rgb, float) * 255.0), 0, 255).astype(np.uint8)
    lab = cv2.cvtColor(pixel.reshape(1, 1, 3), cv2.COLOR_RGB2LAB)[0, 0].astype(float)
    a, b = lab[1] - 128.0, lab[2] - 128.0
    return float(np.degrees(np.arctan2(b, a)) % 360.0), float(math.hypot(a, b))


_NAMES = ((20.0, "pink"), (50.0, "red"), (75.0, "orange"), (110.0, "yellow"),
          (175.0, "green"), (235.0, "cyan"), (290.0, "blue"), (340.0, "purple"),
          (360.0, "pink"))


def colour_name(rgb: Sequence[float]) -> str:
    """A plain colour word for an RGB colour in [0, 1] (for the OPC's ``colour``)."""
    hue, chroma = lab_hue(rgb)
    if chroma < 15.0:
        value = float(np.mean(rgb))
        return "black" if value < 0.2 else "white" if value > 0.8 else "grey"
    for edge, name in _NAMES:
        if hue < edge:
            return name
    return "pink"


class CatalogueRecogniser:
    """Colour and size matching against known objects (see the module docstring)."""

    def __init__(self, catalogue: Sequence[KnownObject], hue_tolerance_deg: float = 30.0,
                 size_tolerance_rel: float = 0.35, size_tolerance_m: float = 0.015,
                 min_confidence: float = 0.3) -> None:
        self.catalogue = tuple(catalogue)
        if not self.catalogue or not all(isinstance(k, KnownObject) for k in self.catalogue):
            raise ConfigurationError("CatalogueRecogniser needs at least one KnownObject")
        names = [k.name for k in self.catalogue]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"catalogue names must be unique, got {names}")
        for what, value in (("hue_tolerance_deg", hue_tolerance_deg),
                            ("size_tolerance_rel", size_tolerance_rel),
                            ("size_tolerance_m", size_tolerance_m)):
            if not (math.isfinite(value) and value > 0):
                raise ConfigurationError(f"{what} must be > 0, got {value}")
        if not 0.0 <= min_confidence <= 1.0:
            raise ConfigurationError(f"min_confidence must be in [0, 1], got {min_confidence}")
        self.min_confidence = float(min_confidence)
        self.size_tolerance_rel = float(size_tolerance_rel)
        self.size_tolerance_m = float(size_tolerance_m)
        centres = (np.arange(HUE_BINS) + 0.5) * (360.0 / HUE_BINS)
        self._hue_weights = {}
        self._achromatic = {}
        for known in self.catalogue:
            hue, chroma = lab_hue(known.rgb)
            diff = np.abs((centres - hue + 180.0) % 360.0 - 180.0)
            self._hue_weights[known.name] = np.clip(1.0 - diff / hue_tolerance_deg, 0.0, 1.0)
            self._achromatic[known.name] = chroma < 15.0
        self._sizes = {k.name: _shape_key(np.asarray(k.dimensions)) for k in self.catalogue}

    def colour_score(self, observation: ObjectObservation, name: str) -> float:
        """How well the observation's colour fits known object ``name``, in [0, 1]."""
        if self._achromatic[name]:
            return float(observation.achromatic)
        chromatic = 1.0 - observation.achromatic
        return float(observation.hue_histogram @ self._hue_weights[name]) * chromatic

    def size_score(self, observation: ObjectObservation, name: str) -> float:
        """How well the observation's size fits known object ``name``, in [0, 1].

        One-sided: larger than known is penalised within the tolerance
        (``size_tolerance_rel`` of the known size plus ``size_tolerance_m``); smaller
        only weakly (the known size itself is the tolerance), since a camera sees part
        of an object (its near side, what the robot's arm or a neighbour or the image
        edge leaves of it) but never more than it.
        """
        known = self._sizes[name]
        seen = _shape_key(observation.dimensions)
        tol = self.size_tolerance_rel * known + self.size_tolerance_m
        over = np.maximum(seen - known, 0.0) / tol
        under = np.maximum(known - seen, 0.0) / (known + self.size_tolerance_m)
        return float(np.exp(-0.5 * (np.sum(over ** 2) + np.sum(under ** 2))))

    def recognise(self, observation: ObjectObservation,
                  image: np.ndarray | None = None) -> Recognition:
        """The best-fitting known object, or ``"unknown"`` below ``min_confidence``
        (from the observation's colour and size: ``image`` is not needed)."""
        if not isinstance(observation, ObjectObservation):
            raise ConfigurationError(
                f"recognise needs an ObjectObservation, got {type(observation).__name__}")
        scores = {k.name: self.colour_score(observation, k.name)
                  * self.size_score(observation, k.name) for k in self.catalogue}
        best = max(scores, key=scores.__getitem__)
        confidence = scores[best]
        if confidence < self.min_confidence:
            return Recognition(UNKNOWN, float(1.0 - confidence), scores)
        return Recognition(best, float(confidence), scores)

    def label(self, observation: ObjectObservation) -> ObjectObservation:
        """The observation with its label and confidence filled in."""
        r = self.recognise(observation)
        return replace(observation, label=r.label, label_confidence=r.confidence)


def _shape_key(dimensions: np.ndarray) -> np.ndarray:
    """(larger horizontal, smaller horizontal, height) of (x, y, z) extents."""
    return np.array([max(dimensions[0], dimensions[1]), min(dimensions[0], dimensions[1]),
                     dimensions[2]], dtype=float)
