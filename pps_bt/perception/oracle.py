"""The oracle source: ground truth with configurable noise, delay and dropout.

It gives the same outputs as the vision path, through the same interfaces, so that
everything after it cannot tell them apart:

* :class:`OracleSkeletons` is a :class:`~pps_bt.perception.skeleton.SkeletonSource`: the
  true body parts (plain data, ``person -> part -> p_root``; a simulator's ground truth
  in experiments) as :class:`~pps_bt.perception.skeleton.Skeleton3D`, with Gaussian noise,
  a delay and per-part dropout. It is the baseline every perception error is measured
  against, and the fast mode for campaigns that do not test perception (no rendering
  needed at all).
* :class:`RendererDepth` is a :class:`~pps_bt.perception.depth_map.DepthSource`: the
  camera's own depth image (a simulator's depth buffer) as a :class:`DepthMap`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pps_bt.errors import ConfigurationError
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.skeleton import Skeleton3D
from pps_bt.robot.backend import CameraFrame

__all__ = ["OracleConfig", "OracleSkeletons", "RendererDepth", "PartsTruth"]

PartsTruth = Mapping[str, Mapping[str, npt.ArrayLike]]
"""person -> body part (:data:`pps_bt.knowledge.BODY_PART_NAMES`) -> (3,) p_root [m]."""


class RendererDepth:
    """The depth image that comes with the left frame, as a :class:`DepthMap`.

    Pixels without a return (beyond ``max_range_m``, non-finite, <= 0) are invalid.
    The frame must carry depth: ``robot.camera(name, depth=True)``.
    """

    def __init__(self, max_range_m: float = 10.0, source: str = "oracle") -> None:
        if not max_range_m > 0:
            raise ConfigurationError(f"max_range_m = {max_range_m} must be > 0 [m]")
        self.max_range_m = float(max_range_m)
        self.source = source

    def process(self, left: CameraFrame, right: CameraFrame | None = None) -> DepthMap:
        """The depth map of ``left`` (``right`` is not used)."""
        if left.depth is None:
            raise ConfigurationError(
                f"frame of {left.name!r} carries no depth; ask the backend for "
                f"camera({left.name!r}, depth=True)")
        d = left.depth
        return DepthMap.from_depth(left, d, np.isfinite(d) & (d > 0) & (d < self.max_range_m),
                                   self.source)


@dataclass(frozen=True)
class OracleConfig:
    """How the oracle degrades the truth.

    Attributes:
        noise_m: standard deviation of the Gaussian noise on each coordinate [m].
        delay_s: the output at time t is the truth at t - delay_s [s].
        dropout: probability that a part is missing from a frame.
        frame_dropout: probability that a whole frame is missing (nobody reported).
        confidence: the confidence every reported part carries.
        seed: seed of the noise and dropouts.
    """

    noise_m: float = 0.0
    delay_s: float = 0.0
    dropout: float = 0.0
    frame_dropout: float = 0.0
    confidence: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.noise_m) and self.noise_m >= 0):
            raise ConfigurationError(f"noise_m = {self.noise_m} must be >= 0 [m]")
        if not (np.isfinite(self.delay_s) and self.delay_s >= 0):
            raise ConfigurationError(f"delay_s = {self.delay_s} must be >= 0 [s]")
        for name in ("dropout", "frame_dropout", "confidence"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigurationError(f"{name} = {value} must lie in [0, 1]")


class OracleSkeletons:
    """True body parts as :class:`Skeleton3D`, degraded by an :class:`OracleConfig`.

    The truth is either a callable ``time [s] -> PartsTruth`` (it is asked for the
    delayed time, so a simulator's ``parts(t)`` gives an exact delay) or pushed with
    :meth:`set_truth` (kept in a short buffer, from which the delayed sample is taken).
    Person names of the truth are the track ids.

    Args:
        truth: ``time -> person -> part -> p_root``, or None to use :meth:`set_truth`.
        config: noise, delay, dropout.
        camera: when given, only parts in front of this camera and inside its image
            (``frame.project``) are reported, as a camera would; None reports them all.
    """

    def __init__(self, truth: Callable[[float], PartsTruth] | None = None,
                 config: OracleConfig | None = None, camera: str | None = None) -> None:
        self.config = config or OracleConfig()
        self._truth_fn = truth
        self._buffer: deque[tuple[float, PartsTruth]] = deque(maxlen=256)
        self.camera = camera
        self._rng = np.random.default_rng(self.config.seed)

    def set_truth(self, people: PartsTruth, time: float) -> None:
        """The truth at ``time`` [s] (times must not go backwards)."""
        if self._buffer and time < self._buffer[-1][0]:
            raise ConfigurationError(
                f"set_truth at t = {time} s is before the last one ({self._buffer[-1][0]} s)")
        self._buffer.append((float(time), {str(p): dict(v) for p, v in people.items()}))

    def _truth_at(self, t: float) -> PartsTruth:
        if self._truth_fn is not None:
            return self._truth_fn(t)
        best: PartsTruth = {}
        for when, people in self._buffer:
            if when <= t + 1e-9:
                best = people
        return best

    def skeletons(self, time: float, frame: CameraFrame | None = None) -> list[Skeleton3D]:
        """The oracle's skeletons at ``time`` [s] (``frame`` limits them to its view)."""
        cfg = self.config
        if self._rng.random() < cfg.frame_dropout:
            return []
        people = self._truth_at(time - cfg.delay_s)
        out = []
        for person, parts in people.items():
            names = sorted(parts)
            if not names:
                continue
            p = np.array([np.asarray(parts[n], dtype=float) for n in names])
            if p.shape != (len(names), 3) or not np.isfinite(p).all():
                raise ConfigurationError(
                    f"truth of {person!r}: every part must be a finite (3,) point [m]")
            p = p + self._rng.normal(0.0, cfg.noise_m, size=p.shape)
            dropped = self._rng.random(len(names)) < cfg.dropout
            inside = np.ones(len(names), dtype=bool)
            if frame is not None:
                uv = frame.project(p)
                h, w = frame.image.shape[:2]
                inside = (np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] < w)
                          & (uv[:, 1] >= 0) & (uv[:, 1] < h))
            keep = inside & ~dropped
            rejected = {n: "out_of_view" if not inside[i] else "dropout"
                        for i, n in enumerate(names) if not keep[i]}
            kept = {n: (p[i], cfg.confidence) for i, n in enumerate(names) if keep[i]}
            if kept:
                out.append(Skeleton3D(str(person), kept, time, rejected, "oracle"))
        return out

    def process(self, frame: CameraFrame, depth: DepthMap | None = None) -> list[Skeleton3D]:
        """:class:`SkeletonSource` call: the skeletons at the frame's time."""
        view = frame if self.camera is not None and frame.name == self.camera else None
        return self.skeletons(frame.time, view)
