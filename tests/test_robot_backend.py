"""The backend protocol: CameraFrame, and sim.World implementing every member for real."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.pps import PeripersonalSpace
from pps_bt.robot import (
    NECK_JOINTS,
    CameraFrame,
    RobotBackend,
    all_taxels,
    fixed_frame,
    pinocchio_model,
)
from pps_bt.sim import HOME_POSTURE, World, WorldConfig


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    w = World(WorldConfig(seed=0, randomise=False))
    yield w
    w.close()


def _settle(robot: RobotBackend, seconds: float) -> None:
    for _ in range(round(seconds / robot.control_dt)):
        robot.step()


# ---------------------------------------------------------------------------- CameraFrame


def _frame(**kw: object) -> CameraFrame:
    args: dict[str, object] = {
        "name": "left_eye",
        "image": np.zeros((4, 6, 3), np.uint8),
        "K": [[10.0, 0.0, 3.0], [0.0, 10.0, 2.0], [0.0, 0.0, 1.0]],
        "T_root_camera": np.eye(4),
        "time": 1.5,
    }
    args.update(kw)
    return CameraFrame(**args)  # type: ignore[arg-type]


def test_camera_frame_is_read_only_and_projects_with_opencv_conventions() -> None:
    f = _frame(depth=np.ones((4, 6)))
    for a in (f.image, f.K, f.T_root_camera, f.depth):
        assert a is not None and not a.flags.writeable
    assert f.depth is not None and f.depth.dtype == np.float32
    # on the optical axis: the principal point; x right, y down in the image
    np.testing.assert_allclose(f.project([0.0, 0.0, 2.0]), [3.0, 2.0])
    np.testing.assert_allclose(f.project([[0.2, 0.0, 2.0], [0.0, 0.2, 2.0]]), [[4, 2], [3, 3]])
    assert np.isnan(f.project([0.0, 0.0, -1.0])).all()  # behind the camera


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"image": np.zeros((4, 6), np.uint8)}, "image"),
        ({"image": np.zeros((4, 6, 3))}, "uint8"),
        ({"K": np.eye(4)}, "K"),
        ({"T_root_camera": np.full((4, 4), np.nan)}, "T_root_camera"),
        ({"depth": np.ones((3, 6))}, "depth"),
        ({"time": float("nan")}, "time"),
    ],
)
def test_camera_frame_refuses_bad_values(bad: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        _frame(**bad)


# ---------------------------------------------------------------------------- the sim backend


def test_world_is_a_robot_backend(world: World) -> None:
    assert isinstance(world, RobotBackend)
    assert not isinstance(object(), RobotBackend)


def test_time_joints_and_references(world: World) -> None:
    robot: RobotBackend = world
    world.reset()
    assert robot.time == 0.0 and robot.control_dt == 0.02
    assert len(robot.joint_names) == 20 and robot.joint_names[:3] == (
        "torso_pitch", "torso_roll", "torso_yaw")
    q0 = robot.joint_positions()
    assert tuple(q0) == robot.joint_names
    assert q0 == pytest.approx({j: HOME_POSTURE[j] for j in robot.joint_names})
    robot.set_joint_references({"r_elbow": 1.2, "l_shoulder_pitch": -0.3})
    robot.step()
    assert robot.time == pytest.approx(0.02)
    v = robot.joint_velocities(["r_elbow", "l_shoulder_pitch", "torso_yaw"])
    assert v["r_elbow"] < -1.0 and v["l_shoulder_pitch"] > 1.0
    assert abs(v["torso_yaw"]) < 0.1  # only the arms' reaction
    q1 = robot.joint_positions(["r_elbow"])["r_elbow"]
    assert q1 < HOME_POSTURE["r_elbow"] - 0.01  # moving towards its reference
    _settle(robot, 1.2)
    q = robot.joint_positions(["r_elbow", "l_shoulder_pitch"])
    assert q == pytest.approx({"r_elbow": 1.2, "l_shoulder_pitch": -0.3}, abs=0.02)
    assert max(abs(x) for x in robot.joint_velocities().values()) < 0.05  # at rest
    # unknown names are refused with the known ones listed, and nothing is applied
    before = world.joint_references()
    with pytest.raises(ConfigurationError, match="r_shoulder_pitch"):
        robot.set_joint_references({"r_elbow": 1.0, "r_elbw": 1.0})
    assert world.joint_references() == before
    with pytest.raises(ConfigurationError, match="joints: .*'r_elbow'"):
        robot.joint_positions(["r_elbw"])
    with pytest.raises(ConfigurationError, match="not a string"):
        robot.joint_velocities("r_elbow")


def test_link_and_hand_poses_match_pinocchio(world: World) -> None:
    import pinocchio as pin

    robot: RobotBackend = world
    world.reset()
    robot.set_joint_references({"torso_yaw": 0.3, "r_elbow": 1.0, "l_wrist_pitch": 0.4})
    for _ in range(5):  # mid-motion: poses and joint positions are of the same instant
        robot.step()
    model = pinocchio_model()
    data = model.createData()
    q = pin.neutral(model)
    for name, value in robot.joint_positions().items():
        q[model.idx_qs[model.getJointId(name)]] = value
    pin.framesForwardKinematics(model, data, q)
    poses = robot.link_poses()
    for link in ("chest", "head", "r_forearm", "l_hand"):
        np.testing.assert_allclose(poses[link], data.oMf[model.getFrameId(link)].homogeneous,
                                   atol=1e-5)  # the MJCF's 9 digits
    for side in ("right", "left"):
        frame = f"{side[0]}_hand_dh_frame"
        T = robot.hand_pose(side)
        np.testing.assert_allclose(T, data.oMf[model.getFrameId(frame)].homogeneous, atol=1e-5)
        np.testing.assert_allclose(T, poses[f"{side[0]}_hand"] @ fixed_frame(frame)[1])
    with pytest.raises(ConfigurationError, match="'right' or 'left'"):
        world.hand_pose("middle")  # type: ignore[arg-type]


def test_cameras_give_images_intrinsics_and_opencv_poses(world: World) -> None:
    robot: RobotBackend = world
    world.reset()
    robot.step()
    assert robot.camera_names == ("left_eye", "right_eye")
    left, right = (robot.camera(n, depth=True) for n in robot.camera_names)
    f = 120 / np.tan(np.deg2rad(25))
    for frame in (left, right):
        assert frame.image.shape == (240, 320, 3) and frame.image.dtype == np.uint8
        assert frame.image.std() > 5  # a scene, not a blank
        np.testing.assert_allclose(frame.K, [[f, 0, 160], [0, f, 120], [0, 0, 1]])
        assert frame.time == robot.time
        assert frame.depth is not None and frame.depth.shape == (240, 320)
        assert 0.05 < float(np.median(frame.depth)) < 5.0
        R = frame.T_root_camera[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        # OpenCV: z forward (the iCub looks along -x of the root), y down, x to its right
        assert R[:, 2] @ [-1.0, 0.0, 0.0] > 0.5 and R[:, 2] @ [0.0, 0.0, 1.0] < 0.0  # down
        assert R[:, 1] @ [0.0, 0.0, 1.0] < -0.5 and R[:, 0] @ [0.0, 1.0, 0.0] > 0.99
    baseline = right.T_root_camera[:3, 3] - left.T_root_camera[:3, 3]
    np.testing.assert_allclose(left.T_root_camera[:3, :3].T @ baseline, [0.068, 0, 0], atol=1e-3)
    assert robot.camera("left_eye").depth is None
    with pytest.raises(ConfigurationError, match="cameras: .*left_eye"):
        robot.camera("overview")


def _centroid(world: World, eye: str, geom: str) -> np.ndarray:
    """Pixel centroid (u, v) of a geom in an eye's segmentation image (ground truth)."""
    seg = world.render(f"icub/{eye}", segmentation=True)
    v, u = np.nonzero((seg[..., 0] == world.model.geom(geom).id)
                      & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM))
    assert len(u) > 20, f"{geom} is not in the {eye} image"
    return np.array([u.mean(), v.mean()])


