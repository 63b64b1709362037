"""PPS on the simulated world: the sim's link poses, skin pressures and partner feed it."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.pps import LinkKinematics, Stimulus


@pytest.fixture(scope="module")
def world():
    from pps_bt.sim.world import World

    w = World()
    w.reset(seed=0)
    yield w
    w.close()


def test_same_taxels_and_link_frames_as_pinocchio(world, pps):
    assert set(world.taxel_names) == set(pps.layout.names)
    kin = LinkKinematics()
    q = world.joint_positions()  # torso, neck, arms; the legs stay at 0
    expected = kin.poses(q)
    got = world.link_poses()
    for link, T in expected.items():
        np.testing.assert_allclose(got[link], T, atol=1e-5)  # 10 µm, sim float noise


def test_probe_press_gives_one_tactile_point_there(world, pps):
    skin = pps.pose(world.link_poses())
    i = pps.layout.index("r_forearm_skin_7")
    world.set_probe(skin.p_root[i] + 0.003 * skin.n_root[i])  # 1 cm probe, 2 mm into the skin
    for _ in range(3):
        world.step()
    pressures = world.skin_pressures()
    points = pps.tactile_points(world.link_poses(), pressures)
    assert len(points) == 1
    (pt,) = points
    assert (pt.side, pt.part, pt.link, pt.tactile) == ("right", "forearm", "r_forearm", True)
    assert np.linalg.norm(pt.p_root - skin.p_root[i]) < 0.025
    assert pt.activation == pytest.approx(max(pressures.values()))
    # the same probe, seen, threatens the same body part
    probe = Stimulus("probe", skin.p_root[i] + 0.003 * skin.n_root[i], 0.005, 0.0, False)
    state = pps.evaluate(world.link_poses(), [probe])
    assert state.point("right", "forearm") is not None
    world.set_probe(None)
    for _ in range(3):
        world.step()
    assert pps.tactile_points(world.link_poses(), world.skin_pressures()) == ()


def test_partner_parts_as_stimuli(world, pps):
    parts = world.human.parts()
    stimuli = [Stimulus(f"partner/{name}", c, r, 0.0, False) for name, (c, r) in parts.items()]
    state = pps.evaluate(world.link_poses(), stimuli)
    assert state.taxel_activation.shape == (58,)
    assert len(state.stimulus_names) == len(parts)
    # every taxel reports the activation of its best stimulus
    pairs = pps.pair_activations(state.skin, stimuli)
    np.testing.assert_allclose(state.taxel_activation, pairs.max(axis=1))


def test_fingertip_fields_are_their_own_body_part(world):
    """With fingertips, a stimulus ahead of the open fingers activates the fingertip part
    (its own P_C and n_C), while the palm 9 cm behind stays below threshold."""
    from pps_bt.pps import PeripersonalSpace, SkinLayout

    pps = PeripersonalSpace(layout=SkinLayout.default(fingertips=True))
    assert len(pps.layout) == 68
    assert ("right", "fingertips") in pps.layout.parts
    skin = pps.pose(world.link_poses())
    i = pps.layout.index("r_fingertip_middle")
    centre = skin.p_root[i] + (0.08 + 0.035) * skin.n_root[i]  # hand 8 cm off the tip
    state = pps.evaluate(world.link_poses(), [Stimulus("hand", centre, 0.035, 0.0, False)])
    tip = state.point("right", "fingertips")
    assert tip is not None and tip.activation > 0.4 and tip.link == "r_hand"
    assert tip.n_root @ skin.n_root[i] > 0.9
    assert state.point("right", "hand") is None
    # the thesis' layout does not see it at all
    plain = PeripersonalSpace().evaluate(world.link_poses(),
                                         [Stimulus("hand", centre, 0.035, 0.0, False)])
    assert plain.point("right", "hand") is None
