"""The robot's eyes, rendered for what perception needs and nothing more.

On Mesa's software renderer (llvmpipe) an eye frame is bound by fragment work (texture
lookups, 55 % of a frame) and by vertex work (the capsules of the partner and of the
fingers), and a geom costs the same whether it lands in the image or behind the robot.
:class:`EyeRenderer` draws the eyes from a GL context of their own that differs from the
world's external cameras in these ways, none of which moves an edge or a colour that
perception reads:

* **both eyes from one scene and one pass**: the scene is built once for the two eyes
  (geoms outside *both* views culled), drawn side by side into one (H, 2W) buffer with
  MuJoCo's side-by-side stereo (each half with its own eye's camera) and read back at
  once; :meth:`EyeRenderer.render` keeps the pair for the state it was drawn in, so
  asking for the left eye and then the right one at the same instant costs one render;
* **front to back**: the moving geoms (the fingers next to the eyes, the partner, the
  props) are drawn before the static ones (tables, chair, the floor behind everything),
  so the depth test rejects a hidden fragment before its texture is looked up (the
  image is the same: the depth test decides what shows, not the order);
* **frustum culling**: a geom whose bounding sphere lies wholly outside both eyes' views
  is left out of the scene (it could not have put a pixel in the image: no shadows and
  no reflections are drawn);
* **tessellation** of the primitives at :data:`EYE_QUALITY` (16 slices, 8 stacks);
* **textures sampled from the nearest mipmap level** (bilinear within it) instead of
  blending two levels: a third less texture work;
* **colour and depth from one pass**: the depth buffer of the colour render is read with
  it, instead of a second (segmentation-style) render, and only when it is asked for.

Two of these change the image, slightly: at 16 slices a capsule's polygon stands within
``r (1 - cos(pi / 16)) = 0.019 r`` of its circle, 0.4 px for the partner's 4.5 cm upper
arm at 0.5 m (23 px across), 0.6 px for the 10 cm head at 0.8 m; the nearest mipmap level
moves 2 % of the pixels by more than 4 grey levels (surfaces seen at a grazing angle, far
away) and none by more than 15. Together the colour images differ from MuJoCo's default
renderer by about 1.8 grey levels on average, the depth by more than 1 cm on 1 % of the
pixels (silhouettes). Segmentation images come from the same context, so they match the
colour images.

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

_GL_TEXTURE_2D, _GL_TEXTURE_CUBE_MAP = 0x0DE1, 0x8513
_GL_TEXTURE_MIN_FILTER, _GL_LINEAR_MIPMAP_NEAREST = 0x2801, 0x2701


def _sample_nearest_mipmap(con: mujoco.MjrContext) -> None:
    """Make the context's textures sample one mipmap level (bilinear within it) instead
    of blending two (MuJoCo's trilinear default); the context must be current."""
    from OpenGL import GL  # mujoco's own dependency; imported here, with a context

    for i in range(con.ntexture):
        target = _GL_TEXTURE_CUBE_MAP if con.textureType[i] == 1 else _GL_TEXTURE_2D
        GL.glBindTexture(target, int(con.texture[i]))
        GL.glTexParameteri(target, _GL_TEXTURE_MIN_FILTER, _GL_LINEAR_MIPMAP_NEAREST)
    GL.glBindTexture(_GL_TEXTURE_2D, 0)


class EyeRenderer:
    """Renders the eye cameras of ``model`` at (width, height) (see the module docstring).

    Args:
        model: the world's model; its visual quality is borrowed for the context only.
        width, height: image size of one eye [px].
        option: the eyes' visualisation option (which geom groups they draw).
        pair: MuJoCo camera ids of the (left, right) eyes, drawn together; a camera not
            in the pair is drawn alone.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        option: mujoco.MjvOption,
        pair: tuple[int, int] | None = None,
    ) -> None:
        self._model = model
        self._w, self._h = width, height
        self._pair = pair
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = option.geomgroup
        self._option.sitegroup[:] = option.sitegroup
        self._option.geomgroup[CULL_GROUP] = 0
        self._gl = mujoco.GLContext(2 * width, height)
        self._gl.make_current()
        q, g = model.vis.quality, model.vis.global_
        saved = (q.numslices, q.numstacks, g.offwidth, g.offheight)
        try:
            q.numslices, q.numstacks = EYE_QUALITY
            g.offwidth, g.offheight = 2 * width, height
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        finally:
            q.numslices, q.numstacks, g.offwidth, g.offheight = saved
        self._closed = False
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        _sample_nearest_mipmap(self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._buffers = {  # number of eyes drawn -> (colour, raw depth), bottom row first
            n: (np.empty((height, n * width, 3), np.uint8),
                np.empty((height, n * width), np.float32))
            for n in (1, 2)
        }
        self._pert = mujoco.MjvPerturb()
        # Geoms that are always drawn: planes (no bounding sphere) and geoms in groups the
        # option hides anyway (culling them would change nothing).
        rbound = model.geom_rbound.copy()
        self._always: np.ndarray = (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE) | (rbound <= 0)
        self._rbound = rbound
        extent = model.stat.extent
        self._near = float(model.vis.map.znear * extent)
        self._far = float(model.vis.map.zfar * extent)
        self.renders = 0
        """How many passes this renderer has drawn (each draws one eye or both)."""
        self._kept: tuple[tuple[np.ndarray, ...], bool] | None = None

    # ------------------------------------------------------------------ scene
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

    def _glcamera(self, data: mujoco.MjData, cam: int) -> mujoco.MjvGLCamera:
        """The OpenGL camera of MuJoCo camera ``cam`` (the mean of MuJoCo's stereo pair:
        the camera itself)."""
        self._camera.fixedcamid = cam
        mujoco.mjv_updateCamera(self._model, data, self._camera, self._scene)
        return mujoco.mjv_averageCamera(self._scene.camera[0], self._scene.camera[1])

    def _update(self, data: mujoco.MjData, cams: tuple[int, ...]) -> None:
        """Build the scene for ``cams`` (one eye, or (left, right) drawn side by side):
        geoms outside every view culled, moving geoms first, static ones last."""
        m = self._model
        outside = self._outside(data, cams[0])
        for cam in cams[1:]:
            outside &= self._outside(data, cam)
        culled = np.flatnonzero(outside)
        groups = m.geom_group[culled].copy()
        views = [self._glcamera(data, cam) for cam in cams[1:]]
        self._camera.fixedcamid = cams[0]
        try:
            m.geom_group[culled] = CULL_GROUP
            mujoco.mjv_updateScene(
                m, data, self._option, self._pert, self._camera,
                mujoco.mjtCatBit.mjCAT_DYNAMIC | mujoco.mjtCatBit.mjCAT_DECOR, self._scene,
            )
            mujoco.mjv_addGeoms(
                m, data, self._option, self._pert, mujoco.mjtCatBit.mjCAT_STATIC, self._scene
            )
        finally:
            m.geom_group[culled] = groups
        sc = self._scene
        if views:
            left = mujoco.mjv_averageCamera(sc.camera[0], sc.camera[1])
            _set_glcamera(sc.camera[0], left)
            _set_glcamera(sc.camera[1], views[0])
            sc.stereo = mujoco.mjtStereo.mjSTEREO_SIDEBYSIDE
        else:
            sc.stereo = mujoco.mjtStereo.mjSTEREO_NONE
        self._gl.make_current()

    def _state(self, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
        """What an eye image depends on: the geoms' and cameras' poses, the geoms' sizes
        and colours."""
        m = self._model
        return (data.geom_xpos, data.geom_xmat, data.cam_xpos, data.cam_xmat,
                m.geom_size, m.geom_rgba, m.geom_group)

    # ------------------------------------------------------------------ images
    def _depth_m(self, raw: np.ndarray) -> np.ndarray:
        """Reverse-Z depth buffer (MuJoCo's mjDEPTH_ZEROFAR), bottom row first, to metric
        depth along the optical axis [m], top row first, as mujoco.Renderer converts it."""
        zfar, znear = np.float32(self._far), np.float32(self._near)
        c = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
        return (d / (np.flipud(raw).astype(np.float64) + c)).astype(np.float32)

    def _draw(
        self, data: mujoco.MjData, cams: tuple[int, ...], depth: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Draw ``cams`` side by side; (H, W * len(cams), 3) colour and raw depth (or None),
        bottom row first (views of this renderer's buffers)."""
        self._update(data, cams)
        rgb, raw = self._buffers[len(cams)]
        rect = mujoco.MjrRect(0, 0, self._w * len(cams), self._h)
        mujoco.mjr_render(rect, self._scene, self._con)
        mujoco.mjr_readPixels(rgb, raw if depth else None, rect, self._con)
        self.renders += 1
        return rgb, raw if depth else None

    def render(
        self, data: mujoco.MjData, cam: int, depth: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Colour (H, W, 3) uint8 and, with ``depth``, depth (H, W) float32 [m] of camera
        ``cam`` (a MuJoCo camera id) in the state ``data``.

        An eye of the pair is drawn with the other one; the pair is kept until the state
        changes, so the other eye at the same state is read from it without a render.
        """
        if self._pair is None or cam not in self._pair:
            rgb, raw = self._draw(data, (cam,), depth)
            return np.flipud(rgb).copy(), None if raw is None else self._depth_m(raw)
        state = self._state(data)
        kept = self._kept
        fresh = (
            kept is not None
            and (kept[1] or not depth)
            and all(np.array_equal(a, b) for a, b in zip(kept[0], state, strict=True))
        )
        if not fresh:
            self._draw(data, self._pair, depth)
            self._kept = (tuple(np.array(a, copy=True) for a in state), depth)
        rgb, raw = self._buffers[2]
        cols = slice(0, self._w) if cam == self._pair[0] else slice(self._w, 2 * self._w)
        image = np.flipud(rgb[:, cols]).copy()
        return image, self._depth_m(raw[:, cols]) if depth else None

    def segment(self, data: mujoco.MjData, cam: int) -> np.ndarray:
        """(H, W, 2) int32 (object id, object type) of each pixel, -1 for background."""
        self._update(data, (cam,))
        rect = mujoco.MjrRect(0, 0, self._w, self._h)
        flags = self._scene.flags
        saved = flags.copy()
        try:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
            mujoco.mjr_render(rect, self._scene, self._con)
        finally:
            np.copyto(flags, saved)
        rgb = self._buffers[1][0]
        mujoco.mjr_readPixels(rgb, None, rect, self._con)
        rgb32 = np.flipud(rgb).astype(np.int32)
        segid = rgb32[..., 0] + (rgb32[..., 1] << 8) + (rgb32[..., 2] << 16)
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


def _set_glcamera(dst: mujoco.MjvGLCamera, src: mujoco.MjvGLCamera) -> None:
    """Copy an OpenGL camera (every field) into a scene's camera slot."""
    for name in dir(src):
        if name.startswith("_"):
            continue
        value = getattr(src, name)
        if isinstance(value, np.ndarray):
            getattr(dst, name)[...] = value
        else:
            setattr(dst, name, value)
