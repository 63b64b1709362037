"""When a table object rests on its table: synthetic views from above (no simulator), and
the recogniser's one-sided size."""

from __future__ import annotations

import numpy as np

from pps_bt.perception import (
    CatalogueRecogniser,
    KnownObject,
    ObjectObservation,
    TableObjectExtractor,
    TableRegion,
)
from pps_bt.perception.depth_map import DepthMap
from pps_bt.perception.objects import HUE_BINS
from pps_bt.perception.recognition import lab_hue
from pps_bt.robot.backend import CameraFrame

H, W, F = 240, 320, 257.3
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
# a camera 1 m above the table (z = 0), looking straight down; image rows run along -y
T_DOWN = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]])
TABLE = TableRegion("table", (0.0, 0.0), (0.8, 0.6), 0.0)
RED, GREY = (220, 30, 30), (128, 128, 128)


def _view(blocks: list[tuple[tuple[float, float], float, float, tuple[int, int, int]]]
          ) -> tuple[DepthMap, np.ndarray]:
    """Top faces of blocks ((x, y), half size, height [m], colour) over a grey table."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    x, y = (u - W / 2) / F, -(v - H / 2) / F
    depth = np.ones((H, W), np.float32)
    image = np.empty((H, W, 3), np.uint8)
    image[:] = GREY
    for (cx, cy), half, height, colour in blocks:
        z = 1.0 - height
        inside = (np.abs(x * z - cx) <= half) & (np.abs(y * z - cy) <= half)
        depth[inside] = np.minimum(depth[inside], z)
        image[inside] = colour
    frame = CameraFrame("left_eye", image, K, T_DOWN, 0.0)
    return DepthMap.from_depth(frame, depth, np.ones((H, W), bool), "synthetic"), image


def test_a_block_seen_only_from_above_may_be_held_and_is_not_a_table_object() -> None:
    depth, image = _view([((0.0, 0.0), 0.03, 0.06, RED)])
    assert TableObjectExtractor([TABLE]).process(depth, image).objects == ()


def test_a_block_cut_by_the_image_edge_rests_on_the_table() -> None:
    y_edge = -(H / 2) / F * 0.94  # the image's bottom row at the block's top
    depth, image = _view([((0.0, y_edge), 0.03, 0.06, RED)])
    found = TableObjectExtractor([TABLE]).process(depth, image).objects
    assert len(found) == 1 and found[0].table == "table"
    assert found[0].position[2] < 0.04  # from the plane up to its top


def test_a_block_with_something_nearer_in_front_rests_on_the_table() -> None:
    # a grey bar 0.5 m above the table (the robot's forearm) across the block's lower edge
    depth, image = _view([((0.0, 0.0), 0.03, 0.06, RED), ((0.0, -0.02), 0.02, 0.5, GREY)])
    found = TableObjectExtractor([TABLE]).process(depth, image).objects
    reds = [o for o in found if o.colour[0] > 0.6]
    assert len(reds) == 1 and abs(reds[0].position[0]) < 0.01


def _obs(rgb: tuple[float, float, float], dims: tuple[float, float, float]
         ) -> ObjectObservation:
    hist = np.zeros(HUE_BINS)
    hist[int(lab_hue(rgb)[0] // 10) % HUE_BINS] = 1.0
    return ObjectObservation((0, 0, 0), dims, rgb, hist, 0.0, np.zeros((5, 3)), (0, 0, 1, 1),
                             "left_eye", 0.0)


def test_a_partly_seen_prop_keeps_its_label_a_larger_one_does_not() -> None:
    rec = CatalogueRecogniser([KnownObject("duck", (0.95, 0.85, 0.1), (0.08, 0.06, 0.07)),
                               KnownObject("ladybug", (0.85, 0.1, 0.1), (0.07, 0.055, 0.04))])
    # a third of a duck behind the robot's arm, a sliver of a ladybug: still theirs
    assert rec.recognise(_obs((0.95, 0.85, 0.1), (0.03, 0.01, 0.035))).label == "duck"
    assert rec.recognise(_obs((0.85, 0.1, 0.1), (0.025, 0.014, 0.036))).label == "ladybug"
    # red, but twice a ladybug's size: not a ladybug
    assert rec.recognise(_obs((0.85, 0.1, 0.1), (0.14, 0.11, 0.08))).label == "unknown"
