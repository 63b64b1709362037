"""``pps-bt intent``, ``pps-bt dialogue check`` and ``pps-bt bench dialogue``."""

from __future__ import annotations

import json

import pytest

from pps_bt import cli
from pps_bt.dialogue import shipped_scripts
from pps_bt.experiments.bench import run_bench
from pps_bt.knowledge import OPC, Agent, Object, Relation


def test_intent_prints_the_reading_and_the_reply(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["intent", "Hi iCub, help me put the DUCK in the basket!"]) == 0
    out = capsys.readouterr().out
    assert "intent:     put_in_basket duck" in out
    assert "reply:      I don't have the DUCK. You have the DUCK. Please give it to me!" in out
    assert cli.main(["intent", "giv me the octopuss", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["intent"]["kind"] == "give" and data["intent"]["object"] == "octopus"
    assert ["octopuss", "octopus"] in data["intent"]["corrections"]
    assert data["reply"] == {"text": "I have the OCTOPUS on my table. I will give it to you.",
                             "action": "give", "object": "octopus"}
    assert cli.main(["intent", "give me the banana"]) == 0
    out = capsys.readouterr().out
    assert "refused:    unknown_object (asked: give)" in out
    assert "I don't know what a BANANA is." in out


def test_intent_answers_from_an_opc_file(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    db = tmp_path / "run.db"
    with OPC(str(db)) as opc:
        opc.add(Agent(name="partner"), source="test")
        opc.add(Object(name="obj_1", label="sponge", area="human"), source="test")
        opc.add(Relation(subject="partner", verb="holds", object="obj_1"), source="test")
    assert cli.main(["intent", "put the sponge in the basket", "--opc", str(db), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["reply"]["text"] == ("I don't have the SPONGE. You have the SPONGE. "
                                     "Please give it to me!")
    assert data["reply"]["object"] == "obj_1"
    assert cli.main(["intent", "this is a mop", "--opc", str(db)]) == 0
    with OPC(str(db)) as opc:
        assert opc.get("obj_1").label == "sponge"  # type: ignore[attr-defined]  # read-only


def test_dialogue_check(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    paths = [str(p) for p in shipped_scripts()]
    assert cli.main(["dialogue", "check", *paths, "--rehearse"]) == 0
    out = capsys.readouterr().out
    assert out.count(": ok (") == len(paths) and "FAIL" not in out
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nlines:\n  - name: a\n    at: -1\n    say: hi\n")
    assert cli.main(["dialogue", "check", str(bad)]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:4: lines[0].at = -1 must be a finite time >= 0 [s]" in err


def test_bench_dialogue_has_the_output_contract() -> None:
    result = run_bench("dialogue", quick=True, trials=1)
    assert result["bench"] == "dialogue"
    metrics, baseline = result["metrics"], result["baseline"]
    assert metrics["intent_accuracy_pct"] == 100.0
    assert metrics["wrong_action_count"] == 0
    assert metrics["cases_count"] >= 150
    assert 0 < metrics["parse_p50_us"] <= metrics["parse_p99_us"]
    assert baseline["keyword_intent_accuracy_pct"] < metrics["intent_accuracy_pct"]
    assert baseline["keyword_wrong_action_count"] > 0
    assert json.loads(json.dumps(result)) == result
