"""The simulated world: model, grasps, skin, eyes, determinism and bad input."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.robot import all_taxels, arm_joint_names, joint_limits, taxels
from pps_bt.sim import (
    HOME_POSTURE,
    MotionError,
    UnknownNameError,
    UnknownPropError,
    World,
    WorldConfig,
    motion,
)
from pps_bt.sim.clock import MultiRateClock


@pytest.fixture(scope="module")
def world() -> World:
    w = World(WorldConfig(seed=0, randomise=False))
    yield w
    w.close()


@pytest.fixture(scope="module")
def bottle_world() -> World:
    w = World(WorldConfig(seed=0, randomise=False, props=("bottle",)))
    yield w
    w.close()


# ---------------------------------------------------------------------------- the model


def test_model_has_the_urdf_joints_and_limits(world: World) -> None:
    limits = joint_limits()
    info = {j["name"]: j for j in world.info()["joints"]}
    for side in ("right", "left"):
        for name in arm_joint_names(side, with_torso=True):
            assert name in info and info[name]["servoed"]
            np.testing.assert_allclose(info[name]["range_rad"], limits[name], atol=1e-6)
    # e.g. the elbow cannot straighten: q = 0 is outside its range (DESIGN.md §3).
    assert limits["r_elbow"][0] > 0.2
    # legs are frozen: no leg joint in the simulated robot
    assert not any("knee" in n or "hip" in n for n in info)
    assert len(world.joint_names) == 20


def test_robot_root_frame_is_world_and_matches_pinocchio(world: World) -> None:
    import pinocchio as pin

    from pps_bt.robot import pinocchio_model

    world.reset()
    model = pinocchio_model()
    data = model.createData()
    q = pin.neutral(model)
    for name, value in HOME_POSTURE.items():
        q[model.idx_qs[model.getJointId(name)]] = value
    pin.framesForwardKinematics(model, data, q)
    mujoco.mj_kinematics(world.model, world.data)
    for link in ("r_hand", "r_forearm", "l_hand", "head"):
        T_pin = data.oMf[model.getFrameId(link)]
        np.testing.assert_allclose(world.link_pose(link)[:3, 3], T_pin.translation, atol=1e-5)


def test_servos_track_targets_within_limits(world: World) -> None:
    world.reset()
    target = dict(HOME_POSTURE, r_elbow=0.9, r_shoulder_pitch=-0.8)
    world.set_joint_references(target)
    for _ in range(60):
        world.step()
    q = world.joint_positions(["r_elbow", "r_shoulder_pitch"])
    assert q == pytest.approx({"r_elbow": 0.9, "r_shoulder_pitch": -0.8}, abs=0.02)
    # references beyond the URDF limit are clipped to it
    world.set_joint_references({"r_elbow": 5.0})
    assert world.joint_references()["r_elbow"] == pytest.approx(joint_limits()["r_elbow"][1])


# ---------------------------------------------------------------------------- grasping


def _grasp_and_lift(w: World, fingers: dict[str, float]) -> tuple[dict[str, int], float]:
    """Put the bottle against the right palm, close ``fingers``, lift the hand 10 cm.

    Gravity is off while the fingers close (the bottle would fall while it is placed), on
    for the lift. Returns contacts per finger and the bottle's distance from the palm after.
    """
    w.reset()
    for _ in range(10):
        w.step()
    T = w.hand_pose("right")
    centre = T[:3, 3] + T[:3, :3] @ np.array([-0.012, 0.0, 0.0])
    normal, across = T[:3, 2], T[:3, 1]
    R = np.column_stack([normal, np.cross(across, normal), across])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    w.set_prop_pose("bottle", centre + normal * 0.031, quat)
    gravity = w.model.opt.gravity.copy()
    w.model.opt.gravity[:] = 0.0
    try:
        w.set_fingers("right", fingers)
        for _ in range(40):
            w.step()
    finally:
        w.model.opt.gravity[:] = gravity
    bottle = w.model.body("bottle/body").id
    touching = {}
    for finger in ("thumb", "index", "middle", "ring", "little"):
        geoms = {
            w.model.geom(f"icub/r_{finger}_{k}").id
            for k in range(3)
            if _has_geom(w, f"icub/r_{finger}_{k}")
        }
        touching[finger] = sum(
            1
            for c in w.data.contact[: w.data.ncon]
            if ({c.geom1, c.geom2} & geoms)
            and bottle in (w.model.geom_bodyid[c.geom1], w.model.geom_bodyid[c.geom2])
        )
    h0 = w.link_pose("r_hand")[2, 3]
    q0 = w.joint_references()["r_shoulder_pitch"]
    q = q0
    for _ in range(200):  # raise the arm at ~0.2 rad/s until the hand is 10 cm higher
        if w.link_pose("r_hand")[2, 3] - h0 >= 0.10:
            break
        q -= 0.004
        w.set_joint_references({"r_shoulder_pitch": q})
        w.step()
    for _ in range(25):
        w.step()
    lifted = w.link_pose("r_hand")[2, 3] - h0
    assert lifted > 0.095, f"the arm lifted the hand only {lifted:.3f} m"
    T = w.hand_pose("right")
    return touching, float(np.linalg.norm(w.prop_pose("bottle")[:3, 3] - T[:3, 3]))


def _has_geom(w: World, name: str) -> bool:
    try:
        w.model.geom(name)
        return True
    except KeyError:
        return False


def test_every_finger_closes_on_the_bottle_and_holds_it_when_lifted(bottle_world: World) -> None:
    touching, distance = _grasp_and_lift(
        bottle_world, dict.fromkeys(("thumb", "index", "middle", "ring", "little"), 1.0)
    )
    assert all(n > 0 for n in touching.values()), touching
    assert distance < 0.06, f"bottle {distance:.3f} m from the palm after the lift"


@pytest.mark.parametrize("fingers", [{"index": 1.0}, {"thumb": 0.0}], ids=["index-only", "open"])
def test_a_wrong_grasp_drops_the_bottle(bottle_world: World, fingers: dict[str, float]) -> None:
    _, distance = _grasp_and_lift(bottle_world, fingers)
    assert distance > 0.08, f"a wrong grasp held the bottle ({distance:.3f} m from the palm)"


# ---------------------------------------------------------------------------- skin


def test_each_taxel_reports_a_probe_press_and_nothing_far_away(world: World) -> None:
    world.reset()
    for _ in range(5):
        world.step()
    assert len(world.taxel_names) == 58
    assert all(v == 0.0 for v in world.taxel_forces().values())
    for name in world.taxel_names:
        site = world.model.site(f"icub/{name}").id
        p = world.data.site_xpos[site].copy()
        n = world.data.site_xmat[site].reshape(3, 3)[:, 2].copy()
        probe = world.model.geom("probe").id

        def robot_body(c: mujoco.MjContact, probe: int = probe) -> bool:
            other = c.geom2 if c.geom1 == probe else c.geom1
            return world.model.body(world.model.geom_bodyid[other]).name.startswith("icub/")

        depth = None
        for d in np.arange(0.03, -0.03, -0.001):  # approach along the normal to first touch
            world.set_probe(p + n * (0.01 + d))
            mujoco.mj_forward(world.model, world.data)
            if any(
                probe in (c.geom1, c.geom2) and robot_body(c)
                for c in world.data.contact[: world.data.ncon]
            ):
                depth = d
                break
        assert depth is not None, f"the probe never touched the robot above {name}"
        world.set_probe(p + n * (0.01 + depth - 0.001))
        active: set[str] = set()
        for _ in range(3):
            world.step()
            active |= {k for k, v in world.taxel_forces().items() if v > 0}
        assert name in active, f"{name} did not report the probe"
        for other in active:
            q = world.data.site_xpos[world.model.site(f"icub/{other}").id]
            assert np.linalg.norm(q - p) < 0.06, f"{other} fired for a press on {name}"
        world.set_probe(None)
        for _ in range(3):
            world.step()
    assert all(v == 0.0 for v in world.taxel_forces().values())
    assert all(0.0 <= v <= 1.0 for v in world.skin_pressures().values())


# ---------------------------------------------------------------------------- eyes


def test_eye_cameras_see_the_partner_head_when_it_stands_in_front(world: World) -> None:
    world.reset()
    head = world.model.geom("human_head").id
    world.set_joint_references({"neck_pitch": 0.3})
    for _ in range(25):
        world.step()
    for side in ("left", "right"):
        seg = world.render(f"icub/{side}_eye", segmentation=True)
        assert seg.shape[:2] == (240, 320)
        assert (seg[..., 0] == head).sum() > 200, f"{side} eye does not see the head"
    world.human.play(motion.walk_to(-2.5, 2.5, 0.0, speed=1.5))
    for _ in range(150):
        world.step()
    assert (world.render("icub/left_eye", segmentation=True)[..., 0] == head).sum() == 0


def test_eye_intrinsics_and_baseline(world: World) -> None:
    world.reset()
    cams = {c["name"]: c for c in world.info()["cameras"]}
    for eye in (cams["icub/left_eye"], cams["icub/right_eye"]):
        assert (eye["width"], eye["height"]) == (320, 240)
        assert eye["K"][0][2] == 160 and eye["K"][1][2] == 120
        assert eye["K"][0][0] == pytest.approx(120 / np.tan(np.deg2rad(25)))
    pl = world.data.cam_xpos[world.model.camera("icub/left_eye").id]
    pr = world.data.cam_xpos[world.model.camera("icub/right_eye").id]
    assert np.linalg.norm(pl - pr) == pytest.approx(0.068, abs=1e-3)


# ---------------------------------------------------------------------------- partner


def test_partner_offers_the_held_object_and_collides_for_real() -> None:
    w = World(WorldConfig(seed=3, randomise=False, partner_holds="duck"))
    target = (-0.62, 0.05, 0.05)
    w.human.play(motion.offer(target, start=0.2, speed=0.4))
    for _ in range(200):
        w.step()
    hand = w.human.parts()["right_hand"][0]
    np.testing.assert_allclose(hand, target, atol=1e-6)
    assert w.human.holding()["right"] == "duck"
    assert np.linalg.norm(w.prop_pose("duck")[:3, 3] - hand) < 0.1
    # released, the duck falls
    w.human.play(motion.release("duck", "right", time=w.time + 0.05))
    for _ in range(40):
        w.step()
    assert w.human.holding()["right"] is None
    assert w.prop_pose("duck")[2, 3] < hand[2] - 0.1
    w.close()


def test_partner_left_hand_pushes_the_robot_arm() -> None:
    w = World(WorldConfig(seed=0, randomise=False, props=(), partner_seated=False))
    for _ in range(5):
        w.step()
    forearm = w.link_pose("r_forearm")[:3, 3]
    w.human.play(motion.walk_to(-0.75, 0.1, 0.0, speed=1.0))
    w.human.play(
        motion.block_with_left_hand(
            forearm + np.array([0.0, 0.05, 0.0]), start=1.0, speed=0.5, hold=1.5
        )
    )
    moved = 0.0
    touched = False
    for _ in range(200):
        w.step()
        moved = max(moved, float(np.linalg.norm(w.link_pose("r_forearm")[:3, 3] - forearm)))
        touched |= any(v > 0 for k, v in w.taxel_forces().items() if k.startswith("r_"))
    assert touched and moved > 0.01
    w.close()


# ---------------------------------------------------------------------------- determinism


def _run(seed: int, steps: int = 100) -> np.ndarray:
    w = World(WorldConfig(seed=seed, partner_holds="duck"))
    w.human.play(motion.jitter(motion.offer((-0.62, 0.0, 0.05), start=0.3), w.rng))
    q = np.array([HOME_POSTURE[j] for j in w.joint_names])
    for k in range(steps):
        q[w.joint_names.index("r_shoulder_pitch")] = -0.55 - 0.3 * np.sin(0.05 * k)
        w.step(q)
    state = np.concatenate([w.data.qpos, w.data.qvel, w.data.mocap_pos.ravel()])
    w.close()
    return state


def test_same_seed_same_state_bit_for_bit_different_seed_differs() -> None:
    # 100 control steps = 1000 physics steps
    a, b, c = _run(7), _run(7), _run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_clock_streams_fire_at_their_rates() -> None:
    clock = MultiRateClock(0.002, {"touch": 0.01, "vision": 1 / 30})
    times: dict[str, list[float]] = {"touch": [], "vision": []}
    for _ in range(500):  # one second
        for name in clock.advance():
            times[name].append(round(clock.time, 6))
    # one sample on the first tick, then one per period, never drifting
    assert len(times["touch"]) == 101 and len(times["vision"]) == 31
    assert times["vision"][:4] == [0.002, 0.034, 0.068, 0.1]
    assert times["touch"][1:3] == [0.01, 0.02]
    with pytest.raises(ConfigurationError, match="shorter than the physics step"):
        MultiRateClock(0.002, {"touch": 0.001})


# ---------------------------------------------------------------------------- bad input


def test_bad_arguments_raise_clear_errors(world: World) -> None:
    world.reset()
    with pytest.raises(UnknownPropError, match="known props"):
        WorldConfig(props=("octopus", "banana"))
    with pytest.raises(UnknownPropError, match="this world has"):
        world.prop_pose("banana")
    with pytest.raises(MotionError, match="not finite"):
        motion.move_hand("right", (np.nan, 0.0, 0.0))
    with pytest.raises(MotionError, match="outside the workspace"):
        world.human.play(motion.move_hand("right", (-0.6, 0.0, 5.0)))
    with pytest.raises(MotionError, match="beyond its reach"):
        world.human.play(motion.move_hand("right", (0.5, 0.0, 0.2)))
    with pytest.raises(MotionError, match="speed"):
        motion.walk_to(-1.0, 0.0, speed=0.0)
    before = world.joint_references()
    with pytest.raises(ConfigurationError, match="nothing was applied"):
        world.set_joint_references({"r_elbow": 1.0, "r_shoulder_pitch": float("nan")})
    assert world.joint_references() == before
    with pytest.raises(UnknownNameError, match="servoed joints"):
        world.set_joint_references({"r_elbw": 1.0})
    with pytest.raises(UnknownNameError, match="cameras"):
        world.render("no_such_camera")
    with pytest.raises(ConfigurationError, match="shape"):
        world.step(np.zeros(3))
    with pytest.raises(ConfigurationError, match=r"\[0, 1\]"):
        world.set_hand_closure("right", 1.5)
    with pytest.raises(MotionError, match="unknown prop"):
        world.human.play(motion.grab("banana"))
    assert not world.human.schedule.motions("right_hand")


def test_taxel_layout_matches_the_design() -> None:
    forearm = taxels("right", "forearm")
    palm = taxels("right", "hand")
    assert len(forearm) == 24 and len(palm) == 5
    assert [t.skin_id for t in forearm][:3] == [3, 15, 27]
    assert all(np.isclose(np.linalg.norm(t.n_link), 1.0) for t in forearm + palm)
    tips = taxels("right", "fingertips")
    assert len(tips) == 5 and {t.link for t in tips} == {palm[0].link}
    assert {t.part for t in tips} == {"fingertips"}
    assert len(all_taxels()) == 58 and len(all_taxels(fingertips=True)) == 68


@pytest.mark.parametrize("side", ["right", "left"])
def test_fingertip_fields_sit_on_the_open_hands_distal_phalanges(world: World, side) -> None:
    """Each fingertip field lies on its distal phalanx's surface (1 mm), facing out."""
    world.reset(0)
    for _ in range(300):  # the hand settles open (thumb at its rest posture)
        world.step()
    m, d = world.model, world.data
    poses = world.link_poses()
    s = side[0]
    for tx in taxels(side, "fingertips"):
        T = poses[tx.link]
        p, n = T[:3, :3] @ tx.p_link + T[:3, 3], T[:3, :3] @ tx.n_link
        digit = tx.name.rsplit("_", 1)[-1]
        body = m.body(f"icub/{s}_{digit}_{1 if digit == 'thumb' else 2}").id
        (g,) = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body]
        centre, R = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
        radius, half = m.geom_size[g][:2]
        local = R.T @ (p - centre)
        axis_pt = np.array([0.0, 0.0, np.clip(local[2], -half, half)])
        out = local - axis_pt
        assert abs(np.linalg.norm(out) - radius) < 1e-3, tx.name
        assert (R @ out / np.linalg.norm(out)) @ n > 0.99, tx.name


def test_partner_leans_its_head_in_sits_and_stands(world: World) -> None:
    world.reset()
    seated_head = world.human.parts()["head"][0].copy()
    target = np.array([-0.45, 0.0, 0.35])
    world.human.play(motion.lean_head_in(target, start=0.1, speed=0.3, hold=1.0))
    closest = np.inf
    for _ in range(150):
        world.step()
        closest = min(closest, float(np.linalg.norm(world.human.parts()["head"][0] - target)))
    assert closest < 0.6 * np.linalg.norm(seated_head - target)
    for _ in range(150):  # back upright after the hold
        world.step()
    np.testing.assert_allclose(world.human.parts()["head"][0], seated_head, atol=1e-6)
    world.human.play(motion.stand_up(start=world.time))
    for _ in range(100):
        world.step()
    assert world.human.parts()["head"][0][2] > seated_head[2] + 0.3
