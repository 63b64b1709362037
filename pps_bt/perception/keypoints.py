"""2D human keypoints in a camera image: the detections the 3D lifting starts from.

A :class:`KeypointDetector` turns one :class:`~pps_bt.robot.CameraFrame` into one
:class:`Keypoints2D` per person it sees. A learned detector plugs in behind that protocol
later; until then :class:`ProjectedKeypoints` stands in: it is given where each person's
keypoints really are (plain data, from a simulator's ground truth or a motion-capture
file) and projects them into the image the way a detector would report them: with pixel
noise, occasional misses, confidences, keypoints hidden by something nearer (the robot's
own arm) reported with a low confidence, and keypoints out of the image dropped.

Keypoint names follow skeleton3D (thesis §3.2.2): :data:`KEYPOINT_NAMES`. A detector
sees wrists, not hands; the lifting extrapolates the hand along the forearm.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.robot.backend import CameraFrame

__all__ = [
    "KEYPOINT_NAMES",
    "Keypoints2D",
    "KeypointDetector",
    "PeopleTruth",
    "ProjectedKeypoints",
    "ProjectionNoise",
    "image_fault",
    "within_image",
]

KEYPOINT_NAMES: tuple[str, ...] = (
    "head",
    "shoulder_center",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
"""What a 2D detector reports (skeleton3D's keypoints; wrists where the OPC has hands)."""

PeopleTruth = Mapping[str, Mapping[str, npt.ArrayLike]]
"""person -> keypoint name -> (3,) position in the robot root frame [m]."""


@dataclass(frozen=True, eq=False)
class Keypoints2D:
    """The keypoints of one person in one image.

    Attributes:
        person: the detector's id of the person in this frame (a stand-in detector keeps
            it across frames; a learned one need not: the lifting tracks people by
            position).
        names: (K,) keypoint names (from :data:`KEYPOINT_NAMES`).
        uv: (K, 2) float pixel coordinates (u right, v down) [px]; read-only.
        confidence: (K,) float in [0, 1]; read-only.
        camera: the camera the image came from.
        time: when the image was taken [s].
    """

    person: str
    names: tuple[str, ...]
    uv: np.ndarray = field(repr=False)
    confidence: np.ndarray = field(repr=False)
    camera: str
    time: float

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        uv = np.asarray(self.uv, dtype=float).reshape(-1, 2) if len(names) == 0 else (
            np.asarray(self.uv, dtype=float))
        conf = np.asarray(self.confidence, dtype=float).reshape(-1)
        if uv.shape != (len(names), 2) or conf.shape != (len(names),):
            raise ConfigurationError(
                f"keypoints of {self.person!r}: {len(names)} names need uv ({len(names)}, 2) "
                f"and confidence ({len(names)},), got {uv.shape} and {conf.shape}")
        if len(set(names)) != len(names):
            raise ConfigurationError(f"keypoints of {self.person!r} name a keypoint twice: {names}")
        if not (np.isfinite(uv).all() and np.isfinite(conf).all()):
            raise ConfigurationError(
                f"keypoints of {self.person!r}: uv and confidence must be finite")
        if ((conf < 0) | (conf > 1)).any():
            raise ConfigurationError(
                f"keypoints of {self.person!r}: confidences must lie in [0, 1], got {conf}")
        if not np.isfinite(self.time):
            raise ConfigurationError(
                f"keypoints of {self.person!r}: time {self.time} is not finite")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "uv", readonly(uv))
        object.__setattr__(self, "confidence", readonly(conf))
        object.__setattr__(self, "time", float(self.time))

    def get(self, name: str) -> tuple[np.ndarray, float] | None:
        """``(uv (2,), confidence)`` of a keypoint, or None when it was not reported."""
        try:
            i = self.names.index(name)
        except ValueError:
            return None
        return self.uv[i], float(self.confidence[i])


