"""Seeded surface textures for the partner, the tables, the floor and the props.

Flat-shaded primitives give stereo matching nothing to hold on to; a real scene has cloth,
skin, wood grain and printed toys. :func:`scene_look` draws, from a seed, a :class:`Look`:
one pattern and colour per surface, within ranges that keep what a surface *is*:

* the partner: a skin tone from a light-to-dark palette with a fine mottle; a shirt and
  trousers from a palette of cloth colours, each plain-woven, striped or checked;
* tables: wood of a drawn tint with grain and knots; the floor: stone tiles with speckle;
  the chair and the basket: their own colour with a fine grain;
* props: their catalogue colour (:data:`pps_bt.sim.props.PROPS`) with brightness and
  saturation varied by at most 10 % and a print of darker blotches of the same hue, so a
  recogniser that matches hue and size against the catalogue still finds them.

Every pattern has isotropic detail at 0.5-3 cm (2-12 px at 1 m through the eyes) so that
semi-global matching finds a disparity everywhere, whatever the stripes' direction. The
textures change no geometry: they are MuJoCo materials on the same geoms. Textures are
(N, N, 3) uint8 images, applied as cube maps (one image on each face of a geom's box).
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import cv2
import numpy as np
from dm_control import mjcf

from pps_bt.sim.human import SEGMENTS

__all__ = ["Look", "scene_look", "dress", "SKIN_TONES", "CLOTH_COLOURS", "PATTERNS"]

SKIN_TONES: tuple[tuple[float, float, float], ...] = (
    (0.96, 0.80, 0.69),
    (0.89, 0.69, 0.57),
    (0.78, 0.57, 0.44),
    (0.63, 0.44, 0.32),
    (0.45, 0.30, 0.21),
    (0.33, 0.22, 0.16),
)
"""Skin tones, light to dark (RGB in [0, 1])."""

CLOTH_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.25, 0.30, 0.55),
    (0.15, 0.15, 0.18),
    (0.55, 0.15, 0.15),
    (0.20, 0.45, 0.30),
    (0.75, 0.72, 0.65),
    (0.45, 0.35, 0.25),
    (0.35, 0.35, 0.40),
    (0.60, 0.50, 0.20),
)
"""Shirt and trouser colours (RGB in [0, 1])."""

PATTERNS = ("plain", "stripes", "checks")
"""Cloth weaves."""

_WOOD = ((0.62, 0.47, 0.33), (0.72, 0.58, 0.42), (0.50, 0.36, 0.24), (0.80, 0.70, 0.55))
_FLOOR = ((0.82, 0.82, 0.80), (0.70, 0.68, 0.64), (0.60, 0.62, 0.64), (0.76, 0.70, 0.60))


@dataclass(frozen=True)
class Look:
    """The textures of one scene: ``surface -> (N, N, 3) uint8 RGB image``.

    Surfaces: ``skin``, ``shirt``, ``trousers``, ``table1``, ``table2``, ``floor``,
    ``chair``, ``basket`` and one per prop by its name.
    """

    textures: dict[str, np.ndarray]
    names: dict[str, str]
    """``surface -> what was drawn`` (e.g. ``"shirt": "stripes (0.55, 0.15, 0.15)"``)."""


def _noise(rng: np.random.Generator, n: int, scales: tuple[float, ...]) -> np.ndarray:
    """(n, n) zero-mean, unit-std sum of blurred white noise at ``scales`` [texels],
    periodic (blurred with wrap-around) so cube faces and repeats join without seams."""
    out = np.zeros((n, n))
    f = np.fft.fftfreq(n)
    f2 = f[:, None] ** 2 + f[None, :] ** 2
    for s in scales:
        w = np.fft.fft2(rng.standard_normal((n, n)))
        b = np.fft.ifft2(w * np.exp(-2 * np.pi**2 * s**2 * f2)).real
        out += b / (b.std() + 1e-9)
    return np.asarray((out - out.mean()) / (out.std() + 1e-9), dtype=np.float32)


def _image(rgb: np.ndarray) -> np.ndarray:
    return np.asarray(np.clip(rgb * 255.0 + 0.5, 0, 255), dtype=np.uint8)


def _tinted(colour: tuple[float, ...], lum: np.ndarray) -> np.ndarray:
    return _image(np.asarray(colour, np.float32)[None, None, :] * lum[..., None])


def _cloth(rng: np.random.Generator, n: int) -> tuple[np.ndarray, str]:
    base = np.asarray(CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))], np.float32)
    other = np.asarray(CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))], np.float32)
    pattern = PATTERNS[rng.integers(len(PATTERNS))]
    weave = 1.0 + 0.12 * _noise(rng, n, (0.8, 2.0)) + 0.10 * _noise(rng, n, (5.0,))
    i = np.arange(n)
    period = int(rng.choice([8, 16, 32]))
    if pattern == "stripes":
        mix = ((i[:, None] // (period // 2)) % 2).astype(np.float32) * np.ones((1, n), np.float32)
    elif pattern == "checks":
        a = (i // (period // 2)) % 2
        mix = 0.5 * (a[:, None] + a[None, :]).astype(np.float32)
    else:
        mix = np.zeros((n, n), np.float32)
    rgb = base * (1 - mix[..., None]) + (0.5 * base + 0.5 * other) * mix[..., None]
    r, g, b = base.tolist()
    return _image(rgb * weave[..., None]), f"{pattern} ({r:.2f}, {g:.2f}, {b:.2f})"


def _prop_colour(rng: np.random.Generator, rgba: tuple[float, ...]) -> tuple[float, ...]:
    """The prop's colour with brightness and saturation varied by at most 10 %, same hue."""
    h, s, v = colorsys.rgb_to_hsv(*rgba[:3])
    s = float(np.clip(s * rng.uniform(0.9, 1.0), 0, 1))
    v = float(np.clip(v * rng.uniform(0.9, 1.1), 0, 1))
    return colorsys.hsv_to_rgb(h, s, v)


