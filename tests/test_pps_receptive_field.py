"""Receptive field: thesis numbers (§3.2.3, Fig. 3.3), geometry, tables, files, learning."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pps_bt.errors import ConfigurationError, PPSBTError
from pps_bt.pps import (
    UNIFORM_NEGATIVE,
    UNIFORM_POSITIVE,
    HistogramFileError,
    ReceptiveField,
    ReceptiveFieldError,
    modulate,
    modulation_gain,
)

HAND_RADIUS_M = 0.035


@pytest.fixture(scope="module")
def rf() -> ReceptiveField:
    return ReceptiveField.uniform()


@pytest.mark.parametrize(
    ("valence", "contactable", "skin_cm", "apex_to_hand_cm"),
    [(0.0, False, 19.2, 28.6), (-0.5, True, 11.1, 20.5), (1.0, False, 23.6, 33.0)],
)
def test_threshold_crossings_match_thesis(rf, valence, contactable, skin_cm, apex_to_hand_cm):
    gain = float(modulation_gain(valence, contactable))
    d = rf.crossing_distance(0.2, gain)
    assert d * 100 == pytest.approx(skin_cm, abs=0.5)
    assert (d + rf.apex_offset_m + HAND_RADIUS_M) * 100 == pytest.approx(apex_to_hand_cm, abs=0.5)
    # the thesis' rounded reading of Fig. 3.3: roughly 30, 23, 35 cm
    rough = {0.0: 30, -0.5: 23, 1.0: 35}[valence]
    assert abs((d + rf.apex_offset_m + HAND_RADIUS_M) * 100 - rough) < 2.6
    # just inside the crossing the modulated activation is above 0.2, just outside below
    assert modulate(rf.parzen(d - 0.002), valence, contactable) > 0.2
    assert modulate(rf.parzen(d + 0.002), valence, contactable) < 0.2


def test_uniform_histogram_and_geometry(rf):
    assert rf.n_bins == 20
    assert rf.bin_width_m == pytest.approx(0.025)
    np.testing.assert_allclose(rf.bin_starts_m, -0.05 + 0.025 * np.arange(20))
    assert rf.positive.tolist() == list(UNIFORM_POSITIVE)
    assert rf.negative.tolist() == list(UNIFORM_NEGATIVE)
    assert math.degrees(rf.half_angle_rad) == pytest.approx(50.0)
    assert rf.skin_radius_m == pytest.approx(0.07, abs=0.001)  # "7 cm wide at the skin"
    with pytest.raises(ValueError):
        rf.positive[0] = 1.0  # read-only


def test_parzen_peak_is_one_and_decays(rf):
    d = np.linspace(-0.05, 0.45, 5001)
    a = rf.parzen(d)
    assert a.max() == pytest.approx(1.0, abs=1e-6)
    assert d[a.argmax()] < 0.0  # peak behind the skin, near the 555 bin
    assert a[-1] < 1e-3
    tail = a[d > 0.0]
    assert np.all(np.diff(tail) <= 1e-12)  # monotone beyond the skin
    assert rf.parzen(0.46) == 0.0 and rf.parzen(-0.06) == 0.0


def test_table_matches_exact_parzen(rf):
    rng = np.random.default_rng(1)
    d = rng.uniform(-0.05, 0.45, 20000)
    np.testing.assert_allclose(rf.activation(d), rf.parzen(d), atol=1e-4)
    assert rf.activation(np.inf) == 0.0 and rf.activation(np.nan) == 0.0
    assert rf.activation(0.5) == 0.0 and rf.activation(-0.2) == 0.0


def test_sector_geometry(rf):
    tan = math.tan(rf.half_angle_rad)
    # on the normal: distance = height above skin minus radius
    assert rf.sector_distance([0, 0, 0.2], 0.035) == pytest.approx(0.165)
    # at the skin plane the sector is 7 cm in radius
    assert np.isfinite(rf.sector_distance([0.069, 0.0, 0.0]))
    assert rf.sector_distance([0.071, 0.0, 0.0]) == np.inf
    # the cone boundary through the apex, at z = 0.2
    edge = (0.2 + rf.apex_offset_m) * tan
    assert np.isfinite(rf.sector_distance([0.0, edge - 1e-4, 0.2]))
    assert rf.sector_distance([0.0, edge + 1e-4, 0.2]) == np.inf
    # behind the skin: negative, until 5 cm behind
    assert rf.sector_distance([0, 0, -0.03]) == pytest.approx(-0.03)
    assert rf.sector_distance([0, 0, -0.06]) == np.inf
    assert rf.sector_distance([0, 0, 0.46]) == np.inf
    # the radius moves the sphere's near point into range
    assert rf.sector_distance([0, 0, 0.48], 0.05) == pytest.approx(0.43)
    assert float(rf.activation(rf.sector_distance([0.3, 0.0, 0.05]))) == 0.0  # outside: 0


def test_save_load_round_trip(tmp_path, rf):
    path = rf.save(tmp_path / "rf.json")
    back = ReceptiveField.load(path)
    assert back == rf
    d = np.linspace(-0.05, 0.45, 101)
    np.testing.assert_array_equal(back.activation(d), rf.activation(d))
    learned = rf.with_samples([0.3, 0.31, 0.32], [True, True, True])
    learned.save(tmp_path / "learned.json")
    assert ReceptiveField.load(tmp_path / "learned.json") == learned
    assert learned != rf


@pytest.mark.parametrize(
    "content",
    [
        "not json {",
        "[1, 2, 3]",
        json.dumps({"format": "something-else", "version": 1}),
        json.dumps({"format": "pps-bt-receptive-field", "version": 99}),
        json.dumps({"format": "pps-bt-receptive-field", "version": 1, "positive": [1, 2]}),
    ],
)
def test_malformed_files_are_rejected(tmp_path, content):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(HistogramFileError) as err:
        ReceptiveField.load(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    ("key", "value"),
    [("positive", [1.0] * 19), ("negative", [-1.0] * 20), ("positive", ["a"] * 20),
     ("half_angle_rad", 2.0), ("distance_range_m", [0.4, 0.1]), ("positive", [0.0] * 20)],
)
def test_bad_values_in_files_are_rejected(tmp_path, rf, key, value):
    data = rf.to_dict()
    data[key] = value
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(HistogramFileError):
        ReceptiveField.load(path)


def test_missing_file(tmp_path):
    with pytest.raises(HistogramFileError, match="cannot read"):
        ReceptiveField.load(tmp_path / "absent.json")


def test_errors_belong_to_the_tree():
    with pytest.raises(ReceptiveFieldError) as err:
        ReceptiveField(np.ones(20), np.ones(19))
    assert isinstance(err.value, PPSBTError) and isinstance(err.value, ConfigurationError)
    with pytest.raises(ReceptiveFieldError, match="no positive"):
        ReceptiveField(np.zeros(20), np.ones(20))
    with pytest.raises(ReceptiveFieldError):
        ReceptiveField(np.full(20, np.nan), np.ones(20))
    with pytest.raises(ReceptiveFieldError, match="time-to-contact"):
        ReceptiveField.uniform().activation(0.1, 1.0)


def test_learning_raises_activation_where_touches_happen(rf):
    far = 0.35
    before = float(rf.parzen(far))
    learned = rf.with_samples(np.full(200, far), np.ones(200, dtype=bool))
    assert float(learned.parzen(far)) > before + 0.1
    misses = rf.with_samples(np.full(500, 0.0), np.zeros(500, dtype=bool))
    # more negatives at the skin lower the skin bin's weight relative to the others
    assert misses.negative[2] == rf.negative[2] + 500
    assert float(misses.parzen(0.0)) < float(rf.parzen(0.0))
    with pytest.raises(ReceptiveFieldError):
        rf.with_samples([0.1], [True], ttc_s=[1.0])
    with pytest.raises(ReceptiveFieldError):
        rf.with_samples([0.1, 0.2], [True])


def test_time_to_contact_field():
    # 2D histogram: close in time -> likely touch, far in time -> unlikely; same in distance
    n_t = 10
    pos = np.outer(np.array(UNIFORM_POSITIVE) + 50, np.linspace(1.0, 0.05, n_t))
    neg = np.full((20, n_t), 100.0)
    field = ReceptiveField(pos, neg, ttc_range_s=(0.0, 3.0))
    assert field.has_ttc and field.n_ttc_bins == 10
    soon = float(field.activation(0.15, 0.2))
    late = float(field.activation(0.15, 2.8))
    assert soon > late + 0.1
    np.testing.assert_allclose(field.activation(np.array([0.1, 0.2]), np.array([0.5, 1.0])),
                               field.parzen(np.array([0.1, 0.2]), np.array([0.5, 1.0])), atol=5e-3)
    # no time given: the distance marginal, a valid 1D activation
    assert 0.0 < float(field.activation(0.15)) <= 1.0
    never = float(field.activation(0.15, np.inf))
    assert never == pytest.approx(float(field.activation(0.15, 3.0)))
    with pytest.raises(ReceptiveFieldError):
        field.activation(0.1, np.nan)
    # learning in 2D: misses late in time lower the late response, not the early one
    learned = field.with_samples(np.full(400, 0.15), np.zeros(400, dtype=bool), np.full(400, 2.8))
    assert float(learned.parzen(0.15, 2.8)) < 0.9 * float(field.parzen(0.15, 2.8))
    assert float(learned.parzen(0.15, 0.2)) == pytest.approx(float(field.parzen(0.15, 0.2)))
    assert learned.negative[:, -1].sum() == field.negative[:, -1].sum() + 400
    with pytest.raises(ReceptiveFieldError, match="ttc_s"):
        field.with_samples([0.1], [True])
