"""What every depth source gives perception: a depth image and its points in the root frame.

Stereo matching on the two eye cameras, a depth camera (the renderer's depth with a noise
and dropout model) and the oracle all answer with a :class:`DepthMap` for one camera,
so the stages after them (keypoint lifting, object extraction) do not know which one ran.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.robot.backend import CameraFrame

__all__ = ["DepthMap", "DepthSource"]


@dataclass(frozen=True)
class DepthMap:
    """Depth of one camera image and the 3D point of every valid pixel.

    Attributes:
        camera: the camera the map belongs to (``"left_eye"``, ...); pixel (u, v) of the
            map is pixel (u, v) of that camera's image.
        depth_m: (H, W) float32 distance along the camera's optical axis [m]; NaN where
            no depth is known.
        valid: (H, W) bool, True where ``depth_m`` is known.
        points_root: (H, W, 3) float32 position of each pixel's point in the robot root
            frame [m]; NaN where not valid.
        K: (3, 3) intrinsics of the camera [px].
        T_root_camera: (4, 4) pose of the camera (OpenCV convention: z along the optical
            axis, x right, y down) in the robot root frame [m].
        time: when the images were taken [s].
        source: what produced it (``"stereo"``, ``"rgbd"``, ``"oracle"``).
    """

    camera: str
    depth_m: np.ndarray = field(repr=False)
    valid: np.ndarray = field(repr=False)
    points_root: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    T_root_camera: np.ndarray = field(repr=False)
    time: float
    source: str

    def __post_init__(self) -> None:
        depth = readonly(self.depth_m, np.float32)
        valid = readonly(self.valid, bool)
        points = readonly(self.points_root, np.float32)
        if depth.ndim != 2 or valid.shape != depth.shape or points.shape != (*depth.shape, 3):
            raise ConfigurationError(
                f"depth map of {self.camera!r}: depth (H, W), valid (H, W) and points "
                f"(H, W, 3) must agree, got {depth.shape}, {valid.shape}, {points.shape}")
        K, T = readonly(self.K), readonly(self.T_root_camera)
        if K.shape != (3, 3) or T.shape != (4, 4) or not (
                np.isfinite(K).all() and np.isfinite(T).all()):
            raise ConfigurationError(
                f"depth map of {self.camera!r}: K must be a finite (3, 3) matrix and "
                "T_root_camera a finite (4, 4) pose")
        if not np.isfinite(self.time):
            raise ConfigurationError(
                f"depth map of {self.camera!r}: time {self.time} is not finite")
        object.__setattr__(self, "depth_m", depth)
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "points_root", points)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "T_root_camera", T)
        object.__setattr__(self, "time", float(self.time))

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the map [px]."""
        h, w = self.depth_m.shape
        return int(h), int(w)

    @classmethod
    def from_depth(cls, camera: CameraFrame, depth_m: np.ndarray, valid: np.ndarray,
                   source: str) -> DepthMap:
        """The map of ``depth_m`` (H, W) [m] seen by ``camera``, its points back-projected
        through the camera's K and pose (pixel centres at integer (u, v))."""
        depth = np.asarray(depth_m, dtype=np.float32)
        if depth.ndim != 2:
            raise ConfigurationError(f"depth of {camera.name!r} must be (H, W), got {depth.shape}")
        ok = np.asarray(valid, dtype=bool) & np.isfinite(depth) & (depth > 0)
        K = np.asarray(camera.K, dtype=float)
        z = np.where(ok, depth, np.float32(np.nan)).astype(np.float32, copy=False)
        T = np.asarray(camera.T_root_camera, dtype=float)
        # p_root = R (z · ray) + t, with the rays of the pixels in the root frame
        rays = _rays(depth.shape, K.tobytes()) @ T[:3, :3].T.astype(np.float32)
        points = rays * z[..., None] + T[:3, 3].astype(np.float32)
        return cls(camera.name, z, ok, points, K, T, camera.time, source)


@functools.lru_cache(maxsize=8)
def _rays(shape: tuple[int, int], K_bytes: bytes) -> np.ndarray:
    """(H, W, 3) float32 ``((u - cx) / fx, (v - cy) / fy, 1)`` of every pixel: the point at
    depth z along the optical axis is ``z`` times it (camera frame); built once per K."""
    K = np.frombuffer(K_bytes, dtype=float).reshape(3, 3)
    h, w = shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    out = rays.astype(np.float32)
    out.setflags(write=False)
    return out


@runtime_checkable
class DepthSource(Protocol):
    """Anything that turns the robot's camera frames into a :class:`DepthMap`.

    ``process(left, right)`` gets the two eye frames of one instant (a depth camera's
    source reads ``left.depth`` and may ignore ``right``) and returns the depth map of the
    left eye. Expected failures (a black frame, no texture) give a map with few or no
    valid pixels, never an exception; malformed input raises ``ConfigurationError``.
    """

    def process(self, left: CameraFrame, right: CameraFrame) -> DepthMap: ...
