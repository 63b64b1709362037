"""Human keypoints lifted from 2D to 3D, as skeleton3D does (thesis §3.2.2, DESIGN.md §3).

For each detected keypoint with a confidence of at least 0.7, the 3D point is the mean of
the valid depth points (:attr:`DepthMap.points_root`) in a 7 x 7 window around its pixel;
the hand is extrapolated from the wrist along the forearm; bone lengths are clamped
(shoulder centre-shoulder 0.15-0.30 m, nominal 0.25; shoulder-elbow 0.20-0.35 m, nominal
0.30); a per-joint median filter over time smooths each tracked person. People are
tracked by position, so two people in view stay two skeletons whatever the detector's ids.

Two refinements over the published recipe, both measured in ``pps-bt bench perception``:

* the window's points are gated around the median depth of the keypoint's own 3 x 3
  centre (``depth_band_m``), so a window straddling a silhouette does not average the
  person with the wall behind, nor take a nearer limb's depth for a joint behind it (a
  centre mostly without depth, as stereo leaves the background beside a nearer edge,
  gives no point);
* the depth surface lies in front of the joint (a head's centre is ~10 cm behind its
  face): the point is pushed back along the viewing ray by the body part's nominal
  radius (``surface_offset_m``), so that the output is the joint centre the PPS and the
  OPC expect.

:func:`lift` is the pure per-frame step; :class:`SkeletonLifter` adds tracking and the
median filter.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.keypoints import KeypointDetector, Keypoints2D
from pps_bt.robot.backend import CameraFrame

__all__ = [
    "BoneLimit",
    "SkeletonConfig",
    "Skeleton3D",
    "SkeletonLifter",
    "SkeletonSource",
    "KeypointSkeletons",
    "LiftResult",
    "lift",
    "clamp_bones",
]

# Body part -> the detector keypoint it is lifted from (hands are extrapolated from wrists).
_SOURCE_KEYPOINT: Mapping[str, str] = {
    "head": "head",
    "shoulder_center": "shoulder_center",
    "left_shoulder": "left_shoulder",
    "right_shoulder": "right_shoulder",
    "left_elbow": "left_elbow",
    "right_elbow": "right_elbow",
    "left_hand": "left_wrist",
    "right_hand": "right_wrist",
    "left_hip": "left_hip",
    "right_hip": "right_hip",
    "left_knee": "left_knee",
    "right_knee": "right_knee",
    "left_ankle": "left_ankle",
    "right_ankle": "right_ankle",
}

# Nominal distance [m] from the body surface the camera sees to the joint centre: half the
# limb's thickness at the joint, for an adult (anthropometric tables: head breadth
# ~0.15-0.20 m, upper chest ~0.2 m deep with the shoulder centre mid-way, upper arm ~0.09 m,
# forearm at the wrist ~0.06-0.08 m, the hip joint ~0.1 m behind the front of the pelvis).
_SURFACE_OFFSET_M: Mapping[str, float] = MappingProxyType({
    "head": 0.10,
    "shoulder_center": 0.09,
    "left_shoulder": 0.045,
    "right_shoulder": 0.045,
    "left_elbow": 0.045,
    "right_elbow": 0.045,
    "left_wrist": 0.038,
    "right_wrist": 0.038,
    "left_hip": 0.10,
    "right_hip": 0.10,
    "left_knee": 0.07,
    "right_knee": 0.07,
    "left_ankle": 0.05,
    "right_ankle": 0.05,
})


@dataclass(frozen=True)
class BoneLimit:
    """Allowed length of the bone parent -> child [m] (thesis §3.2.2).

    A bone outside ``[min_m, max_m]`` gets ``nominal_m`` along its measured direction;
    one beyond ``max_m * implausible_factor`` (a depth from the background) is not a bone
    at all: the child is dropped rather than invented.
    """

    parent: str
    child: str
    min_m: float
    max_m: float
    nominal_m: float
    implausible_factor: float = 2.0

    def __post_init__(self) -> None:
        if not 0.0 < self.min_m <= self.nominal_m <= self.max_m:
            raise ConfigurationError(
                f"bone {self.parent}-{self.child}: need 0 < min <= nominal <= max, got "
                f"{self.min_m}, {self.nominal_m}, {self.max_m}")
        if not self.implausible_factor > 1.0:
            raise ConfigurationError("implausible_factor must be > 1")


_BONES: tuple[BoneLimit, ...] = (
    BoneLimit("shoulder_center", "left_shoulder", 0.15, 0.30, 0.25),
    BoneLimit("shoulder_center", "right_shoulder", 0.15, 0.30, 0.25),
    BoneLimit("left_shoulder", "left_elbow", 0.20, 0.35, 0.30),
    BoneLimit("right_shoulder", "right_elbow", 0.20, 0.35, 0.30),
)


@dataclass(frozen=True)
class SkeletonConfig:
    """Settings of the 2D -> 3D lifting (defaults: skeleton3D's, thesis §3.2.2).

    Attributes:
        window_px: side of the square window of depth points averaged per keypoint [px].
        confidence_threshold: keypoints below this confidence are not lifted.
        min_valid_points: fewest valid depth points a window needs.
        centre_px: the keypoint's own ``centre_px`` x ``centre_px`` pixels must hold a
            valid depth point too, at least ``centre_valid_share`` of them, and the
            window's points are gated around their median depth (0: no such test, the
            window's median). Stereo leaves the background beside a nearer edge without
            depth (the right eye does not see it); a keypoint there (a hip just below a
            forearm across the belly) would otherwise take the nearer surface's depth
            from the rest of its window, or from the edge's pixel in its centre.
        centre_valid_share: share in [0, 1] of the centre's pixels that must have a
            depth (see ``centre_px``).
        depth_band_m: window points farther than this from the centre's (or the
            window's) median depth are left out of the mean [m].
        surface_offset_m: keypoint -> how far behind the seen surface the joint lies [m].
        hand_extrapolation: hand = wrist + k (wrist - elbow) (0.25: the hand's centre a
            quarter of the forearm beyond the wrist).
        bones: the clamped bone lengths, parents before children.
        median_window: samples per joint in the median filter (1: no filter).
        median_max_age_s: samples older than this are out of the filter [s].
        track_gate_m: a skeleton continues a track whose centroid is within this [m].
        track_max_age_s: a track unseen this long is dropped [s].
    """

    window_px: int = 7
    confidence_threshold: float = 0.7
    min_valid_points: int = 3
    centre_px: int = 3
    centre_valid_share: float = 0.5
    depth_band_m: float = 0.08
    surface_offset_m: Mapping[str, float] = field(default_factory=lambda: _SURFACE_OFFSET_M)
    hand_extrapolation: float = 0.25
    bones: tuple[BoneLimit, ...] = _BONES
    median_window: int = 3
    median_max_age_s: float = 0.2
    track_gate_m: float = 0.5
    track_max_age_s: float = 1.0

    def __post_init__(self) -> None:
        if self.window_px < 1 or self.window_px % 2 == 0:
            raise ConfigurationError(f"window_px = {self.window_px} must be odd and >= 1")
        if not 0.0 <= self.confidence_threshold <= 1.0:
            raise ConfigurationError(
                f"confidence_threshold = {self.confidence_threshold} must lie in [0, 1]")
        if self.centre_px < 0 or (self.centre_px and self.centre_px % 2 == 0):
            raise ConfigurationError(f"centre_px = {self.centre_px} must be 0 or odd")
        if not 0.0 <= self.centre_valid_share <= 1.0:
            raise ConfigurationError(
                f"centre_valid_share = {self.centre_valid_share} must lie in [0, 1]")
        if self.min_valid_points < 1 or self.median_window < 1:
            raise ConfigurationError("min_valid_points and median_window must be >= 1")
        for name in ("depth_band_m", "median_max_age_s", "track_gate_m", "track_max_age_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigurationError(f"{name} = {value} must be > 0")
        if not (np.isfinite(self.hand_extrapolation) and self.hand_extrapolation >= 0):
            raise ConfigurationError(
                f"hand_extrapolation = {self.hand_extrapolation} must be >= 0")
        object.__setattr__(self, "surface_offset_m",
                           MappingProxyType(dict(self.surface_offset_m)))


@dataclass(frozen=True, eq=False)
class Skeleton3D:
    """One person's body parts in 3D at one instant.

    Attributes:
        person: the track id (stable while the person stays in view).
        parts: body part (:data:`pps_bt.knowledge.BODY_PART_NAMES`) -> (p_root (3,) [m],
            read-only; confidence in [0, 1]). Only parts seen in this frame.
        time: when the images were taken [s].
        rejected: keypoint or part -> why it is not in ``parts`` (``"low_confidence"``,
            ``"no_depth"``, ``"bone_implausible"``, ...) or what was done to it
            (``"bone_clamped"``).
        source: what produced it (``"keypoints"``, ``"oracle"``).
    """

    person: str
    parts: Mapping[str, tuple[np.ndarray, float]]
    time: float
    rejected: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    source: str = "keypoints"

    def __post_init__(self) -> None:
        parts = {}
        for name, (p, c) in self.parts.items():
            arr = readonly(np.asarray(p, dtype=float))
            if arr.shape != (3,) or not np.isfinite(arr).all():
                raise ConfigurationError(
                    f"skeleton {self.person!r}: part {name!r} must be a finite (3,) point")
            if not 0.0 <= float(c) <= 1.0:
                raise ConfigurationError(
                    f"skeleton {self.person!r}: confidence of {name!r} = {c} not in [0, 1]")
            parts[str(name)] = (arr, float(c))
        if not np.isfinite(self.time):
            raise ConfigurationError(f"skeleton {self.person!r}: time {self.time} is not finite")
        object.__setattr__(self, "parts", MappingProxyType(parts))
        object.__setattr__(self, "rejected", MappingProxyType(dict(self.rejected)))
        object.__setattr__(self, "time", float(self.time))

    def centroid(self) -> np.ndarray | None:
        """Mean of the parts' positions [m] (None without parts)."""
        if not self.parts:
            return None
        return np.asarray(np.mean([p for p, _ in self.parts.values()], axis=0))


@dataclass(frozen=True)
class LiftResult:
    """What :func:`lift` made of one person's keypoints: parts and why others are missing."""

    parts: dict[str, tuple[np.ndarray, float]]
    rejected: dict[str, str]


def _window_point(uv: np.ndarray, depth: DepthMap, name: str,
                  config: SkeletonConfig) -> np.ndarray | str:
    """Mean surface point of the valid depth in the window at ``uv``, or why there is none."""
    h, w = depth.shape
    u, v = int(round(float(uv[0]))), int(round(float(uv[1])))
    if not (0 <= u < w and 0 <= v < h):
        return "out_of_view"
    r = config.window_px // 2
    sl = (slice(max(v - r, 0), min(v + r + 1, h)), slice(max(u - r, 0), min(u + r + 1, w)))
    ok = depth.valid[sl]
    if int(ok.sum()) < config.min_valid_points:
        return "no_depth"
    d = depth.depth_m[sl][ok].astype(float)
    c = config.centre_px // 2
    if config.centre_px:
        centre = (slice(max(v - c, 0), v + c + 1), slice(max(u - c, 0), u + c + 1))
        ok_c = depth.valid[centre]
        if float(ok_c.mean()) < config.centre_valid_share or not ok_c.any():
            return "no_depth"
        reference = float(np.median(depth.depth_m[centre][ok_c]))
    else:
        reference = float(np.median(d))
    pts = depth.points_root[sl][ok].astype(float)
    near = np.abs(d - reference) <= config.depth_band_m
    if int(near.sum()) < config.min_valid_points:
        return "no_depth"
    p_surface = pts[near].mean(axis=0)
    offset = float(config.surface_offset_m.get(name, 0.0))
    if offset > 0.0:
        ray = p_surface - depth.T_root_camera[:3, 3]
        p_surface = p_surface + offset * ray / float(np.linalg.norm(ray))
    return np.asarray(p_surface, dtype=float)


def clamp_bones(parts: dict[str, tuple[np.ndarray, float]], rejected: dict[str, str],
                bones: Sequence[BoneLimit]) -> None:
    """Clamp the bone lengths of ``parts`` in place (parents first); an implausible bone
    drops its child, recorded in ``rejected``."""
    for bone in bones:
        if bone.parent not in parts or bone.child not in parts:
            continue
        p_parent = parts[bone.parent][0]
        p_child, conf = parts[bone.child]
        d = p_child - p_parent
        length = float(np.linalg.norm(d))
        if length > bone.max_m * bone.implausible_factor or length < 1e-6:
            del parts[bone.child]
            rejected[bone.child] = "bone_implausible"
        elif not bone.min_m <= length <= bone.max_m:
            parts[bone.child] = (p_parent + bone.nominal_m * d / length, conf)
            rejected[bone.child] = "bone_clamped"


def lift(keypoints: Keypoints2D, depth: DepthMap,
         config: SkeletonConfig | None = None) -> LiftResult:
    """One person's 2D keypoints to 3D body parts, on one depth map (no filtering).

    Args:
        keypoints: the person's detections in the image ``depth`` belongs to.
        depth: the depth map of that image.
        config: lifting settings (defaults: skeleton3D's).

    Raises:
        ConfigurationError: the keypoints come from another camera than the map.
    """
    cfg = config or SkeletonConfig()
    if keypoints.camera != depth.camera:
        raise ConfigurationError(
            f"keypoints of camera {keypoints.camera!r} cannot be lifted on the depth map of "
            f"{depth.camera!r}: give the depth map of the image they were detected in")
    lifted: dict[str, tuple[np.ndarray, float]] = {}
    rejected: dict[str, str] = {}
    for name, uv, conf in zip(keypoints.names, keypoints.uv, keypoints.confidence, strict=True):
        if conf < cfg.confidence_threshold:
            rejected[name] = "low_confidence"
            continue
        point = _window_point(uv, depth, name, cfg)
        if isinstance(point, str):
            rejected[name] = point
            continue
        lifted[name] = (point, float(conf))
    parts: dict[str, tuple[np.ndarray, float]] = {}
    for part, source in _SOURCE_KEYPOINT.items():
        if source in lifted and part != source:  # a hand, from its wrist
            side = part.split("_", 1)[0]
            wrist, c_wrist = lifted[source]
            elbow = lifted.get(f"{side}_elbow")
            if elbow is None:
                parts[part] = (wrist, c_wrist)
                rejected[part] = "hand_at_wrist"
            else:
                hand = wrist + cfg.hand_extrapolation * (wrist - elbow[0])
                parts[part] = (hand, min(c_wrist, elbow[1]))
        elif source in lifted:
            parts[part] = lifted[source]
    clamp_bones(parts, rejected, cfg.bones)
    return LiftResult(parts, rejected)


class _Track:
    def __init__(self, track_id: str, window: int) -> None:
        self.id = track_id
        self.centroid = np.zeros(3)
        self.last_seen = -np.inf
        self.history: dict[str, deque[tuple[float, np.ndarray]]] = {}
        self.window = window

    def distance(self, parts: Mapping[str, tuple[np.ndarray, float]],
                 centroid: np.ndarray) -> float:
        """How far a new skeleton is from this track [m]: the median distance of the parts
        both have (robust to one bad part), else the distance of the centroids."""
        common = [n for n in parts if n in self.history and self.history[n]]
        if not common:
            return float(np.linalg.norm(centroid - self.centroid))
        return float(np.median([np.linalg.norm(parts[n][0] - self.history[n][-1][1])
                                for n in common]))

    def filtered(self, parts: Mapping[str, tuple[np.ndarray, float]], t: float,
                 max_age: float) -> dict[str, tuple[np.ndarray, float]]:
        out = {}
        for name, (p, c) in parts.items():
            hist = self.history.setdefault(name, deque(maxlen=self.window))
            while hist and hist[0][0] < t - max_age:
                hist.popleft()
            hist.append((t, p))
            out[name] = (np.median(np.array([q for _, q in hist]), axis=0), c)
        return out


class SkeletonLifter:
    """2D keypoints of every person in a frame -> tracked, filtered :class:`Skeleton3D`.

    ``process(detections, depth)`` lifts each detection (:func:`lift`), gives it the
    nearest track within ``track_gate_m`` (median distance of the parts both have; one
    detection per track, so two people are never merged), and runs each track's per-joint
    median filter. A track unseen for ``track_max_age_s`` is dropped: a person who comes
    back gets a new id.
    """

    def __init__(self, config: SkeletonConfig | None = None) -> None:
        self.config = config or SkeletonConfig()
        self._tracks: dict[str, _Track] = {}
        self._next_id = 1

    @property
    def track_ids(self) -> tuple[str, ...]:
        """The live tracks."""
        return tuple(self._tracks)

    def reset(self) -> None:
        """Forget every track."""
        self._tracks.clear()

    def process(self, detections: Sequence[Keypoints2D], depth: DepthMap) -> list[Skeleton3D]:
        """The skeletons of one frame (people with no part lifted are left out).

        Args:
            detections: the detector's keypoints of the image ``depth`` belongs to.
            depth: that image's depth map (time: the image's).
        """
        cfg = self.config
        t = depth.time
        for track_id in [k for k, tr in self._tracks.items()
                         if t - tr.last_seen > cfg.track_max_age_s]:
            del self._tracks[track_id]
        lifted = []
        for kp in detections:
            result = lift(kp, depth, cfg)
            if result.parts:
                centroid = np.mean([p for p, _ in result.parts.values()], axis=0)
                lifted.append((kp, result, centroid))
        # Greedy one-to-one association, nearest pairs first.
        pairs = sorted(
            (tr.distance(result.parts, c), i, tid)
            for i, (_, result, c) in enumerate(lifted)
            for tid, tr in self._tracks.items()
        )
        assigned: dict[int, str] = {}
        used: set[str] = set()
        for dist, i, tid in pairs:
            if dist > cfg.track_gate_m or i in assigned or tid in used:
                continue
            assigned[i] = tid
            used.add(tid)
        out = []
        for i, (_, result, centroid) in enumerate(lifted):
            found = assigned.get(i)
            if found is not None:
                tid = found
            else:
                tid = f"person_{self._next_id}"
                self._next_id += 1
                self._tracks[tid] = _Track(tid, cfg.median_window)
            track = self._tracks[tid]
            track.centroid, track.last_seen = centroid, t
            parts = track.filtered(result.parts, t, cfg.median_max_age_s)
            out.append(Skeleton3D(tid, parts, t, result.rejected, "keypoints"))
        return out


@runtime_checkable
class SkeletonSource(Protocol):
    """Anything that gives the people of one frame as :class:`Skeleton3D` tracks.

    ``process(frame, depth)`` gets the image the people are looked for in and its depth
    map (None when the node runs without a depth source) and returns the skeletons of
    that instant; nobody in view is an empty list, never an exception.
    :class:`KeypointSkeletons` (detector + lifting) and
    :class:`pps_bt.perception.oracle.OracleSkeletons` implement it.
    """

    def process(self, frame: CameraFrame, depth: DepthMap | None) -> list[Skeleton3D]: ...


class KeypointSkeletons:
    """The vision path: a 2D :class:`KeypointDetector` followed by a :class:`SkeletonLifter`.

    Without a detector it runs the learned one the package ships
    (:class:`~pps_bt.perception.learned.detector.LearnedKeypoints`); the stand-in
    :class:`~pps_bt.perception.keypoints.ProjectedKeypoints` is the oracle baseline.

    Attributes:
        last_keypoints: the detections of the latest frame (for drawing and debugging).
    """

    def __init__(self, detector: KeypointDetector | None = None,
                 lifter: SkeletonLifter | None = None) -> None:
        if detector is None:  # the shipped network (pps_bt.perception.learned)
            from pps_bt.perception.learned.detector import LearnedKeypoints

            detector = LearnedKeypoints()
        self.detector: KeypointDetector = detector
        self.lifter = lifter or SkeletonLifter()
        self.last_keypoints: list[Keypoints2D] = []

    def process(self, frame: CameraFrame, depth: DepthMap | None) -> list[Skeleton3D]:
        """Detect in ``frame`` and lift on ``depth`` (no depth: nobody can be lifted)."""
        self.last_keypoints = self.detector.detect(frame)
        if depth is None:
            return []
        if depth.shape != frame.image.shape[:2]:
            raise ConfigurationError(
                f"depth map {depth.shape} does not match the image {frame.image.shape[:2]} "
                f"of {frame.name!r}")
        return self.lifter.process(self.last_keypoints, depth)
