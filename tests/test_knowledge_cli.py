"""``pps-bt opc dump|ask|at|history`` on a database written by a run, and the bench's pieces."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from pps_bt.experiments import bench_knowledge as knowledge_bench
from pps_bt.experiments.bench import validate_result
from pps_bt.knowledge import OPC, Object
from pps_bt.knowledge.cli import register


def _main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="pps-bt")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    from pps_bt.errors import PPSBTError

    try:
        return int(args.func(args))
    except PPSBTError as exc:
        print(f"pps-bt: error: {exc}")
        return 1


@pytest.fixture
def db(tmp_path: Path) -> Path:
    clock = [0.0]
    path = tmp_path / "run.db"
    opc = OPC(path, history=True, clock=lambda: clock[0])
    opc.add(Object(name="duck", valence=0.5, lifetime_s=100.0), source="perception")
    clock[0] = 10.0
    opc.add(Object(name="knife", valence=-1.0), source="perception")
    clock[0] = 13.0
    opc.set("duck", valence=-0.25, source="tree")
    opc.close()
    return path


def test_dump_ask_at_history(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["opc", "dump", str(db)]) == 0
    snap = json.loads(capsys.readouterr().out)
    assert [e["name"] for e in snap["entities"]] == ["duck", "knife"]
    assert snap["time_s"] == 13.0  # the newest stamp: the writer's clock is unknown here

    assert _main(["opc", "ask", str(db), "kind == object and valence < 0"]) == 0
    assert [e["name"] for e in json.loads(capsys.readouterr().out)] == ["duck", "knife"]

    assert _main(["opc", "at", str(db), "--time", "12.4"]) == 0
    past = json.loads(capsys.readouterr().out)
    assert {e["name"]: e["valence"] for e in past["entities"]} == {"duck": 0.5, "knife": -1.0}

    assert _main(["opc", "history", str(db)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [json.loads(line)["op"] for line in lines] == ["added", "added", "changed"]


def test_errors_are_reported_not_raised(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _main(["opc", "ask", str(db), "valence <"]) == 1
    assert "position 9" in capsys.readouterr().out
    assert _main(["opc", "dump", str(tmp_path / "missing.db")]) == 1
    junk = tmp_path / "junk.db"
    junk.write_text("not a database")
    assert _main(["opc", "dump", str(junk)]) == 1
    assert "not an SQLite database" in capsys.readouterr().out
    plain = tmp_path / "plain.db"
    OPC(plain).close()
    assert _main(["opc", "at", str(plain), "--time", "1"]) == 1
    assert "history" in capsys.readouterr().out


def test_bench_pieces_measure_the_same_workload() -> None:
    work = knowledge_bench._workload(300, 200, seed=1)
    opc = knowledge_bench._run_opc(None, 300, work, asks=5)
    base = knowledge_bench._run_dict(300, work, asks=5)
    assert set(base) <= set(opc)
    for value in (*opc.values(), *base.values()):
        assert math.isfinite(value) and value > 0
    assert opc["ask_selective_count"] == base["ask_selective_count"]  # same answers
    assert opc["ask_broad_count"] == base["ask_broad_count"]
    result = {
        "bench": "knowledge",
        "metrics": {f"memory_{k}": v for k, v in opc.items()},
        "baseline": {f"dict_{k}": v for k, v in base.items()},
        "config": {},
    }
    validate_result(result)
