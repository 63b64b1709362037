"""Joints at and beyond the image's edge: the padded network's maps, its targets, the
calibrated edge margin, and what the detector reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pps_bt.errors import PPSBTError
from pps_bt.perception import KEYPOINT_NAMES
from pps_bt.perception.keypoints import within_image
from pps_bt.perception.learned.detector import ModelSpec, OnnxKeypoints
from pps_bt.perception.learned.keypoint_net import (
    INPUT_SIZE,
    KeypointNet,
    _targets,
    decode_heatmaps,
    edge_margin,
    target_mask,
)
from pps_bt.robot import CameraFrame

K = np.array([[257.3, 0, 160], [0, 257.3, 120], [0, 0, 1.0]])


def test_a_padded_map_places_a_joint_beyond_the_image_outside_it() -> None:
    # joints in the image and up to 10 px beyond it [px] (not in the outer cells of the
    # maps, where the peak cannot be refined)
    uv = np.array([[[160.3, 120.7], [-6.2, 100.0], [330.4, 245.1], [3.0, -10.0]]],
                  np.float32)
    maps = _targets(uv, np.ones((1, 4)), 1.0, INPUT_SIZE, pad=8)
    assert maps.shape == (1, 4, 68, 88)        # (120 + 16) / 2 x (160 + 16) / 2
    got, conf = decode_heatmaps(maps, pad=8)
    np.testing.assert_allclose(got, uv, atol=0.05)
    assert within_image(got[0]).tolist() == [True, False, False, False]
    # the unpadded maps have no room for them
    flat = _targets(uv, np.ones((1, 4)), 1.0)
    assert flat.shape == (1, 4, 60, 80) and flat[0, 1:].max() < 0.5


def test_out_of_view_joints_get_a_target_only_in_a_padded_network() -> None:
    uv = np.array([[[100.0, 100.0], [100.0, 250.0], [-1.0, -1.0], [150.0, 80.0]]], np.float32)
    vis = np.array([[2, 0, 0, 0]], np.int8)    # seen, below the image, behind, occluded
    assert target_mask(uv, vis, pad=0).tolist() == [[1, 0, 0, 0]]
    assert target_mask(uv, vis, pad=8).tolist() == [[1, 1, 0, 0]]


def test_the_edge_margin_is_the_smallest_that_drops_the_joints_out_of_view() -> None:
    rng = np.random.default_rng(0)
    n = 400
    truth = rng.uniform([40, 40], [280, 200], (n, 1, 2))
    pred = truth + rng.normal(0, 1.5, truth.shape)
    # 40 wrists 0.5-3 px below the bottom edge, seen 4-9 px inside it
    truth[:40, 0, 1] = 240 + rng.uniform(0.5, 3.0, 40)
    pred[:40, 0, 1] = 239.5 - rng.uniform(4.0, 9.0, 40)
    conf = np.full((n, 1), 0.9)
    margin = edge_margin(pred, conf, truth)
    assert 9.0 <= margin <= 10.0
    assert not within_image(pred[:40, 0], (320, 240), margin).any()
    # nothing out of view: no margin; unsure keypoints do not count
    assert edge_margin(pred[40:], conf[40:], truth[40:]) == 0.0
    assert edge_margin(pred, np.full((n, 1), 0.5), truth) == 0.0


class _FixedMaps(torch.nn.Module):
    """A stand-in padded pose model: 14 heatmap logits peaked at fixed cells of its
    (68, 88) maps (a 160 x 120 input padded by 8 px)."""

    def __init__(self, cells: np.ndarray) -> None:
        super().__init__()
        maps = torch.full((1, len(KEYPOINT_NAMES), 68, 88), -8.0)
        for k, (x, y) in enumerate(cells):
            maps[0, k, y, x] = 4.0
        self.register_buffer("maps", maps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.maps + 0.0 * x.mean()


def test_the_detector_reports_no_joint_beyond_or_at_the_edge(tmp_path: Path) -> None:
    cells = np.tile([[44, 34]], (len(KEYPOINT_NAMES), 1))     # the image centre
    cells[1] = (2, 34)          # in the padding, left of the image: u = 4 * 2.5 - 16.5 < 0
    cells[2] = (44, 63)         # 2.5 px inside the bottom edge: v = 4 * 63.5 - 16.5 = 237.5
    cells[3] = (44, 60)         # 14.5 px inside it
    path = tmp_path / "padded.onnx"
    torch.onnx.export(_FixedMaps(cells), (torch.zeros(1, 3, 120, 160),), str(path),
                      opset_version=17, input_names=["image"], dynamo=False)
    image = np.random.default_rng(1).integers(0, 255, (240, 320, 3), dtype=np.uint8)
    frame = CameraFrame("left_eye", image, K, np.eye(4), 0.0)
    uv, conf = OnnxKeypoints(path, ModelSpec(pad=8)).keypoints(image)
    np.testing.assert_allclose(uv[[1, 2, 3]], [[-6.5, 121.5], [161.5, 237.5],
                                               [161.5, 225.5]], atol=1e-3)
    (kp,) = OnnxKeypoints(path, ModelSpec(pad=8)).detect(frame)
    assert KEYPOINT_NAMES[1] not in kp.names and KEYPOINT_NAMES[2] in kp.names
    (kp,) = OnnxKeypoints(path, ModelSpec(pad=8, edge_margin_px=10.0)).detect(frame)
    assert set(kp.names) == set(KEYPOINT_NAMES) - {KEYPOINT_NAMES[1], KEYPOINT_NAMES[2]}


def test_a_padding_the_encoder_cannot_take_is_refused() -> None:
    with pytest.raises(PPSBTError, match="multiple of 4"):
        KeypointNet(pad=6)
    with pytest.raises(PPSBTError, match="edge_margin_px"):
        ModelSpec(edge_margin_px=-1.0)
