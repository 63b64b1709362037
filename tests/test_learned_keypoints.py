"""The learned keypoint detector: training, the shipped weights, weight-file errors, ONNX."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pps_bt.errors import PPSBTError
from pps_bt.experiments.learned_cli import train_keypoints_command
from pps_bt.perception import KEYPOINT_NAMES, KeypointSkeletons
from pps_bt.perception.learned.dataset import (
    DATASET_VERSION,
    load_keypoints,
    write_manifest,
    write_shard,
)
from pps_bt.perception.learned.detector import (
    COCO17_NAMES,
    LearnedKeypoints,
    ModelSpec,
    OnnxKeypoints,
    coco_to_pps,
    default_weights,
    export_onnx,
)
from pps_bt.perception.learned.errors import DatasetError, WeightsError
from pps_bt.perception.learned.keypoint_net import (
    KeypointNet,
    TrainConfig,
    load_weights,
    pck,
)
from pps_bt.robot import CameraFrame

K = np.array([[257.3, 0, 160], [0, 257.3, 120], [0, 0, 1.0]])


def _stick_figures(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Synthetic frames: a figure of 14 coloured discs on a noisy background, labelled."""
    rng = np.random.default_rng(seed)
    images = rng.integers(40, 90, (n, 240, 320, 3), dtype=np.uint8)
    uv = np.zeros((n, len(KEYPOINT_NAMES), 2), np.float32)
    colours = rng.integers(120, 255, (len(KEYPOINT_NAMES), 3))
    for i in range(n):
        centre = rng.uniform([100, 80], [220, 160])
        offsets = np.stack([np.linspace(-60, 60, 14), np.tile([-40, 40], 7)], axis=1)
        uv[i] = centre + offsets[:, ::-1] * rng.uniform(0.8, 1.1)
        for k, (u, v) in enumerate(uv[i]):
            cv2.circle(images[i], (int(round(u)), int(round(v))), 6,
                       tuple(int(c) for c in colours[k]), -1)
    return images, uv, np.full(uv.shape[:2], 2, np.int8)


def test_training_runs_end_to_end_and_the_loss_falls(tmp_path: Path) -> None:
    n = 40
    images, uv, vis = _stick_figures(n, 0)
    data = tmp_path / "data"
    data.mkdir()
    write_shard(data / "shard_000.npz", {"image": images, "uv": uv, "vis": vis,
                                         "world": (np.arange(n) >= 32).astype(int),
                                         "camera": np.array(["left_eye"] * n),
                                         "K": np.repeat(K[None], n, axis=0)})
    write_manifest(data, {"kind": "keypoints", "version": DATASET_VERSION, "seed": 7,
                          "count": n, "shards": [{"file": "shard_000.npz", "count": n}],
                          "keypoint_names": list(KEYPOINT_NAMES), "command": "synthetic"})
    assert len(load_keypoints(data)) == n
    out = tmp_path / "w" / "kp.pt"
    cfg = TrainConfig(epochs=6, batch=8, lr=1e-2, crop=(64, 48), widths=(8, 16, 16), pad=8)
    metrics = train_keypoints_command(data, out, config=cfg, verbose=False)
    assert len(metrics["loss_per_epoch"]) == 6
    # the same 32 training frames, unaugmented, before and after training
    assert metrics["probe_loss_after"] < 0.8 * metrics["probe_loss_before"], metrics
    assert metrics["val_frames"] == 8           # the last world is held out
    assert metrics["dataset"]["seed"] == 7
    assert (tmp_path / "w" / "kp.json").exists() and (tmp_path / "w" / "kp.onnx").exists()
    det = LearnedKeypoints(out)
    assert det.meta["recipe"]["epochs"] == 6
    net, meta = load_weights(out)
    assert meta["loss_per_epoch"] == metrics["loss_per_epoch"]
    uv_torch, _ = LearnedKeypoints(out, engine="torch").keypoints(images[0])
    np.testing.assert_allclose(det.keypoints(images[0])[0], uv_torch, atol=1e-2)
    assert net.pad == 8 and det.edge_margin_px == metrics["edge_margin_px"]
    # fine-tuning starts from those weights and keeps their provenance
    tuned = train_keypoints_command(data, tmp_path / "w" / "tuned.pt", verbose=False,
                                    config=TrainConfig(epochs=1, batch=8, lr=1e-3,
                                                       crop=(64, 48), pad=8, init=str(out)))
    assert tuned["init_weights"]["recipe"]["epochs"] == 6
    assert tuned["probe_loss_before"] == pytest.approx(metrics["probe_loss_after"], rel=1e-4)


