"""The perception node and the OPC writer: rates, faults, lifetimes, two people, and the
partner written from a seeded sim scene within the measured accuracy."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, cast

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC, Agent
from pps_bt.perception import (
    KeypointSkeletons,
    NodeConfig,
    OracleSkeletons,
    PerceptionNode,
    ProjectedKeypoints,
    RendererDepth,
    Skeleton3D,
    SkeletonWriter,
    VisionInputs,
)
from pps_bt.pps.opc_stimuli import stimuli_from_opc
from pps_bt.robot import CameraFrame, RobotBackend

W, H = 320, 240
K = np.array([[257.3, 0.0, 160.0], [0.0, 257.3, 120.0], [0.0, 0.0, 1.0]])


def sk(person: str, parts: dict[str, tuple[float, float, float]], t: float) -> Skeleton3D:
    return Skeleton3D(person, {n: (np.array(p), 0.9) for n, p in parts.items()}, t)


def parts_of(opc: OPC, name: str) -> dict[str, tuple[float, ...]]:
    agent = opc.get(name)
    assert isinstance(agent, Agent)
    return {n: bp.position for n, bp in agent.body_parts.items()}


def test_writer_lifetime_expires_a_lost_track_and_drops_unseen_parts() -> None:
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    writer = SkeletonWriter(opc, lifetime_s=0.5)
    writer.write([sk("t1", {"head": (-1, 0, 0.5), "left_hand": (-0.5, 0.2, 0)}, 0.0)])
    assert set(parts_of(opc, "partner")) == {"head", "left_hand"}
    agent = opc.get("partner")
    assert agent.stamp is not None and agent.stamp.source == "perception.skeleton"
    now[0] = 0.3
    writer.write([sk("t1", {"head": (-1, 0, 0.5)}, 0.3)])
    assert set(parts_of(opc, "partner")) == {"head"}  # the hand is not kept frozen
    now[0] = 0.7
    writer.write([])
    assert "partner" in opc               # 0.4 s after the last sighting
    now[0] = 0.81
    writer.write([])
    assert "partner" not in opc           # expired, not frozen
    writer.write([sk("t2", {"head": (-1.2, 0, 0.5)}, 0.81)])
    assert "partner" in opc and opc.get("partner").properties["track"] == "t2"


def test_two_people_are_two_agents_and_reach_the_pps_apart() -> None:
    now = [0.0]
    opc = OPC(clock=lambda: now[0])
    writer = SkeletonWriter(opc)
    a = {"head": (-1.0, -0.4, 0.5), "right_hand": (-0.6, -0.3, 0.1)}
    b = {"head": (-1.2, 0.5, 0.6), "left_hand": (-0.7, 0.4, 0.1)}
    for i in range(3):
        now[0] = i / 30
        assert writer.write([sk("t1", a, now[0]), sk("t2", b, now[0])]) == ["partner",
                                                                          "person_2"]
    assert parts_of(opc, "partner") == {k: tuple(map(float, v)) for k, v in a.items()}
    assert parts_of(opc, "person_2") == {k: tuple(map(float, v)) for k, v in b.items()}
    names = sorted(s.name for s in stimuli_from_opc(opc))
    assert names == ["partner/head", "partner/right_hand", "person_2/head", "person_2/left_hand"]


class FakeRobot:
    """A backend with two cameras whose next frames a test scripts."""

    camera_names = ("left_eye", "right_eye")

    def __init__(self) -> None:
        self.time = 0.0
        self.mode = "ok"
        rng = np.random.default_rng(0)
        self.image = rng.integers(30, 220, (H, W, 3), dtype=np.uint8)

    def camera(self, name: str, depth: bool = False) -> CameraFrame:
        if self.mode == "missing":
            raise RuntimeError("no frame on the port")
        image = {"black": np.zeros_like(self.image),
                 "saturated": np.full_like(self.image, 255)}.get(self.mode, self.image)
        t = self.time - 1.0 if self.mode == "stale" else self.time
        d = np.full((H, W), 1.0, dtype=np.float32) if depth else None
        return CameraFrame(name, image, K, np.eye(4), t, d)


def fake_node(stages: Any = ()) -> tuple[FakeRobot, OPC, PerceptionNode]:
    robot = FakeRobot()
    opc = OPC(clock=lambda: robot.time)
    truth = {"p": {"head": (0.0, -0.3, 1.2), "left_shoulder": (0.1, -0.1, 1.2)}}
    people = OracleSkeletons(lambda t: truth, camera="left_eye")
    node = PerceptionNode(cast(RobotBackend, robot), opc, people, RendererDepth(),
                          NodeConfig(lifetime_s=0.2), stages)
    return robot, opc, node


class Recorder:
    def __init__(self) -> None:
        self.calls: list[VisionInputs] = []

    def process(self, inputs: VisionInputs) -> None:
        self.calls.append(inputs)


def ticks(robot: FakeRobot, node: PerceptionNode, seconds: float) -> Iterator[list[str]]:
    for _ in range(round(seconds / 0.02)):
        yield node.tick(robot.time)
        robot.time = round(robot.time + 0.02, 6)


@pytest.mark.parametrize("mode, reason", [("black", "black_frame"),
                                          ("saturated", "saturated_frame"),
                                          ("missing", "missing_frame"), ("stale", "stale_frame")])
def test_bad_frames_are_counted_and_the_track_expires(mode: str, reason: str) -> None:
    robot, opc, node = fake_node()
    list(ticks(robot, node, 0.2))
    assert "partner" in opc and node.frame_failures == {}
    robot.mode = mode
    list(ticks(robot, node, 0.4))
    assert node.frame_failures[reason] > 5
    assert "partner" not in opc  # no frozen track
    robot.mode = "ok"
    list(ticks(robot, node, 0.1))
    assert "partner" in opc


def test_stages_run_at_their_own_rate_without_blocking() -> None:
    every_frame, touch = Recorder(), Recorder()
    robot, opc, node = fake_node([every_frame])
    node.add_stage(touch, period_s=0.01, name="touch")
    ran = list(ticks(robot, node, 1.0))
    vision = sum("vision" in r for r in ran)
    assert vision == 30  # 30 Hz frames on 50 Hz ticks: the first tick after each 1/30 s
    assert len(every_frame.calls) == vision and all(c.fresh for c in every_frame.calls)
    assert len(touch.calls) == 50  # at most once a tick
    assert every_frame.calls[-1].skeletons[0].person == "p"
    assert every_frame.calls[-1].opc is opc and every_frame.calls[-1].depth is not None
    assert set(node.timings) >= {"camera", "depth", "people", "opc", "touch", "Recorder"}


def test_bad_configuration_is_refused() -> None:
    robot = FakeRobot()
    people = OracleSkeletons(lambda t: {})
    with pytest.raises(ConfigurationError, match="no camera 'nose_cam'"):
        PerceptionNode(cast(RobotBackend, robot), OPC(), people,
                       config=NodeConfig(right_camera="nose_cam"))
    node = PerceptionNode(cast(RobotBackend, robot), OPC(), people)
    with pytest.raises(ConfigurationError, match="not a PerceptionStage"):
        node.add_stage(cast(Any, object()))
    with pytest.raises(ConfigurationError, match="period_s"):
        node.add_stage(Recorder(), period_s=0.0)
    with pytest.raises(ConfigurationError, match="vision_period_s"):
        NodeConfig(vision_period_s=float("nan"))
    with pytest.raises(ConfigurationError, match="lifetime_s"):
        SkeletonWriter(OPC(), lifetime_s=0.0)


# ---------------------------------------------------------------- the simulated scene

@pytest.fixture(scope="module")
def world() -> Iterator[Any]:
    from pps_bt.sim import World, WorldConfig

    w = World(WorldConfig(seed=4))
    yield w
    w.close()


def run_scene(world: Any, seconds: float, gaze: Any) -> tuple[OPC, PerceptionNode, list[float]]:
    from pps_bt.experiments.bench_perception import agent_parts, keypoint_truth, part_truth

    opc = OPC(clock=lambda: world.time)
    detector = ProjectedKeypoints(
        truth=lambda t: {"partner": keypoint_truth(world.human.parts(t))}, seed=4)
    node = PerceptionNode(world, opc, KeypointSkeletons(detector), RendererDepth())
    world.set_gaze(gaze)
    errors: list[float] = []
    for _ in range(round(seconds / world.control_dt)):
        world.step()
        if "vision" in node.tick() and node.last is not None:
            truth = part_truth(world.human.parts(node.last.time))
            for name, p in agent_parts(opc, "partner").items():
                errors.append(float(np.linalg.norm(p - truth[name])))
    return opc, node, errors


def test_node_writes_the_partner_from_the_eyes_within_the_measured_accuracy(world: Any) -> None:
    from pps_bt.experiments.bench_perception import gaze_point
    from pps_bt.sim import motion

    world.reset(seed=4)
    world.human.play(motion.offer((-0.45, 0.1, 0.1), start=0.2, speed=0.4))
    opc, node, errors = run_scene(world, 1.2, gaze_point(world))
    parts = opc.get("partner")
    assert isinstance(parts, Agent)
    assert {"head", "shoulder_center", "left_shoulder", "right_shoulder", "left_elbow",
            "right_elbow"} <= set(parts.body_parts)
    # bench perception --quick: median 1.1 cm, p95 4.1 cm over 265 frames
    assert np.median(errors) < 0.03 and np.percentile(errors, 95) < 0.08
    assert max(errors) < 0.20  # nothing invented
    assert node.frames >= 25 and node.frame_failures == {}
    stimuli = stimuli_from_opc(opc)  # the PPS reads the perceived partner
    assert any(s.name == "partner/head" for s in stimuli)


def test_partner_half_out_of_view_gives_no_invented_part(world: Any) -> None:
    world.reset(seed=5)
    head = world.human.parts()["head"][0]
    opc, node, errors = run_scene(world, 0.8, head + np.array([0.0, -0.45, 0.0]))
    assert node.frames > 10
    assert errors and max(errors) < 0.20
    frame = world.camera("left_eye")
    seen = set(parts_of(opc, "partner")) if "partner" in opc else set()
    truth = world.human.parts()
    for name in seen:  # every part written is in the image
        u, v = frame.project(truth[name][0])
        assert -10 <= u <= W + 10 and -10 <= v <= H + 10
    assert len(seen) < 14
