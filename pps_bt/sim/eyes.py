"""The robot's eyes, rendered for what perception needs and nothing more.

On Mesa's software renderer (llvmpipe) an eye frame is bound by vertex work: the
capsules of the partner and of the fingers, tessellated at MuJoCo's default 28 slices by
16 stacks, cost 70 % of a frame, and a frame costs the same whether a geom lands in the
image or behind the robot. :class:`EyeRenderer` draws the eyes from a GL context of
their own that differs from the world's external cameras in three ways, none of which
changes what perception sees:

* **frustum culling**: a geom whose bounding sphere lies wholly outside the eye's view
  is left out of the scene (it could not have put a pixel in the image: no shadows and
  no reflections are drawn);
* **tessellation** of the primitives at :data:`EYE_QUALITY` (16 slices, 8 stacks): the
  polygon of a 4.5 cm capsule seen from 0.5 m stands within 0.1 px of the true
  silhouette at 320 x 240 (``r (1 - cos(pi / 16))``);
* **colour and depth from one pass**: the depth buffer of the colour render is read with
  it, instead of a second (segmentation-style) render.

The tessellation is the one change to the image: at 16 slices a capsule's polygon stands
within ``r (1 - cos(pi / 16)) = 0.019 r`` of its circle, 0.4 px for the partner's 4.5 cm
upper arm at 0.5 m (23 px across), 0.6 px for the 10 cm head at 0.8 m; the colour images
differ from MuJoCo's defaults by 1.2 grey levels on average (shading interpolated over
larger facets), the depth by more than 1 cm on 1 % of the pixels (silhouettes).
Segmentation images come from the same context, so they match the colour images.

The images are (H, W, 3) uint8 colour, (H, W) float32 depth along the optical axis [m]
and (H, W, 2) int32 segmentation, row 0 at the top, as :class:`mujoco.Renderer` gives
them.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["EyeRenderer", "EYE_QUALITY", "CULL_GROUP"]

EYE_QUALITY = (16, 8)
"""(slices, stacks) of the eye context's spheres, capsules, cylinders and ellipsoids
(MuJoCo's default 28, 16): half the vertex work (see the module docstring)."""

CULL_GROUP = 5
"""Geom group that culled geoms are moved to while the eye scene is built (the eyes'
option hides it; the model's groups are restored at once)."""


class EyeRenderer:
    """Renders eye cameras of ``model`` at (width, height) (see the module docstring).

    Args:
        model: the world's model; its visual quality is borrowed for the context only.
        width, height: image size [px].
        option: the eyes' visualisation option (which geom groups they draw).
    """

    def __init__(
        self, model: mujoco.MjModel, width: int, height: int, option: mujoco.MjvOption
    ) -> None:
        self._model = model
        self._w, self._h = width, height
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = option.geomgroup
        self._option.sitegroup[:] = option.sitegroup
        self._option.geomgroup[CULL_GROUP] = 0
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        q, g = model.vis.quality, model.vis.global_
        saved = (q.numslices, q.numstacks, g.offwidth, g.offheight)
        try:
            q.numslices, q.numstacks = EYE_QUALITY
            g.offwidth, g.offheight = width, height
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        finally:
            q.numslices, q.numstacks, g.offwidth, g.offheight = saved
        self._closed = False
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._depth = np.empty((height, width), np.float32)
        self._pert = mujoco.MjvPerturb()
        # Geoms that are always drawn: planes (no bounding sphere) and geoms in groups the
        # option hides anyway (culling them would change nothing).
        rbound = model.geom_rbound.copy()
        self._always: np.ndarray = (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE) | (rbound <= 0)
        self._rbound = rbound
        extent = model.stat.extent
        self._near = float(model.vis.map.znear * extent)
        self._far = float(model.vis.map.zfar * extent)

    def _outside(self, data: mujoco.MjData, cam: int) -> np.ndarray:
        """(ngeom,) bool: geoms whose bounding sphere lies outside the camera's frustum."""
        R = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), z (back)
        p = (data.geom_xpos - data.cam_xpos[cam]) @ R
        z = -p[:, 2]  # distance in front of the camera
        half_v = np.deg2rad(self._model.cam_fovy[cam]) / 2
        half_h = np.arctan(np.tan(half_v) * self._w / self._h)
        r = self._rbound
        out: np.ndarray = z < self._near - r
        out |= np.abs(p[:, 0]) * np.cos(half_h) - z * np.sin(half_h) > r
        out |= np.abs(p[:, 1]) * np.cos(half_v) - z * np.sin(half_v) > r
        return np.asarray(out & ~self._always, dtype=bool)

    def _update(self, data: mujoco.MjData, cam: int) -> None:
        m = self._model
        culled = np.flatnonzero(self._outside(data, cam))
        groups = m.geom_group[culled].copy()
        self._camera.fixedcamid = cam
        try:
            m.geom_group[culled] = CULL_GROUP
            mujoco.mjv_updateScene(
                m, data, self._option, self._pert, self._camera,
                mujoco.mjtCatBit.mjCAT_ALL, self._scene,
            )
        finally:
            m.geom_group[culled] = groups
        self._gl.make_current()

    def render(
        self, data: mujoco.MjData, cam: int, depth: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Colour (H, W, 3) uint8 and, with ``depth``, depth (H, W) float32 [m] of camera
        ``cam`` (a MuJoCo camera id) in the state ``data``."""
        self._update(data, cam)
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, self._depth if depth else None, self._rect, self._con)
        image: np.ndarray = np.flipud(self._rgb).copy()
        if not depth:
            return image, None
        # Reverse-Z depth buffer (MuJoCo's mjDEPTH_ZEROFAR) to metric depth along the axis,
        # as mujoco.Renderer converts it.
        zfar, znear = np.float32(self._far), np.float32(self._near)
        c = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
        z = (d / (np.flipud(self._depth).astype(np.float64) + c)).astype(np.float32)
        return image, z

    def segment(self, data: mujoco.MjData, cam: int) -> np.ndarray:
        """(H, W, 2) int32 (object id, object type) of each pixel, -1 for background."""
        self._update(data, cam)
        flags = self._scene.flags
        saved = flags.copy()
        try:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
            mujoco.mjr_render(self._rect, self._scene, self._con)
        finally:
            np.copyto(flags, saved)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        rgb = np.flipud(self._rgb).astype(np.int32)
        segid = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16)
        n = self._scene.ngeom
        table = np.full((n + 1, 2), -1, np.int32)  # segid 0 is the background
        for g in self._scene.geoms[:n]:
            if g.segid != -1:
                table[g.segid + 1] = (g.objid, g.objtype)
        return np.asarray(table[np.minimum(segid, n)], dtype=np.int32)

    def close(self) -> None:
        """Free the GL context."""
        if not self._closed:
            self._gl.make_current()
            self._con.free()
            self._gl.free()
            self._closed = True
