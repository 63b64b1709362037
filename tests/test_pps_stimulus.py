"""Stimulus validation and valence modulation (thesis Eq. 3.1, Eq. 4.2)."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError
from pps_bt.pps import Stimulus, StimulusError, modulate, modulation_gain


def make(**kw):
    base = dict(name="h", p_root=(0.1, 0.2, 0.3), radius=0.035, valence=0.0, contactable=False)
    base.update(kw)
    return Stimulus(**base)


def test_valid_stimulus_is_frozen_and_read_only():
    s = make(v_root=(0.0, -0.1, 0.0))
    assert s.p_root.tolist() == [0.1, 0.2, 0.3] and s.v_root.tolist() == [0.0, -0.1, 0.0]
    with pytest.raises(ValueError):
        s.p_root[0] = 1.0
    with pytest.raises(AttributeError):
        s.radius = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"p_root": (np.nan, 0, 0)}, "finite"),
        ({"p_root": (0, 0)}, "shape"),
        ({"p_root": "abc"}, "3 numbers"),
        ({"radius": -0.01}, "negative"),
        ({"radius": np.inf}, "finite"),
        ({"valence": 1.5}, r"outside \[-1, 1\]"),
        ({"valence": -1.01}, r"outside \[-1, 1\]"),
        ({"valence": np.nan}, "finite"),
        ({"valence": None}, "number"),
        ({"contactable": "yes"}, "True or False"),
        ({"contactable": None}, "True or False"),
        ({"name": ""}, "non-empty"),
        ({"v_root": (0, 0, np.nan)}, "finite"),
    ],
)
def test_bad_stimuli_are_rejected(kw, match):
    with pytest.raises(StimulusError, match=match) as err:
        make(**kw)
    assert isinstance(err.value, ConfigurationError)


def test_missing_field_is_rejected():
    with pytest.raises(TypeError, match="contactable"):
        Stimulus(name="h", p_root=(0, 0, 0), radius=0.0, valence=0.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="valence"):
        Stimulus("h", (0, 0, 0), 0.0)  # type: ignore[call-arg]


def test_eq_3_1_scales_activation():
    a = np.array([0.0, 0.2, 0.5, 0.8])
    np.testing.assert_allclose(modulate(a, -0.5), a * 0.5)
    np.testing.assert_allclose(modulate(a, 0.5), np.minimum(a * 1.5, 1.0))
    np.testing.assert_allclose(modulate(a, -1.0), 0.0)


@pytest.mark.parametrize(
    ("valence", "contactable", "gain"),
    [(-1.0, True, 0.0), (-0.5, True, 0.5), (0.5, True, 1.0), (1.0, True, 1.0),
     (-1.0, False, 1.0), (-0.5, False, 1.0), (0.5, False, 1.5), (1.0, False, 2.0)],
)
def test_eq_4_2_contactable_only_attenuates_others_only_amplify(valence, contactable, gain):
    assert float(modulation_gain(valence, contactable)) == pytest.approx(gain)
    assert make(valence=valence, contactable=contactable).gain == pytest.approx(gain)
    a = 0.3
    expected = min(a, a * (1 + valence)) if contactable else max(a, a * (1 + valence))
    assert float(modulate(a, valence, contactable)) == pytest.approx(min(expected, 1.0))


def test_modulation_rejects_bad_valence():
    with pytest.raises(StimulusError):
        modulation_gain(2.0, False)
    with pytest.raises(StimulusError):
        modulate(0.5, np.nan)


def test_stimuli_compare_by_value():
    assert make() == make() and hash(make()) == hash(make())
    assert make(valence=0.5) != make()
    assert make(v_root=(0, 0, 1.0)) != make()
    assert len({make(), make(), make(name="other")}) == 2