@runtime_checkable
class KeypointDetector(Protocol):
    """Finds people's keypoints in an image.

    ``detect(frame)`` returns one :class:`Keypoints2D` per person seen (an empty list when
    nobody is, or the image is unusable: black, saturated). Malformed input raises
    :class:`~pps_bt.errors.ConfigurationError`.
    """

    def detect(self, frame: CameraFrame) -> list[Keypoints2D]: ...


def image_fault(image: np.ndarray) -> str | None:
    """Why an image cannot be used for detection: ``"black_frame"``, ``"saturated_frame"``,
    ``"flat_frame"`` (no contrast at all), or None when it looks like a picture.

    Args:
        image: (H, W, 3) uint8.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ConfigurationError(f"image must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    sample = img[::4, ::4]
    # under 1 % of the pixels lit (or unsaturated); not the mean: a lit partner in front
    # of a dark background (the sim's unlit arena) has a mean grey of 8-9
    if (sample.max(axis=2) > 8).mean() < 0.01:
        return "black_frame"
    if (sample.min(axis=2) < 247).mean() < 0.01:
        return "saturated_frame"
    if float(sample.std()) < 2.0:
        return "flat_frame"
    return None


@dataclass(frozen=True)
class ProjectionNoise:
    """How :class:`ProjectedKeypoints` degrades the true keypoints (a detector's errors).

    Attributes:
        pixel_sigma_px: standard deviation of the Gaussian pixel noise on u and v [px]
            (OpenPose-class detectors are within a few pixels at 320 x 240).
        miss_rate: probability that a visible keypoint is not reported at all.
        confidence_range: confidence of a visible keypoint, uniform in this range.
        occluded_confidence_range: confidence of a keypoint hidden behind something nearer
            (below the lifting's 0.7 threshold, so it is reported but not lifted).
        occlusion_margin_m: a keypoint is hidden when the depth at its pixel is nearer
            than the keypoint's own depth by more than this [m] (it must exceed the body's
            own thickness in front of the joint: ~0.1 m for the head).
        border_px: keypoints closer than this to the image edge are out of view [px].
    """

    pixel_sigma_px: float = 1.5
    miss_rate: float = 0.002
    confidence_range: tuple[float, float] = (0.8, 1.0)
    occluded_confidence_range: tuple[float, float] = (0.1, 0.5)
    occlusion_margin_m: float = 0.15
    border_px: float = 3.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.pixel_sigma_px) and self.pixel_sigma_px >= 0):
            raise ConfigurationError(f"pixel_sigma_px = {self.pixel_sigma_px} must be >= 0")
        if not 0.0 <= self.miss_rate <= 1.0:
            raise ConfigurationError(f"miss_rate = {self.miss_rate} must lie in [0, 1]")
        for name in ("confidence_range", "occluded_confidence_range"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi <= 1.0:
                raise ConfigurationError(f"{name} = {(lo, hi)} must satisfy 0 <= lo <= hi <= 1")
        if not self.occlusion_margin_m > 0 or not self.border_px >= 0:
            raise ConfigurationError("occlusion_margin_m must be > 0 and border_px >= 0")


class ProjectedKeypoints:
    """The stand-in detector: true 3D keypoints projected into the image with a detector's
    errors (:class:`ProjectionNoise`).

    The truth is plain data, ``person -> keypoint -> p_root (3,) [m]`` (:data:`PeopleTruth`):
    either a callable of the frame time given at construction (``truth=lambda t: ...``) or
    set before each frame with :meth:`set_truth`. Occlusion uses the frame's depth image
    when the frame carries one (``robot.camera(name, depth=True)``); without it nothing is
    judged hidden.

    Args:
        truth: ``time [s] -> PeopleTruth``, or None to use :meth:`set_truth`.
        noise: the detector's errors.
        seed: seed of the noise (same seed, same detections).
        names: the keypoints it reports (a subset of :data:`KEYPOINT_NAMES`).
    """

    def __init__(
        self,
        truth: Callable[[float], PeopleTruth] | None = None,
        noise: ProjectionNoise | None = None,
        seed: int = 0,
        names: Sequence[str] = KEYPOINT_NAMES,
    ) -> None:
        unknown = sorted(set(names) - set(KEYPOINT_NAMES))
        if unknown:
            raise ConfigurationError(f"unknown keypoints {unknown}; known: {list(KEYPOINT_NAMES)}")
        self._truth_fn = truth
        self._truth: PeopleTruth = {}
        self.noise = noise or ProjectionNoise()
        self.names = tuple(names)
        self._rng = np.random.default_rng(seed)

    def set_truth(self, people: PeopleTruth) -> None:
        """Where each person's keypoints are for the next frames (``person -> name -> p``)."""
        self._truth = {str(p): dict(kps) for p, kps in people.items()}

    def detect(self, frame: CameraFrame) -> list[Keypoints2D]:
        """The keypoints of every person of the truth who shows in ``frame``."""
        if not isinstance(frame, CameraFrame):
            raise ConfigurationError(f"detect needs a CameraFrame, got {type(frame).__name__}")
        if image_fault(frame.image) is not None:
            return []
        people = self._truth_fn(frame.time) if self._truth_fn is not None else self._truth
        h, w = frame.image.shape[:2]
        nz = self.noise
        out = []
        for person, keypoints in people.items():
            names = [n for n in self.names if n in keypoints]
            if not names:
                continue
            p = np.array([np.asarray(keypoints[n], dtype=float) for n in names])
            if p.shape != (len(names), 3) or not np.isfinite(p).all():
                raise ConfigurationError(
                    f"truth of {person!r}: every keypoint must be a finite (3,) point [m]")
            uv_true = frame.project(p)
            T = frame.T_root_camera
            z = (p - T[:3, 3]) @ T[:3, 2]  # depth along the optical axis [m]
            # Draw every random number for every keypoint so that the stream does not
            # depend on what is in view (same seed, same noise per keypoint and frame).
            noise = self._rng.normal(0.0, nz.pixel_sigma_px, size=(len(names), 2))
            miss = self._rng.random(len(names)) < nz.miss_rate
            conf = self._rng.uniform(*nz.confidence_range, size=len(names))
            conf_hidden = self._rng.uniform(*nz.occluded_confidence_range, size=len(names))
            uv = uv_true + noise
            inside = (
                np.isfinite(uv).all(axis=1)
                & (uv[:, 0] >= nz.border_px) & (uv[:, 0] <= w - 1 - nz.border_px)
                & (uv[:, 1] >= nz.border_px) & (uv[:, 1] <= h - 1 - nz.border_px)
            )
            keep = inside & ~miss
            if frame.depth is not None:
                for i in np.flatnonzero(keep):
                    u, v = int(round(uv_true[i, 0])), int(round(uv_true[i, 1]))
                    d = frame.depth[min(max(v, 0), h - 1), min(max(u, 0), w - 1)]
                    if np.isfinite(d) and d < z[i] - nz.occlusion_margin_m:
                        conf[i] = conf_hidden[i]
            if keep.any():
                idx = np.flatnonzero(keep)
                out.append(Keypoints2D(
                    person=str(person),
                    names=tuple(names[i] for i in idx),
                    uv=uv[idx],
                    confidence=conf[idx],
                    camera=frame.name,
                    time=frame.time,
                ))
        return out


def within_image(uv: np.ndarray, image_size: tuple[int, int] = (320, 240), margin_px: float = 0.0
                 ) -> np.ndarray:
    """Which of the points ``uv`` (..., 2) [px, pixel centres] lie inside an image of
    ``image_size`` (W, H) and at least ``margin_px`` from its edge (bool (...,))."""
    w, h = image_size
    edge = np.minimum.reduce([uv[..., 0] + 0.5, uv[..., 1] + 0.5, w - 0.5 - uv[..., 0],
                              h - 0.5 - uv[..., 1]])
    inside: np.ndarray = edge >= max(float(margin_px), 0.0)
    return inside
