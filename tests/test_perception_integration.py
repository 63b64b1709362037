"""Perception assembled on the simulated world: the node with the real depth sources, the
object stage in the node, a prop on the floor, a hand half out of view, and the robot's own
arm in front of the partner."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from pps_bt.knowledge import OPC, Agent
from pps_bt.perception import (
    DepthCamera,
    KeypointSkeletons,
    NodeConfig,
    OracleSkeletons,
    PerceptionNode,
    ProjectedKeypoints,
    RendererDepth,
    StereoDepth,
)


@pytest.fixture(scope="module")
def world() -> Iterator[Any]:
    from pps_bt.sim import World, WorldConfig

    w = World(WorldConfig(seed=2, partner_holds="duck"))
    yield w
    w.close()


def _truth(world: Any) -> Any:
    from pps_bt.experiments.bench_perception import keypoint_truth

    return lambda t: {"partner": keypoint_truth(world.human.parts(t))}


def _parts_truth(world: Any) -> Any:
    from pps_bt.experiments.bench_perception import part_truth

    return lambda t: {"partner": part_truth(world.human.parts(t))}


def _run(world: Any, node: PerceptionNode, seconds: float) -> None:
    for _ in range(round(seconds / world.control_dt)):
        world.step()
        node.tick()


def _near_a_prop(world: Any, p: Any, tol_m: float) -> bool:
    return any(float(np.linalg.norm(np.asarray(p) - world.prop_pose(n)[:3, 3])) < tol_m
               for n in world.prop_names)


@pytest.mark.parametrize("source", ["stereo", "rgbd"])
def test_the_node_runs_on_stereo_and_the_depth_camera(world: Any, source: str) -> None:
    from pps_bt.experiments.bench_perception import agent_parts, gaze_point, part_truth

    world.reset(seed=3)
    depth = StereoDepth() if source == "stereo" else DepthCamera()
    config = NodeConfig(right_camera="right_eye" if source == "stereo" else None)
    opc = OPC(clock=lambda: world.time)
    node = PerceptionNode(world, opc, KeypointSkeletons(ProjectedKeypoints(
        truth=_truth(world), seed=3)), depth, config)
    world.set_gaze(gaze_point(world))
    errors: list[float] = []
    for _ in range(round(1.0 / world.control_dt)):
        world.step()
        if "vision" in node.tick() and node.last is not None:
            assert node.last.depth is not None and node.last.depth.source == source
            truth = part_truth(world.human.parts(node.last.time))
            errors += [float(np.linalg.norm(p - truth[n]))
                       for n, p in agent_parts(opc, "partner").items()]
    assert node.frames >= 28 and node.frame_failures == {}
    # bench perception --quick: stereo median 1.6 cm, RGB-D 1.1 cm
    assert len(errors) > 100 and np.median(errors) < 0.03 and max(errors) < 0.20
    if source == "stereo":
        assert isinstance(depth, StereoDepth) and depth.rectifications == 1


def _object_node(world: Any, people: Any) -> tuple[PerceptionNode, OPC, Any]:
    from pps_bt.experiments import perception_objects_eval as ev

    opc = OPC(clock=lambda: world.time)
    stage = ev.object_stage()
    node = PerceptionNode(world, opc, people, RendererDepth())
    node.add_stage(stage)
    return node, opc, stage


def test_object_stage_in_the_node_finds_the_table_props(world: Any) -> None:
    from pps_bt.experiments import perception_objects_eval as ev

    world.reset(seed=2)
    world.set_gaze(ev.TABLE_GAZE)
    node, opc, stage = _object_node(world, OracleSkeletons(_parts_truth(world), camera="left_eye"))
    _run(world, node, 0.6)
    objects = [o for o in opc.objects() if o.position is not None]
    on_table = [o for o in objects if "table" in o.properties]
    # seed 2: octopus, box, bottle, ladybug in view; the bottle is found. The octopus's
    # body floats 5 cm above the table on legs too thin to join it, the box's foot is
    # below the image and the ladybug is behind the robot's hand: none shows it rests
    assert len(on_table) >= 1
    for o in objects:
        if "holder" in o.properties:  # the duck held on the partner's lap: merged with the
            # lap below it, 7 cm off (measured); offered, the bench measures 1.5 cm
            assert o.properties["holder"] == "partner/right_hand"
            assert np.linalg.norm(np.asarray(o.position) - world.prop_pose("duck")[:3, 3]) < 0.10
    errors = []
    for o in on_table:  # none invented: each is a prop, within the measured accuracy
        assert _near_a_prop(world, o.position, 0.05), o
        if o.label in world.prop_names:
            errors.append(float(np.linalg.norm(
                np.asarray(o.position) - world.prop_pose(o.label)[:3, 3])))
    # measure_objects: table median 4.7 mm, p95 27 mm, max 29 mm (the bottle here: 25 mm)
    assert errors and max(errors) < 0.04
    assert stage.point_cloud(on_table[0].name).shape[1] == 3


def test_a_prop_dropped_on_the_floor_is_no_table_object(world: Any) -> None:
    from pps_bt.sim import FLOOR_Z

    world.reset(seed=2)
    world.set_prop_pose("box", (-0.35, -0.62, -0.45))
    for _ in range(50):  # it falls to the floor
        world.step()
    p_box = world.prop_pose("box")[:3, 3]
    assert p_box[2] < FLOOR_Z + 0.1
    world.set_gaze(p_box)
    node, opc, _ = _object_node(world, OracleSkeletons(_parts_truth(world), camera="left_eye"))
    _run(world, node, 0.5)
    assert node.frames >= 14
    for o in opc.objects():
        if o.position is not None:
            assert _near_a_prop(world, o.position, 0.05)
            assert np.linalg.norm(np.asarray(o.position) - p_box) > 0.10  # not on a table


def test_a_hand_half_out_of_view_gives_no_invented_object(world: Any) -> None:
    from pps_bt.sim import motion

    world.reset(seed=2)
    world.human.play(motion.offer((-0.45, 0.05, 0.10), start=0.0, speed=0.5))
    for _ in range(60):
        world.step()
    hand = world.human.parts()["right_hand"][0]
    world.set_gaze(hand + np.array([0.0, -0.25, 0.0]))  # the hand at the image's edge
    node, opc, _ = _object_node(world, KeypointSkeletons(ProjectedKeypoints(
        truth=_truth(world), seed=2)))
    _run(world, node, 0.6)
    assert node.frames >= 17
    frame = world.camera("left_eye")
    u = frame.project(hand)[0]
    assert u < 30 or u > 290  # at the edge indeed
    for o in opc.objects():
        if o.position is not None:
            assert _near_a_prop(world, o.position, 0.06), o


def test_the_robot_arm_in_front_of_the_partner_hides_a_keypoint() -> None:
    """With the robot's meshes drawn, the arm raised between the eyes and the partner:
    the keypoints behind it get a low confidence and are not lifted (not given the arm's
    depth)."""
    from pps_bt.experiments.bench_perception import agent_parts, gaze_point, part_truth
    from pps_bt.sim import World, WorldConfig

    w = World(WorldConfig(seed=1, props=(), eyes_see_robot_meshes=True))
    try:
        w.set_joint_references({"r_shoulder_pitch": -1.4, "r_shoulder_roll": 0.25,
                                "r_shoulder_yaw": 0.6, "r_elbow": 1.2})
        w.set_gaze(gaze_point(w))
        for _ in range(75):
            w.step()
        opc = OPC(clock=lambda: w.time)
        detector = ProjectedKeypoints(truth=_truth(w), seed=1)
        node = PerceptionNode(w, opc, KeypointSkeletons(detector), RendererDepth())
        hidden: set[str] = set()
        errors: list[float] = []
        for _ in range(15):
            w.step()
            if "vision" not in node.tick() or node.last is None or node.last.left is None:
                continue
            frame = node.last.left
            assert frame.depth is not None
            (kp,) = detector.detect(frame)
            truth = _truth(w)(frame.time)["partner"]
            for name, uv, conf in zip(kp.names, kp.uv, kp.confidence, strict=True):
                u, v = int(round(uv[0])), int(round(uv[1]))
                z = float((truth[name] - frame.T_root_camera[:3, 3]) @ frame.T_root_camera[:3, 2])
                if frame.depth[v, u] < z - 0.15:  # the robot's arm in front
                    hidden.add(name)
                    assert conf < 0.7
            got = agent_parts(opc, "partner")
            t = part_truth(w.human.parts(frame.time))
            errors += [float(np.linalg.norm(p - t[n])) for n, p in got.items()]
            for name in hidden:
                assert name.replace("wrist", "hand") not in got
        assert hidden, "the arm hides no keypoint: move it"
        assert node.part_failures["low_confidence"] > 0
        assert isinstance(opc.get("partner"), Agent) and max(errors) < 0.20
    finally:
        w.close()


@pytest.mark.parametrize("mode", ["oracle", "rgbd"])
def test_partner_perception_gives_the_pps_the_perceived_partner(world: Any, mode: str) -> None:
    """What ``pps-bt experiment modulated-target --perception MODE`` feeds the PPS."""
    from pps_bt.experiments.bench_perception import partner_perception, partner_stimuli

    world.reset(seed=1)
    node, opc = partner_perception(world, mode, seed=1)
    world.set_gaze(world.human.parts()["head"][0])
    _run(world, node, 0.3)
    valence = {"head": 1.0, "left_hand": -0.5, "right_hand": -0.5}
    stimuli = {s.name: s for s in partner_stimuli(opc, valence, {"left_hand", "right_hand"})}
    assert "head" in stimuli and set(stimuli) <= set(valence)
    head = stimuli["head"]
    assert head.valence == 1.0 and not head.contactable and head.radius == pytest.approx(0.10)
    truth = world.human.parts()["head"][0]
    assert np.linalg.norm(head.p_root - truth) < 0.05
    with pytest.raises(ValueError, match="perception"):
        partner_perception(world, "lidar")


def test_the_experiment_cli_takes_a_perception_source() -> None:
    import argparse

    from pps_bt.experiments.experiment_cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["experiment", "modulated-target", "--out", "x",
                              "--perception", "stereo"])
    assert args.perception == "stereo"
    with pytest.raises(SystemExit):
        parser.parse_args(["experiment", "modulated-target", "--out", "x", "--perception", "x"])
