"""Depth sources: stereo against the renderer's depth on a seeded textured scene, the
rectification cache, the depth camera's noise model, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.perception import (
    DepthCamera,
    DepthCameraConfig,
    DepthMap,
    DepthSource,
    StereoConfig,
    StereoDepth,
)
from pps_bt.robot import CameraFrame
from pps_bt.sim import World, WorldConfig


@pytest.fixture(scope="module")
def world() -> World:
    w = World(WorldConfig(seed=0, partner_holds="duck"))
    head, _ = w.human.parts()["head"]
    w.set_gaze(head + np.array([0.0, 0.0, -0.3]))
    for _ in range(40):
        w.step()
    yield w
    w.close()


@pytest.fixture(scope="module")
def pair(world: World) -> tuple[CameraFrame, CameraFrame]:
    return world.camera("left_eye", depth=True), world.camera("right_eye")


def _with(frame: CameraFrame, **changes: object) -> CameraFrame:
    fields = dict(name=frame.name, image=frame.image, K=frame.K,
                  T_root_camera=frame.T_root_camera, time=frame.time, depth=frame.depth)
    fields.update(changes)
    return CameraFrame(**fields)  # type: ignore[arg-type]


def test_sources_are_depth_sources() -> None:
    assert isinstance(StereoDepth(), DepthSource)
    assert isinstance(DepthCamera(), DepthSource)


def test_stereo_matches_the_renderer_depth(pair: tuple[CameraFrame, CameraFrame]) -> None:
    left, right = pair
    dm = StereoDepth().process(left, right)
    assert isinstance(dm, DepthMap) and dm.source == "stereo" and dm.camera == "left_eye"
    assert dm.shape == (240, 320)
    truth = left.depth
    assert truth is not None
    ok = dm.valid & (truth < 5)
    err = np.abs(dm.depth_m[ok] - truth[ok])
    # measured on this scene: 41 % valid, median 6 mm, 7 % off by more than 10 cm
    assert dm.valid.mean() > 0.30
    assert np.median(err) < 0.015
    assert (err > 0.1).mean() < 0.15
    assert np.isnan(dm.depth_m[~dm.valid]).all() and np.isnan(dm.points_root[~dm.valid]).all()


def test_stereo_points_land_on_the_partner_head(
        world: World, pair: tuple[CameraFrame, CameraFrame]) -> None:
    left, right = pair
    dm = StereoDepth().process(left, right)
    head, r = world.human.parts()["head"]
    u, v = np.round(left.project(head)).astype(int)
    win = dm.points_root[v - 3 : v + 4, u - 3 : u + 4][dm.valid[v - 3 : v + 4, u - 3 : u + 4]]
    assert len(win) > 10
    d = np.linalg.norm(win - head, axis=1)
    assert np.median(np.abs(d - r)) < 0.02


def test_rectification_is_cached_while_the_neck_moves_and_redone_on_vergence(
        world: World) -> None:
    stereo = StereoDepth()
    stereo.process(world.camera("left_eye"), world.camera("right_eye"))
    before = world.camera("left_eye").T_root_camera.copy()
    world.set_gaze(None)
    world.set_joint_references({"neck_yaw": 0.2, "neck_pitch": -0.2})
    for _ in range(10):
        world.step()
    left, right = world.camera("left_eye", depth=True), world.camera("right_eye")
    assert not np.allclose(before, left.T_root_camera, atol=1e-3)
    dm = stereo.process(left, right)
    assert stereo.rectifications == 1  # eyes fixed in the head: same relative pose
    ok = dm.valid & (left.depth < 5)
    assert np.median(np.abs(dm.depth_m[ok] - left.depth[ok])) < 0.02
    # a vergence of 2 degrees (the right eye turned in) needs a new rectification
    a = np.deg2rad(2.0)
    R = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    T = right.T_root_camera.copy()
    T[:3, :3] = T[:3, :3] @ R
    stereo.process(left, _with(right, T_root_camera=T))
    assert stereo.rectifications == 2
    stereo.process(left, _with(right, K=right.K * np.array([[1.01], [1.01], [1]])))
    assert stereo.rectifications == 3


def test_black_saturated_and_blank_frames_give_empty_maps(
        pair: tuple[CameraFrame, CameraFrame]) -> None:
    left, right = pair
    for value in (0, 255, 128):
        img = np.full_like(left.image, value)
        for src in (StereoDepth(), DepthCamera()):
            dm = src.process(_with(left, image=img), _with(right, image=img))
            if src.source == "rgbd" and value == 128:
                continue  # a depth camera needs no texture
            assert not dm.valid.any(), (src.source, value)


def test_bad_pairs_raise(pair: tuple[CameraFrame, CameraFrame]) -> None:
    left, right = pair
    for src in (StereoDepth(), DepthCamera()):
        with pytest.raises(ConfigurationError, match="one instant"):
            src.process(left, _with(right, time=left.time + 0.04))
        with pytest.raises(ConfigurationError, match="differ in size"):
            src.process(left, _with(right, image=right.image[:120, :160].copy(), depth=None))
        with pytest.raises(ConfigurationError, match="CameraFrame"):
            src.process(left, right.image)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="swap"):
        StereoDepth().process(right, _with(left, name="left_eye"))
    with pytest.raises(ConfigurationError, match="depth=True"):
        DepthCamera().process(_with(left, depth=None), right)
    with pytest.raises(ConfigurationError, match="multiple of 16"):
        StereoConfig(num_disparities=50)
    with pytest.raises(ConfigurationError, match="edge_dropout"):
        DepthCameraConfig(edge_dropout=1.5)


def test_depth_camera_noise_grows_with_range_and_is_seeded(
        pair: tuple[CameraFrame, CameraFrame]) -> None:
    left, right = pair
    truth = left.depth
    assert truth is not None
    cfg = DepthCameraConfig(seed=3, edge_dropout=0.0, dark_dropout=0.0, random_dropout=0.0)
    a = DepthCamera(cfg).process(left, right)
    b = DepthCamera(cfg).process(left, right)
    c = DepthCamera(DepthCameraConfig(seed=4)).process(left, right)
    assert np.array_equal(a.depth_m, b.depth_m, equal_nan=True)
    assert not np.array_equal(a.depth_m, c.depth_m, equal_nan=True)
    r = (a.depth_m - truth) / truth**2  # standardised by z^2: sigma_1m everywhere
    ok = a.valid
    assert np.std(r[ok]) == pytest.approx(cfg.sigma_1m_m, rel=0.05)
    assert abs(np.mean(r[ok])) < 0.1 * cfg.sigma_1m_m
    assert not a.valid[truth > cfg.max_range_m].any()
    # dropouts: edges and random pixels, more with the defaults than without
    d = DepthCamera(DepthCameraConfig(seed=3)).process(left, right)
    assert d.valid.sum() < a.valid.sum()
    assert 0.005 < 1 - d.valid.sum() / a.valid.sum() < 0.2
