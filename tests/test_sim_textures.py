"""Seeded textures: same seed same look, another seed another, no geometry changed; the
eyes' renderer matches MuJoCo's own within its tessellation."""

from __future__ import annotations

import colorsys

import mujoco
import numpy as np
import pytest

from pps_bt.sim import PROPS, World, WorldConfig
from pps_bt.sim.textures import scene_look


@pytest.fixture(scope="module")
def world() -> World:
    w = World(WorldConfig(seed=0, randomise=False))
    yield w
    w.close()


def test_same_seed_same_textures_other_seed_differs() -> None:
    rgba = {n: p.rgba for n, p in PROPS.items()}
    a, b, c = scene_look(3, rgba), scene_look(3, rgba), scene_look(4, rgba)
    assert a.textures.keys() == b.textures.keys() == c.textures.keys()
    assert all(np.array_equal(a.textures[k], b.textures[k]) for k in a.textures)
    assert a.names == b.names
    assert all(not np.array_equal(a.textures[k], c.textures[k]) for k in a.textures)


def test_textures_change_no_geometry(world: World) -> None:
    other = World(WorldConfig(seed=5, randomise=False))
    try:
        m0, m1 = world.model, other.model
        assert m0.ngeom == m1.ngeom and m0.nbody == m1.nbody
        for field in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_contype",
                      "geom_conaffinity", "geom_friction", "body_mass", "geom_rbound"):
            assert np.array_equal(getattr(m0, field), getattr(m1, field)), field
        assert not np.array_equal(m0.tex_data, m1.tex_data)
    finally:
        other.close()


def test_every_scene_surface_is_textured_robot_untouched(world: World) -> None:
    m = world.model
    textured = {m.geom(i).name for i in range(m.ngeom) if m.geom_matid[i] >= 0}
    for name in ("floor", "table1_top", "table2_top", "chair_seat", "basket_floor",
                 "human_head", "human_torso", "human_right_hand", "duck/torso", "box/box"):
        assert name in textured, name
    assert "duck/beak" not in textured  # a detail keeps its own colour
    assert not any(n.startswith("icub/") for n in textured)


def test_props_keep_their_hue_and_textures_have_detail() -> None:
    for seed in range(4):
        look = scene_look(seed, {n: p.rgba for n, p in PROPS.items()})
        for name, spec in PROPS.items():
            mean = look.textures[name].reshape(-1, 3).mean(0) / 255
            h = colorsys.rgb_to_hsv(*mean)[0]
            h0 = colorsys.rgb_to_hsv(*spec.rgba[:3])[0]
            assert min(abs(h - h0), 1 - abs(h - h0)) < 0.03, (seed, name)
        for surface in ("skin", "shirt", "trousers", "table2", "floor"):
            grey = look.textures[surface].astype(float).mean(-1)
            assert np.abs(np.diff(grey, axis=1)).mean() > 1.5, (seed, surface)


def test_eye_renderer_matches_mujoco_within_its_tessellation(world: World) -> None:
    world.reset()
    for _ in range(5):
        world.step()
    cam = world.model.camera("icub/left_eye").id
    option = mujoco.MjvOption()
    option.geomgroup[1] = 0
    with mujoco.Renderer(world.model, 240, 320) as ref:
        ref.update_scene(world.data, camera=cam, scene_option=option)
        image = ref.render()
        ref.enable_depth_rendering()
        depth = ref.render()
        ref.disable_depth_rendering()
        ref.enable_segmentation_rendering()
        truth = ref.render()
    frame = world.camera("left_eye", depth=True)
    assert np.abs(frame.image.astype(int) - image).mean() < 3.0
    assert frame.depth is not None
    close = np.abs(frame.depth - depth) < 0.01
    assert close.mean() > 0.97
    seg = world.render("icub/left_eye", segmentation=True)
    assert seg.shape == (240, 320, 2) and seg.dtype == np.int32
    assert (seg[..., 0] == truth[..., 0]).mean() > 0.97
    assert len(np.unique(seg[..., 0])) > 3
