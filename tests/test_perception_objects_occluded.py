"""Table objects half hidden by something nearer (the robot's forearm): synthetic views
from above (no simulator) with the occluder measured, without depth, or cutting an object
of two colours in two."""

from __future__ import annotations

import numpy as np

from pps_bt.perception import TableObjectExtractor, TableRegion
from pps_bt.perception.depth_map import DepthMap
from pps_bt.robot.backend import CameraFrame

H, W, F = 240, 320, 257.3
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
# a camera 1 m above the table (z = 0), looking straight down; image rows run along -y
T_DOWN = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]])
TABLE = TableRegion("table", (0.0, 0.0), (0.8, 0.6), 0.0)
RED, GREY, DARK = (220, 30, 30), (128, 128, 128), (40, 40, 40)

Block = tuple[tuple[float, float], tuple[float, float], float, tuple[int, int, int]]


def _view(blocks: list[Block], no_depth_above_m: float = np.inf
          ) -> tuple[DepthMap, np.ndarray]:
    """Top faces of boxes ((x, y) centre, (hx, hy) half sizes, height [m], colour) over a
    grey table; pixels nearer the camera than ``1 - no_depth_above_m`` have no depth (too
    near for the sensor)."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    x, y = (u - W / 2) / F, -(v - H / 2) / F
    depth = np.ones((H, W), np.float32)
    image = np.empty((H, W, 3), np.uint8)
    image[:] = GREY
    for (cx, cy), (hx, hy), height, colour in blocks:
        z = 1.0 - height
        inside = (np.abs(x * z - cx) <= hx) & (np.abs(y * z - cy) <= hy) & (z < depth)
        depth[inside] = z
        image[inside] = colour
    valid = depth > 1.0 - no_depth_above_m
    frame = CameraFrame("left_eye", image, K, T_DOWN, 0.0)
    return DepthMap.from_depth(frame, np.where(valid, depth, np.nan), valid, "synthetic"), image


# the robot's forearm: a grey bar 0.5 m above the table across the scene at y = 0
FOREARM: Block = ((0.0, 0.0), (0.3, 0.008), 0.5, GREY)


def _reds(blocks: list[Block], no_depth_above_m: float = np.inf) -> list[np.ndarray]:
    depth, image = _view(blocks, no_depth_above_m)
    found = TableObjectExtractor([TABLE]).process(depth, image).objects
    return [o.position for o in found if o.colour[0] > 0.6]


def test_a_block_behind_a_forearm_too_near_for_the_sensor_rests() -> None:
    # the block's lower half is hidden by a forearm that has no depth at all
    block: Block = ((0.0, 0.045), (0.03, 0.03), 0.06, RED)
    forearm: Block = ((0.0, 0.0), (0.3, 0.03), 0.5, GREY)
    reds = _reds([block, forearm], no_depth_above_m=0.4)
    assert len(reds) == 1 and abs(reds[0][0]) < 0.01


def test_a_block_seen_from_above_with_only_a_dropout_band_below_is_not_resting() -> None:
    # nothing hides it: what has no depth is a thin band, then the table further away
    block: Block = ((0.0, 0.0), (0.03, 0.03), 0.06, RED)
    band: Block = ((0.0, -0.034), (0.3, 0.002), 0.5, GREY)
    assert _reds([block, band], no_depth_above_m=0.4) == []


def test_a_red_and_black_object_cut_in_two_by_the_forearm_is_one_object() -> None:
    # a ladybug: red back beyond the forearm, its low black head before it
    back: Block = ((0.0, 0.02), (0.03, 0.02), 0.04, RED)
    head: Block = ((0.0, -0.02), (0.03, 0.02), 0.02, DARK)
    depth, image = _view([back, head, FOREARM])
    found = TableObjectExtractor([TABLE]).process(depth, image).objects
    assert len(found) == 1
    assert found[0].points[:, 1].min() < -0.01 < 0.01 < found[0].points[:, 1].max()
    assert abs(found[0].position[1]) < 0.01


def test_two_grey_pieces_either_side_of_the_forearm_are_not_joined() -> None:
    near: Block = ((0.0, 0.02), (0.03, 0.02), 0.04, DARK)
    far: Block = ((0.0, -0.02), (0.03, 0.02), 0.02, DARK)
    depth, image = _view([near, far, FOREARM])
    found = TableObjectExtractor([TABLE]).process(depth, image).objects
    for o in found:  # none spans both sides of the forearm
        assert not (o.points[:, 1].min() < -0.01 and o.points[:, 1].max() > 0.01)