@pytest.mark.parametrize("where", ["partner_head", "probe_right", "probe_left_low"])
def test_gaze_centres_the_point_between_the_eyes(world: World, where: str) -> None:
    robot: RobotBackend = world
    world.reset()
    if where == "partner_head":
        p, geom = world.human.parts()["head"][0], "human_head"
    else:
        p = np.array([-0.45, 0.15, 0.25] if where == "probe_right" else [-0.40, -0.12, 0.12])
        world.set_probe(p)
        geom = "probe"
    robot.set_gaze(p)
    _settle(robot, 1.2)
    frames = [robot.camera(n) for n in robot.camera_names]
    uv = np.array([f.project(p) for f in frames])
    # the cyclopean axis goes through the point: each eye sees it half the baseline off
    # its centre, horizontally, and the two offsets cancel
    np.testing.assert_allclose(uv.mean(axis=0), [160.0, 120.0], atol=1.0)
    depth = (frames[0].T_root_camera[:3, :3].T @ (p - frames[0].T_root_camera[:3, 3]))[2]
    assert uv[0, 0] - 160 == pytest.approx(frames[0].K[0, 0] * 0.034 / depth, abs=1.0)
    # and what the eyes render is where K and T_root_camera project it
    for f, (u, v) in zip(frames, uv, strict=True):
        np.testing.assert_allclose(_centroid(world, f.name, geom), [u, v], atol=1.5)
    if where == "partner_head":  # depth along the optical axis: the sphere's near surface
        left = robot.camera("left_eye", depth=True)
        assert left.depth is not None
        u, v = np.round(uv[0]).astype(int)
        radius = world.human.parts()["head"][1]
        assert left.depth[v, u] == pytest.approx(depth - radius, abs=0.01)
    world.set_probe(None)


