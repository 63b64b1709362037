"""A depth camera: the renderer's depth with the noise and dropouts of a real sensor.

:class:`DepthCamera` is a :class:`~pps_bt.perception.depth_map.DepthSource` for robots
with an RGB-D camera registered to the left eye: it reads ``left.depth`` (the frame must
be taken with ``robot.camera("left_eye", depth=True)``) and ignores ``right`` except to
check that it is a frame of the same instant. The sensor model, per pixel of depth z:

* Gaussian noise of standard deviation ``sigma_1m_m * z**2`` (the error of a
  triangulating sensor grows with the square of the range; 3 mm at 1 m, 12 mm at 2 m);
* dropouts outside ``[min_range_m, max_range_m]``, on depth edges (a neighbour within
  one pixel more than ``edge_jump_m`` away: mixed pixels) with ``edge_dropout``
  probability, on dark pixels (grey below ``dark_level``: no returned light) with
  ``dark_dropout``, and anywhere with ``random_dropout``.

The noise is drawn from ``(seed, frame time)``, so the same seed gives the same map for
the same frame whatever was processed before. Black or saturated frames give an empty
map, as a real sensor's exposure failure would.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pps_bt.errors import ConfigurationError
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.stereo import check_pair, unexposed
from pps_bt.robot.backend import CameraFrame

__all__ = ["DepthCameraConfig", "DepthCamera"]


@dataclass(frozen=True)
class DepthCameraConfig:
    """The sensor model of :class:`DepthCamera` (see the module docstring).

    Attributes:
        sigma_1m_m: noise standard deviation at 1 m [m] (scales with z^2).
        min_range_m, max_range_m: the sensor's range [m].
        edge_jump_m: depth step to a neighbour that makes a pixel an edge pixel [m].
        edge_dropout, dark_dropout, random_dropout: dropout probabilities in [0, 1].
        dark_level: grey level below which a pixel is dark.
        bright_level: a frame with under 1 % of its pixels below this is saturated (and
            above ``dark_level``: black): no depth at all
            (:func:`~pps_bt.perception.stereo.unexposed`).
        max_dt_s: largest time between the left and right frames [s].
        seed: seed of the noise.
    """

    sigma_1m_m: float = 0.003
    min_range_m: float = 0.2
    max_range_m: float = 4.0
    edge_jump_m: float = 0.05
    edge_dropout: float = 0.8
    dark_dropout: float = 0.7
    random_dropout: float = 0.01
    dark_level: float = 15.0
    bright_level: float = 247.0
    max_dt_s: float = 1e-3
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.sigma_1m_m >= 0 and 0 <= self.min_range_m < self.max_range_m):
            raise ConfigurationError(
                f"sigma_1m_m {self.sigma_1m_m} must be >= 0 and 0 <= min_range_m "
                f"{self.min_range_m} < max_range_m {self.max_range_m}")
        for name in ("edge_dropout", "dark_dropout", "random_dropout"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ConfigurationError(f"{name} {p} must lie in [0, 1]")


class DepthCamera:
    """Depth of the left eye from its registered depth image (see the module docstring).

    Args:
        config: the sensor model and its seed.
    """

    source = "rgbd"

    def __init__(self, config: DepthCameraConfig | None = None) -> None:
        self.config = config or DepthCameraConfig()

    def process(self, left: CameraFrame, right: CameraFrame) -> DepthMap:
        """The noisy depth map of ``left`` (see the module docstring)."""
        c = self.config
        check_pair(left, right, c.max_dt_s)
        if left.depth is None:
            raise ConfigurationError(
                f"{left.name!r} has no depth image: take it with "
                f"robot.camera({left.name!r}, depth=True)")
        z = np.array(left.depth, dtype=np.float32)
        h, w = z.shape
        grey = cv2.cvtColor(np.ascontiguousarray(left.image), cv2.COLOR_RGB2GRAY)
        if unexposed(grey, c.dark_level, c.bright_level):
            return DepthMap.from_depth(left, np.full((h, w), np.nan), np.zeros((h, w), bool),
                                       self.source)
        rng = np.random.default_rng([c.seed, int(round(left.time * 1e6))])
        ok = np.isfinite(z) & (z >= c.min_range_m) & (z <= c.max_range_m)
        k = np.ones((3, 3), np.uint8)
        zf = np.where(np.isfinite(z), z, np.float32(1e3))
        jump = np.maximum(cv2.dilate(zf, k) - zf, zf - cv2.erode(zf, k)) > c.edge_jump_m
        u = rng.random((3, h, w), dtype=np.float32)
        ok &= ~(jump & (u[0] < c.edge_dropout))
        ok &= ~((grey < c.dark_level) & (u[1] < c.dark_dropout))
        ok &= u[2] >= c.random_dropout
        noise = rng.standard_normal((h, w), dtype=np.float32) * np.float32(c.sigma_1m_m)
        noisy = np.where(ok, z + noise * z * z, np.nan)
        return DepthMap.from_depth(left, noisy, ok, self.source)
