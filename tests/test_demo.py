"""The demo scene end to end: the partner offers the duck and the robot really takes it."""

from __future__ import annotations

import json
from pathlib import Path

from pps_bt.demo import run_demo


def test_demo_hands_the_duck_over_and_writes_its_report(tmp_path: Path) -> None:
    report = run_demo(tmp_path, seed=0, video=False)
    assert report["duck_in_robot_hand_at_end"], report
    # the robot's palm never came within 10 cm of the partner's head surface
    assert report["closest_palm_to_partner_head_surface_m"] > 0.10
    assert report["max_taxel_pressure"] > 0.0  # the grasp is felt by the palm skin
    saved = json.loads((tmp_path / "report.json").read_text())
    assert saved["duck_final_position_m"] == report["duck_final_position_m"]
    assert "the duck is in the robot's hand" in (tmp_path / "report.md").read_text()
    for name in ("timeline.png", "frame_handover.png", "closeup_handover.png", "eyes.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
