"""The teachable object recogniser: teach, rename, forget, persistence with the OPC."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pps_bt.knowledge import OPC
from pps_bt.perception import ObjectObservation
from pps_bt.perception.learned.errors import WeightsError
from pps_bt.perception.learned.recogniser import (
    EMBEDDING_DIM,
    LearnedRecogniser,
    RLSMemory,
    crop_box,
    default_object_weights,
    memory_path,
)
from pps_bt.perception.recognition import UNKNOWN


def _mugs(n: int, seed: int) -> np.ndarray:
    """Crops of a thing no prop looks like: a magenta mug with a white band, on wood."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, 48, 48, 3), np.uint8)
    for i in range(n):
        im = np.full((48, 48, 3), (120, 85, 50), np.uint8)
        im = np.clip(im + rng.normal(0, 8, im.shape), 0, 255).astype(np.uint8)
        x0, y0 = rng.integers(8, 14, 2)
        w, h = rng.integers(20, 26, 2)
        shade = rng.uniform(0.8, 1.1)
        cv2.rectangle(im, (int(x0), int(y0)), (int(x0 + w), int(y0 + h)),
                      tuple(int(c * shade) for c in (220, 40, 200)), -1)
        cv2.rectangle(im, (int(x0), int(y0 + h // 2)), (int(x0 + w), int(y0 + h // 2 + 3)),
                      (240, 240, 240), -1)
        cv2.circle(im, (int(x0 + w + 3), int(y0 + h // 2)), 5,
                   tuple(int(c * shade) for c in (220, 40, 200)), 2)
        out[i] = im
    return out


def test_teaching_a_class_changes_predictions_and_survives_a_restart(tmp_path: Path) -> None:
    opc = OPC(tmp_path / "opc.sqlite", clock=lambda: 0.0)
    rec = LearnedRecogniser.for_opc(opc)
    path = memory_path(opc)
    assert path is not None and path.parent == tmp_path
    assert "mug" not in rec.classes and {"duck", "box"} <= set(rec.classes)
    test = _mugs(12, 1)
    before = [label for label, _ in rec.classify(test)]
    assert before.count("mug") == 0
    rec.teach("mug", list(_mugs(5, 0)))               # "this is a mug", five views
    after = [label for label, _ in rec.classify(test)]
    assert after.count("mug") >= 11, after
    assert path.exists()
    opc.close()
    # a restart: a new OPC on the same file, a new recogniser
    opc2 = OPC(tmp_path / "opc.sqlite", clock=lambda: 0.0)
    rec2 = LearnedRecogniser.for_opc(opc2)
    assert rec2.memory.count("mug") == 5
    assert [label for label, _ in rec2.classify(test)] == after
    rec2.rename("mug", "cup")
    assert "mug" not in rec2.classes
    assert [label for label, _ in rec2.classify(test)].count("cup") >= 11
    rec2.forget("cup")
    rec3 = LearnedRecogniser.for_opc(opc2)
    assert "cup" not in rec3.classes
    assert [label for label, _ in rec3.classify(test)].count("cup") == 0
    opc2.close()


def test_an_in_memory_opc_keeps_no_file_and_teaching_stays_in_process() -> None:
    assert memory_path(OPC(clock=lambda: 0.0)) is None
    rec = LearnedRecogniser.for_opc(OPC(clock=lambda: 0.0))
    rec.teach("mug", _mugs(3, 2))
    assert rec.memory.count("mug") == 3
    assert "mug" not in LearnedRecogniser().classes


def test_the_recogniser_labels_an_observation_from_its_image_box() -> None:
    rec = LearnedRecogniser()
    rec.teach("mug", _mugs(5, 0))
    image = np.full((240, 320, 3), (120, 85, 50), np.uint8)
    image[100:148, 200:248] = _mugs(1, 9)[0]
    obs = ObjectObservation(np.zeros(3), np.full(3, 0.05), np.full(3, 0.5),
                            np.zeros(36), 0.0, np.zeros((0, 3), np.float32),
                            (205, 105, 243, 143), "left_eye", 0.0)
    with pytest.raises(Exception, match="needs the frame's image"):
        rec.recognise(obs)
    got = rec.recognise(obs, image)
    assert got.label == "mug" and got.confidence > 0.5
    assert set(got.scores) == set(rec.classes)
    assert crop_box(image, (205, 105, 243, 143)).shape == (48, 48, 3)


def test_the_rls_memory_is_exact_ridge_and_balances_classes() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(0, 1, (200, EMBEDDING_DIM)) + 2.0 * np.eye(EMBEDDING_DIM)[0]
    b = rng.normal(0, 1, (4, EMBEDDING_DIM)) + 2.0 * np.eye(EMBEDDING_DIM)[1]
    mem = RLSMemory(ridge=0.5)
    mem.add("a", a)
    mem.add("b", b)
    # the closed form with each class weighted by mean count / its count
    x = np.vstack([a, b])
    y = np.zeros((204, 2))
    y[:200, 0] = 1
    y[200:, 1] = 1
    w = np.r_[np.full(200, 102 / 200), np.full(4, 102 / 4)]
    ref = np.linalg.solve(x.T @ (w[:, None] * x) + 0.5 * 102 * np.eye(EMBEDDING_DIM),
                          x.T @ (w[:, None] * y))
    np.testing.assert_allclose(mem.weights(), ref, rtol=1e-8, atol=1e-10)
    assert [p for p, _ in mem.predict(b)] == ["b"] * 4
    assert mem.predict(np.zeros((1, EMBEDDING_DIM)))[0][0] == UNKNOWN
    with pytest.raises(Exception, match="no class"):
        mem.forget("c")


def test_corrupt_or_mismatched_recogniser_files_raise_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "opc.sqlite.objects.npz"
    bad.write_bytes(b"garbage")
    with pytest.raises(WeightsError, match="delete it"):
        LearnedRecogniser(memory=bad)
    arrays = RLSMemory().to_arrays()
    arrays["gram"] = np.zeros((1, 10, 10))
    arrays["total"] = np.zeros((1, 10))
    arrays["count"] = np.array([1])
    arrays["names"] = np.array(["x"])
    np.savez(tmp_path / "other.npz", **arrays)
    with pytest.raises(WeightsError, match="features"):
        RLSMemory.load(tmp_path / "other.npz")
    weights = tmp_path / "objects.pt"
    weights.write_bytes(default_object_weights().read_bytes()[:3000])
    with pytest.raises(WeightsError, match="damaged"):
        LearnedRecogniser(weights)
