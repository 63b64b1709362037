"""Shared inputs of the controller tests."""

from __future__ import annotations

import numpy as np

from pps_bt.control import ReactiveController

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
