"""Objects on Table 2 from real renders: detection, labels, tracking through occlusion.

One world for the module; each scene is rendered once (the renderer's depth, so the
figures are the extraction's, not a depth source's) and the tracker is fed frames with
chosen time stamps (no timing: the frames are replayed, not waited for).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np
import pytest

from pps_bt.experiments import perception_objects_eval as ev
from pps_bt.knowledge import OPC
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.objects import Volume
from pps_bt.robot.backend import CameraFrame
from pps_bt.sim import TABLES, World, WorldConfig

SEEDS = (0, 1, 2, 3)


@dataclass
class Scene:
    seed: int
    frame: CameraFrame
    depth: DepthMap
    image: np.ndarray
    truth: dict[str, np.ndarray]
    targets: list[str]
    exclude: list[Volume]


def _scene(world: World, seed: int, owners: dict[int, str]) -> Scene:
    world.reset(seed=seed)
    world.set_gaze(ev.TABLE_GAZE)
    for _ in range(25):
        world.step()
    frame = world.camera("left_eye", depth=True)
    assert frame.depth is not None
    depth = DepthMap.from_depth(frame, frame.depth, np.isfinite(frame.depth), "oracle")
    masks = ev._masks(world, owners)
    truth = {n: world.prop_pose(n)[:3, 3].copy() for n in world.prop_names}
    targets = [n for n in world.prop_names if masks[n].sum() >= 150
               and TABLES["table2"].contains_xy(truth[n][0], truth[n][1])]
    exclude: list[Volume] = [*ev.robot_volumes(world), *ev.partner_volumes(world)]
    return Scene(seed, frame, depth, np.asarray(frame.image), truth, targets, exclude)


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    w = World(WorldConfig(seed=0))
    yield w
    w.close()


@pytest.fixture(scope="module")
def scenes(world: World) -> dict[int, Scene]:
    owners = ev._owners(world)
    out = {s: _scene(world, s, owners) for s in SEEDS}
    world.reset(seed=0)
    return out


def _at(depth: DepthMap, t: float) -> DepthMap:
    return replace(depth, time=t)


def _occluded(scene: Scene, box: tuple[int, int, int, int], t: float
              ) -> tuple[DepthMap, np.ndarray]:
    """The scene with a dark bar 0.25 m from the eye over ``box`` (u0, v0, u1, v1) [px],
    as the robot's forearm reaching over an object."""
    u0, v0, u1, v1 = box
    z = np.array(scene.frame.depth, dtype=np.float32)
    image = scene.image.copy()
    rows, cols = slice(max(v0 - 4, 0), v1 + 4), slice(max(u0 - 4, 0), u1 + 4)
    z[rows, cols] = 0.25
    image[rows, cols] = 40
    frame = replace(scene.frame, image=image, time=t)
    return DepthMap.from_depth(frame, z, np.isfinite(z), "oracle"), image


def test_every_prop_on_table2_in_view_is_found_and_labelled(scenes: dict[int, Scene]) -> None:
    stage = ev.object_stage()
    errors = []
    for seed, scene in scenes.items():
        found = stage.table.process(scene.depth, scene.image, [*scene.exclude,
                                                               *ev.fixtures()]).objects
        assert len(found) == len(scene.targets), (seed, scene.targets)
        for name in scene.targets:
            d = [float(np.linalg.norm(o.position - scene.truth[name])) for o in found]
            o = found[int(np.argmin(d))]
            assert min(d) < 0.035, (seed, name, min(d))  # partly hidden: its visible part
            errors.append(min(d))
            assert stage.recogniser.recognise(o).label == name, (seed, name)
            assert len(o.points) >= 20 and o.points.shape[1] == 3
            # the cloud is the prop's surface: within its half diagonal of its centre
            r = 0.5 * float(np.linalg.norm(ev.PROPS[name].dimensions)) + 0.01
            near = np.linalg.norm(o.points - scene.truth[name], axis=1) < r
            assert near.mean() > 0.9, (seed, name)
    assert len(errors) >= 18
    assert float(np.median(errors)) < 0.01


