"""Depth from the two eye cameras: rectification, semi-global matching, back to the left eye.

:class:`StereoDepth` is a :class:`~pps_bt.perception.depth_map.DepthSource`. Per pair of
frames of one instant:

1. **Rectification** from the eyes' own intrinsics and poses (``K``, ``T_root_camera`` of
   each :class:`~pps_bt.robot.CameraFrame`): ``cv2.stereoRectify`` on the right eye's pose
   relative to the left one. The maps are cached and recomputed only when that relative
   pose or an intrinsic matrix changes (a vergence movement, another camera), not when
   the neck carries both eyes together.
2. **Semi-global matching** (``cv2.StereoSGBM``) of the rectified grey images, with its
   left-right consistency check (``disp12MaxDiff``) and uniqueness ratio; disparities
   below :attr:`StereoConfig.min_disparity_px` (too far to trust), speckles, pixels with
   too little texture in the matching window and image borders are invalid.
3. **Depth** ``z = f B / d`` in the rectified left camera, taken back to the left eye's
   own pixel grid (nearest rectified pixel, so depth never mixes across an edge) and
   along its own optical axis, then the points in the root frame by the left eye's pose.

Frames that cannot give depth (black, saturated, without texture) give a map with no
valid pixel; frames that are not a pair (different sizes, instants or the same camera)
raise :class:`~pps_bt.errors.ConfigurationError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pps_bt.errors import ConfigurationError
from pps_bt.perception.depth_map import DepthMap
from pps_bt.robot.backend import CameraFrame

__all__ = ["StereoConfig", "StereoDepth", "check_pair", "unexposed"]


@dataclass(frozen=True)
class StereoConfig:
    """Settings of :class:`StereoDepth`.

    Attributes:
        num_disparities: disparity search range [px], a multiple of 16; with the iCub's
            eyes (f = 257 px, B = 68 mm) 64 px reach down to 0.27 m.
        block_size: SGBM matching window [px] (odd).
        min_disparity_px: smallest disparity kept [px] (17.5 px m / d: 3.5 px is 5 m).
        uniqueness_pct: SGBM uniqueness ratio [%]: the best match must beat the second
            by this margin.
        lr_max_diff_px: left-right consistency tolerance [px].
        min_texture: least mean absolute horizontal grey gradient over the matching
            window [grey levels / px] for a pixel to be matched; darker pixels than
            ``dark_level`` are not matched either.
        edge_jump_px: a pixel whose matching window holds a disparity larger than its own
            by more than this [px] is dropped (the background beside a nearer edge).
        max_photo_diff: a pixel whose 3 x 3 neighbourhood differs in colour from the
            right-eye pixels its disparity points to by more than this on average [levels,
            largest channel] is dropped (background pixels given a nearer edge's
            disparity); None: no check.
        max_dt_s: largest time between the two frames of a pair [s].
        dark_level, bright_level: a frame with under 1 % of its pixels above / below
            these is black / saturated: no depth (:func:`unexposed`).
    """

    num_disparities: int = 64
    block_size: int = 5
    min_disparity_px: float = 3.5
    uniqueness_pct: int = 15
    lr_max_diff_px: int = 1
    min_texture: float = 1.5
    edge_jump_px: float = 2.0
    max_photo_diff: float | None = 12.0
    max_dt_s: float = 1e-3
    dark_level: float = 8.0
    bright_level: float = 247.0

    def __post_init__(self) -> None:
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ConfigurationError(
                f"num_disparities {self.num_disparities} must be a positive multiple of 16")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ConfigurationError(f"block_size {self.block_size} must be odd and >= 1")
        if not (0 < self.min_disparity_px < self.num_disparities):
            raise ConfigurationError(
                f"min_disparity_px {self.min_disparity_px} must lie in (0, num_disparities)")
        if self.max_dt_s < 0:
            raise ConfigurationError(f"max_dt_s {self.max_dt_s} must be >= 0")


def check_pair(left: CameraFrame, right: CameraFrame, max_dt_s: float) -> None:
    """Raise :class:`ConfigurationError` unless ``left`` and ``right`` are two cameras'
    frames of the same size taken within ``max_dt_s`` [s] of each other."""
    for frame, what in ((left, "left"), (right, "right")):
        if not isinstance(frame, CameraFrame):
            raise ConfigurationError(
                f"the {what} frame must be a CameraFrame (robot.camera(name)), got "
                f"{type(frame).__name__}")
    if left.image.shape != right.image.shape:
        raise ConfigurationError(
            f"left {left.name!r} {left.image.shape} and right {right.name!r} "
            f"{right.image.shape} images differ in size")
    if abs(left.time - right.time) > max_dt_s:
        raise ConfigurationError(
            f"left {left.name!r} at {left.time:.4f} s and right {right.name!r} at "
            f"{right.time:.4f} s are not frames of one instant (max {max_dt_s} s apart)")


def unexposed(grey: np.ndarray, dark_level: float, bright_level: float) -> bool:
    """True when a grey image (H, W) uint8 can give no depth: under 1 % of its pixels
    brighter than ``dark_level`` (black) or darker than ``bright_level`` (saturated).

    A dark background around a lit partner is not black, so the frame mean is no test
    (a partner 1.8 m away in front of the sim's unlit arena has a mean grey of 9).
    """
    sample = grey[::2, ::2]
    return bool((sample > dark_level).mean() < 0.01 or (sample < bright_level).mean() < 0.01)


def _relative(left: CameraFrame, right: CameraFrame) -> np.ndarray:
    """T_right_left (4, 4): points of the left camera frame in the right one."""
    T: np.ndarray = np.linalg.inv(right.T_root_camera) @ left.T_root_camera
    return T


@dataclass(frozen=True)
class _Rectification:
    K_left: np.ndarray
    K_right: np.ndarray
    T_right_left: np.ndarray
    maps_left: tuple[np.ndarray, np.ndarray]
    maps_right: tuple[np.ndarray, np.ndarray]
    back_x: np.ndarray  # (H, W) rectified column of each left-eye pixel
    back_y: np.ndarray
    back_scale: np.ndarray  # (H, W) z_left / z_rect of each left-eye pixel's ray
    fB: float  # rectified focal length x baseline [px m]

    def matches(self, left: CameraFrame, right: CameraFrame) -> bool:
        T = _relative(left, right)
        return bool(
            np.allclose(self.K_left, left.K, rtol=0, atol=1e-9)
            and np.allclose(self.K_right, right.K, rtol=0, atol=1e-9)
            and np.allclose(self.T_right_left[:3, :3], T[:3, :3], rtol=0, atol=1e-7)
            and np.allclose(self.T_right_left[:3, 3], T[:3, 3], rtol=0, atol=1e-7)
        )


def _rectify(left: CameraFrame, right: CameraFrame) -> _Rectification:
    h, w = left.image.shape[:2]
    T = _relative(left, right)
    R, t = T[:3, :3], T[:3, 3]
    baseline = float(np.linalg.norm(t))
    if baseline < 1e-4:
        raise ConfigurationError(
            f"cameras {left.name!r} and {right.name!r} are {baseline * 1e3:.3f} mm apart: "
            "no stereo baseline")
    if t[0] > 0:
        raise ConfigurationError(
            f"{right.name!r} is not to the right of {left.name!r} (x of the left camera in "
            f"the right one is {t[0]:+.3f} m, it must be negative): swap the frames")
    zero = np.zeros(5)
    R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(
        left.K, zero, right.K, zero, (w, h), np.ascontiguousarray(R), t.reshape(3, 1).copy(),
        flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    maps_l = cv2.initUndistortRectifyMap(left.K, zero, R1, P1, (w, h), cv2.CV_32FC1)
    maps_r = cv2.initUndistortRectifyMap(right.K, zero, R2, P2, (w, h), cv2.CV_32FC1)
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(left.K).T  # z = 1
    r_rect = rays @ R1.T
    uvw = r_rect @ P1[:, :3].T
    back_x = (uvw[..., 0] / uvw[..., 2]).astype(np.float32)
    back_y = (uvw[..., 1] / uvw[..., 2]).astype(np.float32)
    fB = float(-P2[0, 3])  # P2[0, 3] = -f_rect * B
    return _Rectification(
        left.K.copy(), right.K.copy(), T, maps_l, maps_r, back_x, back_y,
        (1.0 / r_rect[..., 2]).astype(np.float32), fB)


class StereoDepth:
    """Stereo depth of the left eye from both eyes (see the module docstring).

    Args:
        config: matcher and validity settings.
    """

    source = "stereo"

    def __init__(self, config: StereoConfig | None = None) -> None:
        self.config = config or StereoConfig()
        c = self.config
        self._sgbm = cv2.StereoSGBM.create(
            minDisparity=0,
            numDisparities=c.num_disparities,
            blockSize=c.block_size,
            P1=8 * c.block_size**2,
            P2=32 * c.block_size**2,
            disp12MaxDiff=c.lr_max_diff_px,
            uniquenessRatio=c.uniqueness_pct,
            speckleWindowSize=60,
            speckleRange=2,
            mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
        )
        self._rect: _Rectification | None = None
        self._grid: tuple[np.ndarray, np.ndarray] | None = None
        self.rectifications = 0
        """How many times the rectification was computed (it is cached between pairs)."""

    def _photo_diff(self, left: np.ndarray, right: np.ndarray, rect: _Rectification,
                    disp: np.ndarray) -> np.ndarray:
        """Largest colour channel difference, averaged over 3 x 3, between each rectified
        left pixel and the right-eye pixel its disparity points to [levels]. The matching
        window of a background pixel beside a nearer edge takes the edge's disparity
        (foreground fattening); that disparity points to the nearer surface in the right
        image, whose colour differs (in colour: red cloth and skin can share a grey)."""
        h, w = disp.shape
        if self._grid is None or self._grid[0].shape != (h, w):
            gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
            self._grid = (gx, gy)
        gx, gy = self._grid
        cl = cv2.remap(left, *rect.maps_left, cv2.INTER_LINEAR)
        cr = cv2.remap(right, *rect.maps_right, cv2.INTER_LINEAR)
        warped = cv2.remap(cr, gx - np.maximum(disp, 0.0), gy, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
        diff = cv2.absdiff(cl, warped).max(axis=2).astype(np.float32)
        out: np.ndarray = cv2.blur(diff, (3, 3))
        return out

    def rectification(self, left: CameraFrame, right: CameraFrame) -> _Rectification:
        """The rectification of this pair: the cached one while the eyes keep their
        relative pose and intrinsics, else a new one."""
        if self._rect is None or not self._rect.matches(left, right):
            self._rect = _rectify(left, right)
            self.rectifications += 1
        return self._rect

    def process(self, left: CameraFrame, right: CameraFrame) -> DepthMap:
        """The depth map of ``left`` from the pair (see the module docstring)."""
        c = self.config
        check_pair(left, right, c.max_dt_s)
        rect = self.rectification(left, right)
        h, w = left.image.shape[:2]
        grey_l = cv2.cvtColor(np.ascontiguousarray(left.image), cv2.COLOR_RGB2GRAY)
        grey_r = cv2.cvtColor(np.ascontiguousarray(right.image), cv2.COLOR_RGB2GRAY)
        empty = np.zeros((h, w), bool)
        if any(unexposed(g, c.dark_level, c.bright_level) or float(g[::2, ::2].std()) < 1.0
               for g in (grey_l, grey_r)):  # no depth, or nothing to match
            return DepthMap.from_depth(left, np.full((h, w), np.nan), empty, self.source)
        rl = cv2.remap(grey_l, *rect.maps_left, cv2.INTER_LINEAR)
        rr = cv2.remap(grey_r, *rect.maps_right, cv2.INTER_LINEAR)
        disp = self._sgbm.compute(rl, rr).astype(np.float32) / 16.0
        gx = np.abs(cv2.Sobel(rl, cv2.CV_32F, 1, 0, ksize=3)) / 4.0
        texture = cv2.blur(gx, (c.block_size, c.block_size))
        ok = (disp >= c.min_disparity_px) & (texture >= c.min_texture) & (rl > c.dark_level)
        # Background pixels next to a nearer surface take its disparity (the matching
        # window overlaps the edge): drop those whose neighbourhood holds a much larger one.
        # along the rows (the epipolar lines) a match can be pulled a whole window across
        # the edge; across them only by the window's half height
        k = np.ones((c.block_size, 2 * c.block_size + 1), np.uint8)
        ok &= cv2.dilate(np.where(ok, disp, 0.0), k) - disp <= c.edge_jump_px
        if c.max_photo_diff is not None:
            ok &= self._photo_diff(np.ascontiguousarray(left.image),
                                   np.ascontiguousarray(right.image), rect,
                                   disp) <= c.max_photo_diff
        z_rect = np.where(ok, rect.fB / np.maximum(disp, 1e-3), np.nan).astype(np.float32)
        z = cv2.remap(z_rect, rect.back_x, rect.back_y, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        z = z * rect.back_scale
        valid = np.isfinite(z)
        return DepthMap.from_depth(left, z, valid, self.source)
