"""The back-of-hand receptive fields (pps_bt.robot.skin, ``hand_back``) on the sim hand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pps_bt.pps import PeripersonalSpace, SkinLayout, Stimulus
from pps_bt.robot import all_taxels, taxels
from pps_bt.sim import World, WorldConfig

TOL_M = 2e-3  # a field lies on its geom's surface within this [m]


@pytest.fixture(scope="module")
def open_hand_world() -> World:
    world = World(WorldConfig(seed=0, eyes=False, props=()))
    world.reset(0)
    for _ in range(300):  # the hands settle open
        world.step()
    return world


def _hand_geoms(model: mujoco.MjModel, s: str) -> list[int]:
    names = [f"{s}_palm"] + [f"{s}_{f}_{k}" for f in ("index", "middle", "ring", "little")
                             for k in range(3)]
    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"icub/{n}") for n in names]


def _signed_distance(model: mujoco.MjModel, data: mujoco.MjData, g: int, p: np.ndarray
                     ) -> tuple[float, np.ndarray]:
    """Signed distance of ``p`` from box or capsule geom ``g`` [m], and its outward
    surface normal there (root frame)."""
    centre, R = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
    local = R.T @ (p - centre)
    size = model.geom_size[g]
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        q = np.abs(local) - size
        if (q <= 0).all():  # inside: the nearest face
            k = int(np.argmax(q))
            n = np.zeros(3)
            n[k] = np.sign(local[k])
            return float(q[k]), R @ n
        out = np.maximum(q, 0.0) * np.sign(local)
        return float(np.linalg.norm(out)), R @ (out / np.linalg.norm(out))
    radius, half = size[:2]
    axis_pt = np.array([0.0, 0.0, np.clip(local[2], -half, half)])
    out = local - axis_pt
    r = float(np.linalg.norm(out))
    return r - radius, R @ (out / r)


def test_counts_parts_and_order() -> None:
    back = taxels("right", "hand_back")
    assert len(back) == 26 and {t.part for t in back} == {"hand_back"}
    assert {t.link for t in back} == {taxels("right", "hand")[0].link}
    assert len(all_taxels(hand_back=True)) == 110
    assert len(all_taxels(fingertips=True, hand_back=True)) == 120
    layout = SkinLayout.default(fingertips=True, hand_back=True)
    assert ("left", "hand_back") in layout.parts and len(layout) == 120
    assert len(SkinLayout.default()) == 58  # the thesis


@pytest.mark.parametrize("side", ["right", "left"])
def test_fields_sit_on_the_open_hands_back_and_face_out(open_hand_world: World,
                                                        side: str) -> None:
    """Each field lies on the surface of the palm box or a finger capsule (2 mm), its
    normal is an outward normal there (1 cm out along it is 1 cm from the hand: on a face
    it is the face's normal, on an edge or a finger's end between the faces' normals), and
    only the bevels on the palm's side lean towards the palm (at most halfway)."""
    world = open_hand_world
    m, d = world.model, world.data
    poses = world.link_poses()
    s = side[0]
    geoms = _hand_geoms(m, s)
    palm_n = poses[f"{s}_hand_dh"][:3, 2] * (1.0 if side == "right" else -1.0)
    for tx in taxels(side, "hand_back"):  # type: ignore[arg-type]
        T = poses[tx.link]
        p, n = T[:3, :3] @ tx.p_link + T[:3, 3], T[:3, :3] @ tx.n_link
        dist, _ = min((_signed_distance(m, d, g, p) for g in geoms), key=lambda x: abs(x[0]))
        assert abs(dist) < TOL_M, (tx.name, dist)
        out = min(_signed_distance(m, d, g, p + 0.01 * n)[0] for g in geoms)
        assert abs(out - 0.01) < TOL_M / 2, (tx.name, out)
        palm_side = "_pad_" in tx.name or "bevel_palm" in tx.name
        assert palm_n @ n < (0.71 if palm_side else 1e-6), tx.name


def test_a_head_behind_the_hand_drives_the_hand_back_not_the_palm(
        open_hand_world: World) -> None:
    """A stimulus 15 cm behind the back of the right hand: the palm (58 taxels) does not
    see it, the back-of-hand part does, with its normal pointing away from the palm."""
    poses = open_hand_world.link_poses()
    (tx,) = [t for t in taxels("right", "hand_back") if t.name == "r_hand_back_2"]
    T = poses[tx.link]
    p, n = T[:3, :3] @ tx.p_link + T[:3, 3], T[:3, :3] @ tx.n_link
    head = Stimulus("partner/head", p + 0.25 * n, radius=0.10, valence=1.0, contactable=False)
    thesis = PeripersonalSpace(layout=SkinLayout.default())
    assert thesis.evaluate(poses, [head]).activation_of("right", "hand") < 0.2
    state = PeripersonalSpace(layout=SkinLayout.default(hand_back=True)).evaluate(poses, [head])
    point = state.point("right", "hand_back")
    assert point is not None and point.activation > 0.5
    assert point.n_root @ n > 0.9


@pytest.mark.parametrize("side", ["right", "left"])
def test_chest_fields_sit_on_the_chest_front_and_face_forward(side: str) -> None:
    """Each chest field lies on the sim's chest mesh (a ray from 3 cm in front meets it
    within 2 mm of the field), on its side's half, facing forward (root -x)."""
    world = World(WorldConfig(seed=0, eyes=False, props=(), randomise=False))
    world.reset(0)
    m, d = world.model, world.data
    chest_body = m.body("icub/chest").id
    (g,) = [g for g in range(m.ngeom) if m.geom_bodyid[g] == chest_body]
    T = world.link_poses()["chest"]
    ahead = np.array([-1.0, 0.0, 0.0])  # root frame: x points backwards
    for tx in taxels(side, "chest"):  # type: ignore[arg-type]
        assert tx.link == "chest" and tx.part == "chest"
        p, n = T[:3, :3] @ tx.p_link + T[:3, 3], T[:3, :3] @ tx.n_link
        dist = mujoco.mj_rayMesh(m, d, g, p + 0.03 * ahead, -ahead)
        assert abs(dist - 0.03) < TOL_M, (tx.name, dist)
        assert (p[1] > 0) == (side == "right"), tx.name
        assert n @ ahead > 0.3, tx.name
    world.close()


def test_a_head_from_any_side_of_the_fingers_is_seen(open_hand_world: World) -> None:
    """A 10 cm head 10 or 15 cm from the open right hand, from any of 300 directions that
    do not point back at the wrist (the forearm's fields face those), activates the hand's
    fields above the 0.1 threshold of the normalised rule; without the eight bevels the
    outer corners of the fingers (the side pursuit's gap) leave a share of them unseen."""
    world = open_hand_world
    m, d = world.model, world.data
    poses = world.link_poses()
    T = poses["r_hand_dh"]
    geoms = _hand_geoms(m, "r")
    n = 300
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    u_dh = np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)
    u_dh = u_dh[u_dh[:, 0] > -0.2]
    centre = T[:3, :3] @ np.array([0.0, 0.0, -0.01]) + T[:3, 3]
    with_bevels = PeripersonalSpace(layout=SkinLayout.default(fingertips=True, hand_back=True))
    bevels = {t.name for t in taxels("right", "hand_back") if "corner" in t.name
              or "bevel" in t.name}
    without = [t for t in all_taxels(fingertips=True, hand_back=True) if t.name[2:] not in
               {b[2:] for b in bevels}]
    no_bevels = PeripersonalSpace(layout=SkinLayout(tuple(without)))
    parts = ("hand", "fingertips", "hand_back")
    for gap in (0.10, 0.15):
        unseen_without = 0
        for u in u_dh @ T[:3, :3].T:
            lo, hi = 0.0, 0.6
            for _ in range(20):  # the head's centre along u where it is gap from the hand
                mid = 0.5 * (lo + hi)
                near = min(_signed_distance(m, d, g, centre + mid * u)[0] for g in geoms)
                lo, hi = (mid, hi) if near - 0.10 < gap else (lo, mid)
            head = [Stimulus("head", centre + lo * u, radius=0.10, valence=0.0,
                             contactable=False)]
            seen = with_bevels.evaluate(poses, head)
            assert max(seen.activation_of("right", p) for p in parts) > 0.1, (gap, u)
            old = no_bevels.evaluate(poses, head)
            unseen_without += max(old.activation_of("right", p) for p in parts) <= 0.1
        assert unseen_without > 0.05 * len(u_dh), (gap, unseen_without)