def test_a_dataset_of_another_kind_or_version_is_refused(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="pps-bt dataset keypoints"):
        load_keypoints(tmp_path)
    write_manifest(tmp_path, {"kind": "keypoints", "version": DATASET_VERSION + 1})
    with pytest.raises(DatasetError, match="regenerate"):
        load_keypoints(tmp_path)


@pytest.fixture(scope="module")
def held_out() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A held-out sim test set: a partner, textures and poses the training never saw."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from pps_bt.experiments.keypoint_dataset import keypoint_frames

    frames = [r for r in keypoint_frames(10, seed=424242, frames_per_world=10, progress=False)
              if "image" in r]
    return (np.stack([f["image"] for f in frames]), np.stack([f["uv"] for f in frames]),
            np.stack([f["vis"] for f in frames]))


def test_the_shipped_weights_find_the_keypoints_of_held_out_frames(held_out) -> None:
    images, uv, vis = held_out
    det = LearnedKeypoints()
    assert det.meta["keypoint_names"] == list(KEYPOINT_NAMES)
    got = [det.keypoints(im) for im in images]
    pred = np.stack([g[0] for g in got])
    conf = np.stack([g[1] for g in got])
    score = pck(pred, uv, vis)
    assert score["count"] >= 40
    # the goal is 95 % (`pps-bt bench perception`, learned_keypoints_pck10_pct); the
    # shipped weights fall short of it on the wrists (docs/perception.md, "Measured")
    assert score["pck10_pct"] >= 85.0, score
    assert score["median_px"] <= 3.0, score
    # visible keypoints are confident enough for the lifting (0.7)
    assert np.median(conf[vis == 2]) >= 0.7


def test_a_head_just_beyond_the_top_edge_is_not_reported(held_out) -> None:
    """The shipped network's maps reach past the image: a head 4 px above the top edge
    (the frame shifted up) peaks there and is not reported (the unpadded network
    reported a third of such heads inside the image)."""
    images, uv, vis = held_out
    det = LearnedKeypoints()
    k = KEYPOINT_NAMES.index("head")
    seen = [i for i in range(len(images)) if vis[i, k] == 2]
    assert len(seen) >= 5
    for i in seen:
        dy = int(round(uv[i, k, 1])) + 4
        shifted = np.concatenate([images[i, dy:], np.repeat(images[i, -1:], dy, axis=0)])
        frame = CameraFrame("left_eye", shifted, K, np.eye(4), 0.0)
        reported = {n for kp in det.detect(frame) for n, c in zip(kp.names, kp.confidence,
                                                                  strict=True) if c >= 0.7}
        assert "head" not in reported, i
        assert "left_shoulder" in reported or "right_shoulder" in reported


def test_onnx_runtime_and_opencv_give_the_torch_keypoints(held_out, tmp_path: Path) -> None:
    image = held_out[0][0]
    net, meta = load_weights(default_weights())
    path = tmp_path / "kp.onnx"
    export_onnx(net, path, ModelSpec(calibration=meta["confidence_calibration"]))
    ref_uv, ref_c = LearnedKeypoints(engine="torch").keypoints(image)
    for engine in ("onnxruntime", "opencv"):
        uv, c = OnnxKeypoints(path, engine=engine).keypoints(image)  # spec from metadata
        np.testing.assert_allclose(uv, ref_uv, atol=1e-2)
        np.testing.assert_allclose(c, ref_c, atol=1e-4)
    frame = CameraFrame("left_eye", image, K, np.eye(4), 1.5)
    (kp,) = LearnedKeypoints().detect(frame)
    assert kp.camera == "left_eye" and kp.time == 1.5
    assert set(kp.names) <= set(KEYPOINT_NAMES)


def test_the_pipeline_runs_the_learned_detector_by_default() -> None:
    assert isinstance(KeypointSkeletons().detector, LearnedKeypoints)
    black = CameraFrame("left_eye", np.zeros((240, 320, 3), np.uint8), K, np.eye(4), 0.0)
    assert LearnedKeypoints().detect(black) == []


