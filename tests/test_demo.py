"""``pps-bt demo`` (``make demo``): both §4.3 dialogues, each through ``run_dialogue``.

The dialogues themselves run end to end in ``tests/test_handover_run.py``; here the demo
is checked to run exactly those two, into ``<out>/<dialogue>/``, with perception feeding
the OPC, to count the verdicts in its last line, and to fail its exit status on a failed
verdict only with ``--strict``."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from pps_bt import cli, demo
from pps_bt.experiments import run_cli


def test_the_demo_runs_both_dialogues_from_perception(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    calls: list[tuple[str, Path, dict[str, Any]]] = []

    def fake(name: str, out: Path, **kwargs: Any) -> Any:
        calls.append((name, out, kwargs))
        return SimpleNamespace(dialogue=name, files=("report.md",), verdict_passed=True)

    monkeypatch.setattr(run_cli, "run_dialogue", fake)
    monkeypatch.setattr("pps_bt.experiments.handover_outputs.summary",
                        lambda report: f"summary of {report.dialogue}")
    assert cli.main(["demo", "--out", str(tmp_path), "--no-video"]) == 0
    assert [c[0] for c in calls] == list(demo.DEMO_DIALOGUES) == ["give_octopus",
                                                                 "put_duck_in_basket"]
    assert all(c[1] == tmp_path and c[2]["perception"] != "oracle" and not c[2]["video"]
               for c in calls)
    out = capsys.readouterr().out
    assert "summary of give_octopus" in out and "summary of put_duck_in_basket" in out
    assert out.rstrip().endswith("2 of 2 dialogues passed their checks")


def test_a_failed_check_is_reported_and_fails_only_a_strict_demo(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    def fake(name: str, out: Path, **kwargs: Any) -> Any:
        return SimpleNamespace(dialogue=name, files=("report.md",),
                               verdict_passed=name != "give_octopus")

    monkeypatch.setattr(run_cli, "run_dialogue", fake)
    monkeypatch.setattr("pps_bt.experiments.handover_outputs.summary",
                        lambda report: f"summary of {report.dialogue}")
    assert cli.main(["demo", "--out", str(tmp_path), "--no-video"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("1 of 2 dialogues passed their checks")
    assert cli.main(["demo", "--out", str(tmp_path), "--no-video", "--strict"]) == 1


def test_the_old_scripted_reach_posture_is_still_there_for_the_partner_tests() -> None:
    assert callable(demo.reach_posture)
