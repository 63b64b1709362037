"""The ``pps-bt`` command: help, doctor, the benchmark result form, sim info/render."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from pps_bt import cli, doctor
from pps_bt.errors import ConfigurationError
from pps_bt.experiments.bench import BENCHES, validate_result


def test_help_lists_the_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("doctor", "demo", "bench", "sim"):
        assert name in out


def test_doctor_reports_every_dependency_and_a_working_backend(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["doctor"]) == 0
    out = capsys.readouterr().out
    for dist in doctor.DEPENDENCIES:
        assert dist in out
    assert "render backend" in out and "NONE" not in out


def test_doctor_names_a_missing_piece(monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(doctor.DEPENDENCIES, "no-such-dist", "no_such_module_pps_bt")
    monkeypatch.setattr(doctor, "working_render_backend", lambda *a, **k: "egl")
    assert cli.main(["doctor"]) == 1
    err = capsys.readouterr().err
    assert "no-such-dist" in err and "pip install no-such-dist" in err


def test_bench_results_must_have_units_and_numbers() -> None:
    good = {"bench": "x", "metrics": {"step_ms": 1.0}, "baseline": {"old_ms": 2.0}, "config": {}}
    assert validate_result(good) is good
    with pytest.raises(ConfigurationError, match="unit suffix"):
        validate_result({**good, "metrics": {"step": 1.0}})
    with pytest.raises(ConfigurationError, match="not a number"):
        validate_result({**good, "metrics": {"step_ms": "fast"}})
    with pytest.raises(ConfigurationError, match="not finite"):
        validate_result({**good, "baseline": {"old_ms": float("nan")}})
    with pytest.raises(ConfigurationError, match="lacks"):
        validate_result({"bench": "x"})
    assert set(BENCHES) == {"sim", "knowledge", "pps", "control", "planner", "perception", "grasp",
                            "dialogue", "handover", "bags", "campaign"}


def test_unknown_benchmark_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["bench", "nonsense"])
    assert "invalid choice" in capsys.readouterr().err


def test_sim_info_json_and_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["sim", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["joints"]) >= 20
    assert {p["name"] for p in info["props"]} == {"octopus", "duck", "bottle", "ladybug", "box"}
    assert len(info["taxels"]["right_forearm"]) == 24
    out = tmp_path / "scene.png"
    assert cli.main(["sim", "render", "--out", str(out), "--time", "0.2"]) == 0
    import imageio.v3 as iio

    img = iio.imread(out)
    assert img.shape == (480, 640 + 320, 3)
    assert img.std() > 10  # a real picture, not a blank frame


def test_a_broken_subcommand_module_does_not_take_the_others_down(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = cli.importlib.import_module

    def flaky(name: str) -> object:
        if name == "pps_bt.experiments.plan_cli":
            raise RuntimeError("simulated import failure")
        return real(name)

    monkeypatch.setattr(cli.importlib, "import_module", flaky)
    assert cli.main(["plan", "demo"]) == 1
    assert "simulated import failure" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    assert "sim" in capsys.readouterr().out


def test_every_listed_subcommand_is_there_and_working() -> None:
    """Each module of SUBCOMMANDS imports and registers what it lists (none silently
    skipped or shown as unavailable), e.g. ``pps-bt fuzz knowledge``."""
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help or "" for a in sub._choices_actions}
    for module, commands in cli.SUBCOMMANDS.items():
        for command in commands:
            assert command in sub.choices, f"{module} did not register {command!r}"
            assert "UNAVAILABLE" not in helps[command], helps[command]
    args = parser.parse_args(["fuzz", "knowledge", "--minutes", "0.5"])
    assert args.target == "knowledge" and args.minutes == 0.5


def test_a_subcommand_builds_only_its_own_module():
    """``pps-bt intent ...`` must not import the sim or the controller (seconds of imports
    for every command); ``pps-bt --help`` still lists every subcommand."""
    import subprocess
    import sys

    code = ("import sys; from pps_bt import cli; cli.build_parser('intent'); "
            "print(sorted(m for m in ('pps_bt.sim', 'pps_bt.control', 'mink', 'dm_control') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    everything = cli.build_parser()
    only = cli.build_parser("intent")
    names = lambda p: set(p._subparsers._group_actions[0].choices)  # noqa: E731
    assert {"intent", "bench"} <= names(only) < names(everything)
    assert {"run", "bag", "campaign", "experiment"} <= names(everything)
