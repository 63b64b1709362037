"""Shared inputs of the controller tests."""

from __future__ import annotations

HOME: dict[str, float] = {
    "r_shoulder_pitch": -0.5, "r_shoulder_roll": 0.35, "r_shoulder_yaw": 0.2, "r_elbow": 1.2,
    "r_wrist_prosup": 0.0, "r_wrist_pitch": 0.0, "r_wrist_yaw": 0.0,
    "torso_pitch": 0.0, "torso_roll": 0.0, "torso_yaw": 0.0,
}
"""A right-arm posture inside every joint range, torso upright [rad]."""