def test_an_object_hidden_by_the_arm_for_0_3_s_stays_in_the_opc(scenes: dict[int, Scene]
                                                                ) -> None:
    scene = scenes[0]
    stage = ev.object_stage()
    opc = OPC(clock=lambda: 0.0)
    for t in (0.0, 1 / 30):
        stage.run(_at(scene.depth, t), scene.image, exclude=scene.exclude)
    stage.write(opc)
    assert "duck" in opc and opc.get("duck").present
    duck = next(o for o in stage.last.observations if o.label == "duck")  # type: ignore[union-attr]
    t = 2 / 30
    while t < 2 / 30 + 0.3:
        depth, image = _occluded(scene, duck.box_px, t)
        frame = stage.run(depth, image, exclude=scene.exclude)
        stage.write(opc)
        assert "duck" not in {o.label for o in frame.observations}
        assert opc.get("duck").present, t
        assert opc.get("duck").properties["visibility"] == "occluded"
        assert {x.name: x.visibility for x in stage.not_seen()} == {"duck": "occluded"}
        t += 1 / 30
    # hidden for longer than the lifetime, still present while within occlusion_s
    depth, image = _occluded(scene, duck.box_px, 2.0)
    stage.run(depth, image, exclude=scene.exclude)
    stage.write(opc)
    assert opc.get("duck").present
    frame = stage.run(_at(scene.depth, 2.1), scene.image, exclude=scene.exclude)
    stage.write(opc)
    assert opc.get("duck").properties["visibility"] == "seen"
    assert [t.name for t in frame.tracks].count("duck") == 1
    assert np.linalg.norm(stage.point_cloud("duck").mean(axis=0) - scene.truth["duck"]) < 0.05


def test_an_object_taken_away_expires_after_its_lifetime(world: World,
                                                         scenes: dict[int, Scene]) -> None:
    scene = scenes[1]
    world.reset(seed=scene.seed)
    world.set_gaze(ev.TABLE_GAZE)
    for _ in range(25):
        world.step()
    stage = ev.object_stage()
    opc = OPC(clock=lambda: 0.0)
    for t in (0.0, 0.1):
        stage.run(_at(scene.depth, t), scene.image, exclude=scene.exclude)
    stage.write(opc)
    assert "bottle" in opc
    world.set_prop_pose("bottle", (-2.5, 1.5, 0.3))  # taken away, out of the room
    world.step()
    after, image = ev.oracle_depth(world)
    lifetime = stage.tracker.config.lifetime_s
    for k in range(2, 16):
        t = 0.1 * k
        stage.run(_at(after, t), image, exclude=scene.exclude)
        stage.write(opc)
        bottle = opc.get("bottle")
        assert bottle.properties["visibility"] == "missing"
        assert bottle.present == (t - 0.1 <= lifetime + 1e-9), t
        assert opc.get("duck").present
    world.reset(seed=0)


def test_objects_out_of_view_are_named_for_a_gaze(world: World,
                                                  scenes: dict[int, Scene]) -> None:
    scene = scenes[2]
    stage = ev.object_stage()
    for t in (0.0, 0.1):
        stage.run(_at(scene.depth, t), scene.image, exclude=scene.exclude)
    T = scene.depth.T_root_camera.copy()
    T[:3, :3] = T[:3, :3] @ np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # 90° aside
    turned = replace(scene.depth, T_root_camera=T, time=0.2,
                     valid=np.zeros(scene.depth.shape, bool))
    stage.tracker.update((), 0.2, turned)
    unseen = {t.name: t.visibility for t in stage.not_seen()}
    assert set(unseen) == {t.name for t in stage.tracker.tracks}
    assert set(unseen.values()) == {"out_of_view"}
