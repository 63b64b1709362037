"""The object stage in the perception node on the simulated world: the props on Table 2
and the one in the partner's hand, from the left eye and its depth, written to the OPC.

The partner's body parts come from the oracle source (those in the left eye's image) or
from the stand-in keypoint detector lifted on the depth. The elbow of this scene's hand,
resting on the lap, is mostly out of the image: the hand is searched without its forearm,
and what it holds must then be something the recogniser knows."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from pps_bt.experiments import perception_objects_eval as ev
from pps_bt.experiments.bench_perception import keypoint_truth, part_truth
from pps_bt.knowledge import OPC
from pps_bt.perception import (
    KeypointSkeletons,
    OracleSkeletons,
    PerceptionNode,
    ProjectedKeypoints,
    RendererDepth,
    SkeletonSource,
)
from pps_bt.sim import World, WorldConfig


@pytest.fixture(scope="module", params=["oracle", "keypoints"])
def run(request: pytest.FixtureRequest) -> Iterator[tuple[Any, OPC, Any]]:
    world = World(WorldConfig(seed=2, partner_holds="ladybug"))
    world.reset(seed=2)
    world.set_gaze(ev.TABLE_GAZE)
    opc = OPC(clock=lambda: world.time)
    people: SkeletonSource
    if request.param == "oracle":
        people = OracleSkeletons(lambda t: {"partner": part_truth(world.human.parts(t))},
                                 camera="left_eye")
    else:
        people = KeypointSkeletons(ProjectedKeypoints(
            truth=lambda t: {"partner": keypoint_truth(world.human.parts(t))}, seed=2))
    node = PerceptionNode(world, opc, people, RendererDepth())
    stage = ev.object_stage()
    node.add_stage(stage)
    for _ in range(round(1.0 / world.control_dt)):
        world.step()
        node.tick()
    yield world, opc, stage
    world.close()


def test_the_props_on_table2_are_in_the_opc_where_they_are(run: tuple[Any, OPC, Any]) -> None:
    world, opc, stage = run
    on_table = {o.label: o for o in opc.objects() if o.properties.get("table") == "table2"}
    # seed 2: the octopus (on legs), the box (its foot below the image), the bottle and the
    # duck; the ladybug is in the partner's hand
    assert set(on_table) == {"octopus", "box", "bottle", "duck"}
    for name, o in on_table.items():
        assert o.present and o.name == name
        truth = world.prop_pose(name)[:3, 3]
        assert np.linalg.norm(np.asarray(o.position) - truth) < 0.01, name
        cloud = stage.point_cloud(name)  # the grasp planner's cloud, root frame [m]
        assert cloud.ndim == 2 and cloud.shape[1] == 3 and len(cloud) >= 50
        assert np.linalg.norm(np.median(cloud, axis=0) - truth) < 0.05


def test_the_partner_holds_the_ladybug_in_the_right_hand(run: tuple[Any, OPC, Any]) -> None:
    world, opc, _ = run
    held = [o for o in opc.objects() if o.properties.get("holder")]
    assert [o.label for o in held] == ["ladybug"]
    assert held[0].properties["holder"] == "partner/right_hand"
    assert np.linalg.norm(np.asarray(held[0].position) - world.prop_pose("ladybug")[:3, 3]) < 0.03
    assert opc.relations("partner", "holds", "ladybug")