def test_gaze_owns_the_neck_until_released(world: World) -> None:
    robot: RobotBackend = world
    world.reset()
    p = world.human.parts()["head"][0]
    robot.set_gaze(p)
    robot.set_joint_references({"torso_yaw": 0.4})  # turning the torso turns the head ...
    _settle(robot, 1.5)
    neck = world.joint_references()
    assert abs(neck["neck_yaw"]) > 0.3  # ... and the neck turns back to keep the point
    frames = [robot.camera(n) for n in robot.camera_names]
    np.testing.assert_allclose(np.mean([f.project(p) for f in frames], axis=0), [160, 120],
                               atol=1.0)
    with pytest.raises(ConfigurationError, match="set_gaze\\(None\\)"):
        robot.set_joint_references({"neck_pitch": 0.0, "r_elbow": 1.0})
    assert world.joint_references() == neck
    with pytest.raises(ConfigurationError, match="neck"):
        world.step(np.array([world.joint_references()[j] + 0.1 for j in world.joint_names]))
    # beyond the neck's reach: as close as the limits allow
    robot.set_gaze([-0.4, 0.0, -2.0])
    assert world.joint_references()["neck_pitch"] == pytest.approx(-0.6981317, abs=1e-6)
    robot.set_gaze(None)
    robot.set_joint_references({"neck_pitch": -0.2})
    robot.step()
    assert world.joint_references()["neck_pitch"] == -0.2
    with pytest.raises(ConfigurationError, match="finite 3-vector"):
        robot.set_gaze([0.0, np.nan, 0.0])
    assert {j: world.joint_references()[j] for j in NECK_JOINTS}["neck_pitch"] == -0.2


def test_skin_pressures_and_hand_closure(world: World, pps: PeripersonalSpace) -> None:
    robot: RobotBackend = world
    world.reset()
    robot.step()
    pressures = robot.skin_pressures()
    assert set(pressures) == {t.name for t in all_taxels()}
    assert all(v == 0.0 for v in pressures.values())
    skin = pps.pose(robot.link_poses())
    i = pps.layout.index("r_forearm_skin_7")
    world.set_probe(skin.p_root[i] + 0.002 * skin.n_root[i])  # 1 cm probe, 3 mm in
    for _ in range(3):
        robot.step()
    pressures = robot.skin_pressures()
    assert 0.0 < pressures["r_forearm_skin_7"] <= 1.0
    assert all(0.0 <= v <= 1.0 for v in pressures.values())
    world.set_probe(None)
    # closing the right hand curls its index tip towards the palm (DH +z for the right hand)
    def tip() -> np.ndarray:
        T = robot.hand_pose("right")
        p_hand: np.ndarray = T[:3, :3].T @ (robot.link_poses()["r_index_2"][:3, 3] - T[:3, 3])
        return p_hand

    open_tip = tip()
    robot.set_hand_closure("right", 1.0)
    _settle(robot, 0.6)
    closed_tip = tip()
    assert closed_tip[2] - open_tip[2] > 0.02 and closed_tip[0] < open_tip[0] - 0.02
    with pytest.raises(ConfigurationError, match=r"\[0, 1\]"):
        robot.set_hand_closure("left", -0.1)