def test_corrupt_or_mismatched_weight_files_raise_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file at all")
    with pytest.raises(WeightsError, match="damaged") as info:
        LearnedKeypoints(bad)
    assert isinstance(info.value, PPSBTError)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(default_weights().read_bytes()[:5000])
    with pytest.raises(WeightsError, match="damaged"):
        load_weights(truncated)
    with pytest.raises(WeightsError, match="not found"):
        LearnedKeypoints(tmp_path / "missing.pt")
    # weights of another architecture under a file that names this one
    net = KeypointNet(widths=(8, 16, 16))
    blob = {"format": "pps-bt-keypoint-net", "version": 1,
            "arch": json.dumps({"keypoints": 14, "widths": [12, 24, 48]}),
            "state_dict": net.state_dict(), "meta": json.dumps({})}
    torch.save(blob, tmp_path / "mismatch.pt")
    with pytest.raises(WeightsError, match="do not match"):
        load_weights(tmp_path / "mismatch.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(WeightsError, match="not a pps-bt-keypoint-net"):
        load_weights(tmp_path / "other.pt")
    (tmp_path / "bad.onnx").write_bytes(b"\x00garbage")
    with pytest.raises(WeightsError):
        OnnxKeypoints(tmp_path / "bad.onnx")


class _FixedCoco(torch.nn.Module):
    """A stand-in COCO pose model: 17 heatmap logits peaked at fixed cells."""

    def __init__(self, cells: np.ndarray) -> None:
        super().__init__()
        maps = torch.full((1, 17, 30, 40), -8.0)
        for k, (x, y) in enumerate(cells):
            maps[0, k, y, x] = 4.0
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                maps[0, k, y + dy, x + dx] = 1.0
        self.register_buffer("maps", maps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.maps + 0.0 * x.mean()


def test_a_coco_onnx_model_plugs_in_with_the_keypoint_mapping(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    cells = rng.integers(2, 28, (17, 2))
    model = _FixedCoco(cells)
    path = tmp_path / "coco.onnx"
    torch.onnx.export(model, (torch.zeros(1, 3, 96, 128),), str(path), opset_version=17,
                      input_names=["input"], dynamo=False)
    spec = ModelSpec(input_size=(128, 96), layout="coco17", channel_order="BGR")
    det = OnnxKeypoints(path, spec)
    image = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    uv, conf = det.keypoints(image)
    cell_uv = (cells + 0.5) * 8.0 - 0.5               # 40 x 30 maps on a 320 x 240 image
    idx = {n: i for i, n in enumerate(COCO17_NAMES)}
    for name in ("left_wrist", "right_knee", "left_shoulder"):
        np.testing.assert_allclose(uv[KEYPOINT_NAMES.index(name)], cell_uv[idx[name]],
                                   atol=1e-3)
    centre = (cell_uv[idx["left_shoulder"]] + cell_uv[idx["right_shoulder"]]) / 2
    np.testing.assert_allclose(uv[KEYPOINT_NAMES.index("shoulder_center")], centre, atol=1e-3)
    ears = (cell_uv[idx["left_ear"]] + cell_uv[idx["right_ear"]]) / 2
    np.testing.assert_allclose(uv[KEYPOINT_NAMES.index("head")], ears, atol=1e-3)
    assert (conf > 0.9).all()
    # an unseen ear: the head comes from the face keypoints that are seen
    c17 = np.ones(17)
    c17[idx["left_ear"]] = 0.0
    uv14, c14 = coco_to_pps(cell_uv, c17)
    face = cell_uv[[idx["nose"], idx["left_eye"], idx["right_eye"]]].mean(axis=0)
    np.testing.assert_allclose(uv14[0], face)
    assert c14[0] == 1.0


def test_the_shipped_metrics_say_how_they_were_made() -> None:
    meta = json.loads(default_weights().with_suffix(".json").read_text())
    assert meta["command"].startswith("pps-bt train keypoints")
    assert meta["dataset"]["command"].startswith("pps-bt dataset keypoints")
    assert meta["loss_per_epoch"][-1] < meta["loss_per_epoch"][0]
    assert default_weights().stat().st_size < 5e6
    # a fine-tune of the recipe's unpadded weights, padded, with its calibrated margin
    assert meta["recipe"]["pad"] == 8 and "--init" in meta["command"]
    assert meta["init_weights"]["command"].startswith("pps-bt train keypoints")
    assert LearnedKeypoints().edge_margin_px == meta["edge_margin_px"] >= 0.0