def scene_look(seed: int, props: dict[str, tuple[float, float, float, float]]) -> Look:
    """Draw the textures of a scene from ``seed`` (see the module docstring).

    Args:
        seed: the world's seed (textures draw from their own stream of it).
        props: ``prop name -> catalogue RGBA``.
    """
    rng = np.random.default_rng([seed, 0x7E57])
    tex: dict[str, np.ndarray] = {}
    names: dict[str, str] = {}
    k = int(rng.integers(len(SKIN_TONES)))
    mottle = 1.0 + 0.08 * _noise(rng, 128, (1.0, 3.0)) + 0.05 * _noise(rng, 128, (8.0,))
    tex["skin"], names["skin"] = _tinted(SKIN_TONES[k], mottle), f"tone {k}"
    for part in ("shirt", "trousers"):
        tex[part], names[part] = _cloth(rng, 128)
    for table in ("table1", "table2"):
        tint = _WOOD[rng.integers(len(_WOOD))]
        n = 256
        grain = _noise(rng, n, (0.7, 1.5))
        streak = np.repeat(_noise(rng, n, (2.0,))[:, :1], n, axis=1)
        knots = _noise(rng, n, (6.0,))
        lum = 1.0 + 0.10 * grain + 0.12 * streak + 0.12 * np.tanh(2 * knots)
        tex[table], names[table] = _tinted(tint, lum), f"wood {tint}"
    tint = _FLOOR[rng.integers(len(_FLOOR))]
    n = 256
    tiles = ((np.arange(n) % 64) < 2)[:, None] | ((np.arange(n) % 64) < 2)[None, :]
    lum = 1.0 + 0.2 * _noise(rng, n, (0.8, 2.5, 6.0)) - 0.15 * tiles
    tex["floor"], names["floor"] = _tinted(tint, lum), f"tiles {tint}"
    for surface, colour in (("chair", (0.3, 0.3, 0.32)), ("basket", (0.55, 0.35, 0.15))):
        lum = 1.0 + 0.15 * _noise(rng, 64, (0.7, 2.0))
        tex[surface], names[surface] = _tinted(colour, lum), "grain"
    for name, rgba in props.items():
        r, g, b = _prop_colour(rng, rgba)
        blotch = np.clip(_noise(rng, 64, (2.0, 4.0)), 0.0, None)
        lum = 1.0 + 0.05 * _noise(rng, 64, (0.7,)) - 0.25 * np.tanh(blotch)
        tex[name] = _tinted((r, g, b), lum)
        names[name] = f"print ({r:.2f}, {g:.2f}, {b:.2f})"
    return Look(tex, names)


def png(image: np.ndarray) -> bytes:
    """PNG bytes of an RGB image (for an MJCF texture asset)."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("PNG encoding failed")
    return bytes(buf.tobytes())


_SKIN_PARTS = ("head", "neck", "hand", "forearm")
_SHIRT_PARTS = ("torso", "shoulders", "upper_arm")


def dress(arena: mjcf.RootElement, props: dict[str, mjcf.RootElement], look: Look) -> None:
    """Put ``look`` on the arena's surfaces, the partner's segments and the props.

    Each surface becomes a cube-map texture and a material; its geoms take the material
    (and lose their plain colour, which the material replaces). Geoms of a prop with a
    colour of their own (the duck's beak, the ladybug's head) keep it.
    """

    def material(root: mjcf.RootElement, surface: str, **attrs: object) -> mjcf.Element:
        root.asset.add(
            "texture", name=f"look_{surface}", type=attrs.pop("type", "cube"),
            file=mjcf.Asset(png(look.textures[surface]), ".png"),
        )
        return root.asset.add("material", name=f"look_{surface}", texture=f"look_{surface}",
                              **attrs)

    def wear(geom: mjcf.Element, mat: mjcf.Element) -> None:
        geom.material = mat
        geom.rgba = None

    floor = material(arena, "floor", type="2d", texrepeat=(1, 1), texuniform=True)
    wear(arena.find("geom", "floor"), floor)
    for table in ("table1", "table2"):
        mat = material(arena, table)
        for geom in arena.find("body", table).find_all("geom"):
            wear(geom, mat)
    for surface in ("chair", "basket"):
        mat = material(arena, surface)
        for geom in arena.find("body", surface).find_all("geom"):
            wear(geom, mat)
    mats = {s: material(arena, s) for s in ("skin", "shirt", "trousers")}
    for seg in SEGMENTS:
        body = arena.find("body", f"human_{seg}")
        key = seg.split("_", 1)[1] if seg.startswith(("right_", "left_")) else seg
        surface = ("skin" if key in _SKIN_PARTS
                   else "shirt" if key in _SHIRT_PARTS else "trousers")
        for geom in body.find_all("geom"):
            wear(geom, mats[surface])
    for name, model in props.items():
        mat = material(model, name)
        colour = None
        for geom in model.find_all("geom"):
            rgba = tuple(geom.rgba) if geom.rgba is not None else None
            if colour is None:
                colour = rgba
            if rgba == colour:
                wear(geom, mat)
