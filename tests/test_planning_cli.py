"""``pps-bt plan``: the demo writes its picture and plan; the bench module has the runner's form."""

from __future__ import annotations

import json

from pps_bt.cli import main


def test_plan_demo_writes_picture_and_json(tmp_path):
    assert main(["plan", "demo", "--seed", "5", "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "plan_seed5.json").read_text())
    assert record["status"] == "solved"
    assert (
        len(record["via_points_m"]["hand"])
        == len(record["via_points_m"]["elbow"])
        == len(record["times_s"])
    )
    assert (tmp_path / "plan_seed5.png").stat().st_size > 10_000
