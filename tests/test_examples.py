"""The example tasks in examples/ run, each to its expected end."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _main(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main()


def test_put_every_red_object_in_the_basket():
    result = _main("put_red_in_basket")
    assert result.outcome == "success"
    said = [text for _, _, text in result.transcript]
    assert said == ["I put the apple in the basket.", "I put the cup in the basket.",
                    "Every red object is in the basket."]                # not the lime


def test_hand_me_what_i_point_at():
    result = _main("hand_me_what_i_point_at")
    assert result.outcome == "success"
    said = [(round(t, 2), text) for t, _, text in result.transcript]
    assert said[0] == (1.1, "You mean the box.")                          # pointed at 1.0 s
    assert result.outcomes("Detect", "Plan", "Grasp", "Give") == dict.fromkeys(
        ("Detect", "Plan", "Grasp", "Give"), "SUCCESS")
