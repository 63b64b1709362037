"""Shared inputs of the controller tests."""

from __future__ import annotations

import numpy as np

from pps_bt.control import ReactiveController
from pps_bt.pps import PPSPoint

HOME: dict[str, float] = {
    "r_shoulder_pitch": -0.5,
    "r_shoulder_roll": 0.35,
    "r_shoulder_yaw": 0.2,
    "r_elbow": 1.2,
    "r_wrist_prosup": 0.0,
    "r_wrist_pitch": 0.0,
    "r_wrist_yaw": 0.0,
    "torso_pitch": 0.0,
    "torso_roll": 0.0,
    "torso_yaw": 0.0,
}
"""A right-arm posture inside every joint range, torso upright [rad]."""


def random_arm_state(
    c: ReactiveController, rng: np.random.Generator, spread: float
) -> dict[str, float]:
    """:data:`HOME` with each controlled joint moved by up to ``spread`` [rad], kept in range."""
    q = dict(HOME)
    for name, lo, up in zip(c.joint_names, c.q_lower, c.q_upper, strict=True):
        q[name] = float(np.clip(HOME[name] + rng.uniform(-spread, spread), lo, up))
    return q


def random_points(c: ReactiveController, rng: np.random.Generator, k: int) -> list[PPSPoint]:
    """``k`` PPS points near the right arm's hand, forearm midpoint and elbow: random unit
    normals, activations in [0, 1], visual or tactile at random."""
    links = [("r_hand", "hand", "hand"), ("r_forearm", "forearm", "mp"),
             ("r_forearm", "forearm", "elbow")]
    pts = []
    for _ in range(k):
        link, part, cp = links[rng.integers(len(links))]
        n = rng.normal(size=3)
        pts.append(PPSPoint("right", part, link, c.point_position(cp) + rng.normal(0, 0.03, 3),
                            n / np.linalg.norm(n), float(rng.uniform(0.0, 1.0)),
                            bool(rng.integers(2))))
    return pts
