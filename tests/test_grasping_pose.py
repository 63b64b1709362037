"""Grasp poses: table and cone constraints, obstacles, ranking, reach, both hands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_bt.errors import PPSBTError
from pps_bt.grasping import (
    Approach,
    GraspConfig,
    HandModel,
    ObstacleBox,
    Superquadric,
    grasp_candidates,
)

TABLE_Z = -0.10  # Table 2's top in the root frame [m]
BOTTLE = Superquadric((0.028, 0.028, 0.09), (0.1, 1.0), (-0.35, 0.08, TABLE_Z + 0.09))
LADYBUG = Superquadric((0.035, 0.0275, 0.02), (1.0, 1.0), (-0.33, 0.0, TABLE_Z + 0.02),
                       (0.7, 0.0, 0.0))


def _hand_points(g: object) -> np.ndarray:
    """The open-hand check points of a candidate at its grasp and pre-grasp poses."""
    pts = HandModel().check_points_m * np.array([1.0, 1.0, 1.0 if g.side == "right" else -1.0])  # type: ignore[attr-defined]
    return np.concatenate([pts @ T[:3, :3].T + T[:3, 3]
                           for T in (g.T_root_hand, g.T_root_pregrasp)])  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def bottle_grasps():  # type: ignore[no-untyped-def]
    return grasp_candidates(BOTTLE, table_z_m=TABLE_Z)


def test_candidates_keep_the_open_hand_above_the_table(bottle_grasps) -> None:  # type: ignore[no-untyped-def]
    gs = bottle_grasps
    assert gs.candidates and gs.time_s > 0
    for g in gs.candidates:
        assert _hand_points(g)[:, 2].min() >= TABLE_Z + 0.005 - 1e-9
        assert g.table_clearance_m >= 0.005
    # some poses were refused for the table (fingers pointing down beside the bottle)
    assert dict(gs.rejected).get("hand below the table top", 0) > 0


def test_candidates_lie_in_their_cones_and_frames_are_rotations(bottle_grasps) -> None:  # type: ignore[no-untyped-def]
    for g in bottle_grasps.candidates:
        R = g.T_root_hand[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
        n = g.approach_direction
        if g.approach == "top":
            assert math.acos(float(np.clip(-n[2], -1, 1))) <= math.radians(30) + 1e-6
        else:
            assert abs(n[2]) <= math.sin(math.radians(30)) + 1e-6
        assert g.tilt_rad <= math.radians(30) + 1e-9
        # the pre-grasp pose is 9 cm back along the approach, same orientation
        d = g.T_root_hand[:3, 3] - g.T_root_pregrasp[:3, 3]
        assert np.allclose(d, 0.09 * n, atol=1e-9)
        assert np.allclose(g.T_root_pregrasp[:3, :3], R)
        # the palm faces the object: its centre lies ahead of the palm
        assert float(n @ (np.asarray(BOTTLE.center) - g.T_root_hand[:3, 3])) > 0


def test_candidates_are_ranked_and_the_tall_bottle_is_taken_from_the_side(bottle_grasps) -> None:  # type: ignore[no-untyped-def]
    scores = [g.score for g in bottle_grasps.candidates]
    assert scores == sorted(scores, reverse=True)
    best = bottle_grasps.best
    assert best is not None and best.approach == "side"
    # fingers wrap the bottle: horizontal, across its vertical axis
    assert abs(best.T_root_hand[2, 0]) < 0.2
    assert bottle_grasps.best_for("left") is not None
    assert bottle_grasps.best_for("right") is not None


def test_low_object_is_taken_from_above() -> None:
    gs = grasp_candidates(LADYBUG, table_z_m=TABLE_Z)
    assert gs.best is not None and gs.best.approach == "top"


def test_a_neighbouring_box_is_avoided() -> None:
    free = grasp_candidates(BOTTLE, table_z_m=TABLE_Z, sides=("right",))
    # a box right in front of the bottle, on the robot's side
    box = ObstacleBox((-0.27, 0.08, TABLE_Z + 0.05), (0.03, 0.05, 0.05))
    gs = grasp_candidates(BOTTLE, table_z_m=TABLE_Z, sides=("right",), obstacles=[box])
    assert 0 < len(gs.candidates) < len(free.candidates)
    assert dict(gs.rejected)["hand in an obstacle"] > 0
    for g in gs.candidates:
        assert box.signed_distance(_hand_points(g)).min() >= 0.01 - 1e-9
        assert g.obstacle_clearance_m >= 0.01


def test_unreachable_gives_no_candidate_and_a_reason() -> None:
    far = Superquadric((0.03, 0.03, 0.03), (1.0, 1.0), (-1.3, 0.0, TABLE_Z + 0.03))
    gs = grasp_candidates(far, table_z_m=TABLE_Z)
    assert gs.best is None and gs.candidates == ()
    assert "out of reach of the right arm" in gs.reason
    assert "out of reach of the left arm" in gs.reason


def test_the_reach_test_picks_the_arm() -> None:
    seen = []

    def only_left(side: str, T: np.ndarray) -> bool:
        seen.append(T.shape)
        return side == "left"

    gs = grasp_candidates(BOTTLE, table_z_m=TABLE_Z, reachable=only_left)
    assert gs.candidates and all(g.side == "left" for g in gs.candidates)
    assert gs.best_for("right") is None and seen and seen[0] == (4, 4)
    assert dict(gs.rejected)["out of reach of the right arm"] > 0


def test_default_reach_prefers_the_near_arm() -> None:
    right_side = Superquadric((0.028, 0.028, 0.09), (0.1, 1.0), (-0.30, 0.30, TABLE_Z + 0.09))
    best = grasp_candidates(right_side, table_z_m=TABLE_Z).best
    assert best is not None and best.side == "right"  # root y points to the robot's right


def test_left_hand_frame_is_mirrored() -> None:
    gs = grasp_candidates(BOTTLE, table_z_m=TABLE_Z, sides=("left",))
    for g in gs.candidates[:5]:
        assert np.allclose(g.approach_direction, -g.T_root_hand[:3, 2])


def test_custom_cones_and_bad_arguments() -> None:
    cone = {"right": [Approach("front", (-1.0, 0.0, 0.0), 0.0)]}
    gs = grasp_candidates(BOTTLE, sides=("right",), approaches=cone,  # type: ignore[arg-type]
                          config=GraspConfig(spins=4))
    assert gs.tried == 4
    with pytest.raises(PPSBTError, match="unknown hand"):
        grasp_candidates(BOTTLE, sides=("middle",))  # type: ignore[arg-type]
    with pytest.raises(PPSBTError, match="half-angle"):
        Approach("x", (0.0, 0.0, -1.0), 2.0)
    with pytest.raises(PPSBTError, match="non-zero"):
        Approach("x", (0.0, 0.0, 0.0), 0.1)


def test_closing_fingers_driven_into_the_table_are_rejected() -> None:
    # a flat dome (2 cm tall) from above: the open hand clears the table, but the closing
    # fingertips sweep 5 cm in front of the palm and meet the table before the object
    flat = Superquadric((0.035, 0.0275, 0.01), (1.0, 1.0), (-0.33, 0.0, TABLE_Z + 0.01))
    loose = grasp_candidates(flat, table_z_m=TABLE_Z, config=GraspConfig(sweep_table_depth_m=1.0))
    strict = grasp_candidates(flat, table_z_m=TABLE_Z, config=GraspConfig(sweep_table_depth_m=0.0))
    jammed = dict(strict.rejected).get("closing fingers hit the table", 0)
    assert loose.candidates and jammed > 0
    assert len(strict.candidates) == len(loose.candidates) - jammed
    assert all(g.table_clearance_m >= 0.0 for g in strict.candidates)
    assert min(g.table_clearance_m for g in loose.candidates) < -0.01
    # the ladybug's best top grasps press the fingertips only a centimetre onto the table
    gs = grasp_candidates(LADYBUG, table_z_m=TABLE_Z)
    assert gs.best is not None and gs.best.approach == "top"
    assert all(g.table_clearance_m >= -GraspConfig().sweep_table_depth_m for g in gs.candidates)
