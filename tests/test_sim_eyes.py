"""The eyes' renderer (pps_bt/sim/eyes.py): both eyes from one pass, exactly as each alone;
never a stale pair; close to MuJoCo's default renderer."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np
import pytest

from pps_bt.sim import World, WorldConfig
from pps_bt.sim.eyes import EyeRenderer


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    w = World(WorldConfig(seed=3, partner_holds="duck"))
    for _ in range(40):  # the partner walks in: moving geoms in both views
        w.step()
    yield w
    w.close()


def _eye_cams(world: World) -> tuple[int, int]:
    return (world.model.camera("icub/left_eye").id, world.model.camera("icub/right_eye").id)


def test_the_pair_drawn_side_by_side_equals_each_eye_drawn_alone(world: World) -> None:
    cams = _eye_cams(world)
    option = mujoco.MjvOption()
    option.geomgroup[1] = 0
    pair = EyeRenderer(world.model, 320, 240, option, pair=cams)
    alone = EyeRenderer(world.model, 320, 240, option)
    try:
        for cam in cams:
            img_p, dep_p = pair.render(world.data, cam, depth=True)
            img_a, dep_a = alone.render(world.data, cam, depth=True)
            assert dep_p is not None and dep_a is not None
            assert img_p.shape == (240, 320, 3) and dep_p.shape == (240, 320)
            # Rasterised 320 px to the right: a few pixels round the other way.
            diff = np.abs(img_p.astype(int) - img_a)
            assert diff.max() <= 2 and (diff > 0).mean() < 0.001
            assert np.abs(dep_p - dep_a).max() < 1e-3
            assert img_p.std() > 10  # a scene, not a blank buffer
        assert pair.renders == 1  # the second eye came from the first eye's pass
        assert alone.renders == 2
        left, right = (pair.render(world.data, c)[0] for c in cams)
        assert np.abs(left.astype(int) - right).mean() > 1  # two viewpoints, not one copied
    finally:
        pair.close()
        alone.close()


def test_a_changed_state_is_drawn_again_never_served_stale(world: World) -> None:
    r = world._eye_renderer(320, 240)
    world.camera("left_eye")
    before = r.renders
    right = world.camera("right_eye")
    assert r.renders == before  # same instant: read from the pair
    world.step()  # the partner and the arms move
    moved = world.camera("right_eye")
    assert r.renders == before + 1
    assert not np.array_equal(moved.image, right.image)
    # Depth asked of a pair drawn without it draws the pair again, with depth.
    world.camera("left_eye")
    n = r.renders
    frame = world.camera("right_eye", depth=True)
    assert r.renders == n + 1 and frame.depth is not None
    assert 0.1 < float(np.median(frame.depth)) < 10.0
    # A model change the image depends on (a colour) is a new state too.
    world.camera("left_eye")
    n = r.renders
    saved = world.model.geom_rgba.copy()
    try:
        world.model.geom_rgba[:, :3] *= 0.5
        darker = world.camera("left_eye")
    finally:
        world.model.geom_rgba[:] = saved
    assert r.renders == n + 1
    assert darker.image.mean() < world.camera("left_eye").image.mean()


def test_eye_images_match_mujocos_default_renderer(world: World) -> None:
    option = mujoco.MjvOption()
    option.geomgroup[1] = 0  # the eyes do not draw the robot's meshes
    ref = mujoco.Renderer(world.model, 240, 320)
    try:
        for name, cam in zip(("left_eye", "right_eye"), _eye_cams(world), strict=True):
            ours = world.camera(name, depth=True)
            ref.update_scene(world.data, camera=cam, scene_option=option)
            colour = ref.render()
            ref.enable_depth_rendering()
            depth = ref.render()
            ref.disable_depth_rendering()
            assert ours.depth is not None
            assert np.abs(ours.image.astype(int) - colour).mean() < 3.0
            assert (np.abs(ours.depth - depth) > 0.01).mean() < 0.02
    finally:
        ref.close()
