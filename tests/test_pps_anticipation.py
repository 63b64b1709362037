"""Looking ahead along a stimulus's velocity (Stimulus.ahead): what the pursuit runs use."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.pps import LinkKinematics, PeripersonalSpace, Stimulus, StimulusError

POSE = {"r_elbow": 1.0, "r_shoulder_pitch": -0.5}


@pytest.fixture(scope="module")
def setting() -> tuple[PeripersonalSpace, dict[str, np.ndarray], np.ndarray, np.ndarray]:
    pps = PeripersonalSpace()
    poses = LinkKinematics().poses(POSE)
    skin = pps.pose(poses)
    i = skin.layout.index("r_palm_1")
    return pps, poses, skin.p_root[i], skin.n_root[i]


def test_ahead_moves_the_centre_by_velocity_times_lead() -> None:
    s = Stimulus("head", [0.1, 0.2, 0.3], 0.1, 1.0, False, v_root=[0.2, 0.0, -0.1])
    a = s.ahead(0.5)
    assert np.allclose(a.p_root, [0.2, 0.2, 0.25]) and a.name == "head@ahead"
    assert (a.radius, a.valence, a.contactable) == (0.1, 1.0, False)
    assert np.array_equal(a.ahead(0.0).p_root, a.p_root)
    with pytest.raises(StimulusError, match="no velocity"):
        Stimulus("head", [0.0, 0.0, 0.0], 0.1, 1.0, False).ahead(0.5)
    with pytest.raises(StimulusError, match="lead_s"):
        s.ahead(-0.1)


@pytest.mark.parametrize("speed_m_s", [0.1, 0.25])
def test_a_head_closing_in_is_felt_where_it_will_be(setting, speed_m_s: float) -> None:
    """A head 30 cm out on the palm's normal, closing at speed v: with the one 0.5 s ahead
    the palm responds as to a head at 30 - 50 v cm (it does not without), and never less."""
    pps, poses, p, n = setting
    v = -speed_m_s * n
    now = Stimulus("head", p + 0.40 * n, 0.1, 1.0, False, v_root=v)
    at = pps.evaluate(poses, [now]).activation_of("right", "hand")
    both = pps.evaluate(poses, [now, now.ahead(0.5)]).activation_of("right", "hand")
    there = Stimulus("head", p + (0.40 - 0.5 * speed_m_s) * n, 0.1, 1.0, False)
    expected = pps.evaluate(poses, [there]).activation_of("right", "hand")
    assert both == pytest.approx(expected, abs=1e-9) and both > at + 0.05


def test_a_head_moving_away_is_felt_where_it_is(setting) -> None:
    pps, poses, p, n = setting
    now = Stimulus("head", p + 0.30 * n, 0.1, 1.0, False, v_root=0.25 * n)
    at = pps.evaluate(poses, [now]).activation_of("right", "hand")
    both = pps.evaluate(poses, [now, now.ahead(0.5)]).activation_of("right", "hand")
    assert at > 0.1 and both == pytest.approx(at, abs=1e-12)
