"""Scenario files (pps_bt.bags.scenario) and the pytest plugin: loading with file:line
errors, judging a bag (a wrong threshold fails at the right instant), bad input (missing
bag, missing topic, unknown signal), the replay of another tree, and the sample bags."""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from test_bag_signals import hand_at, record_synthetic

from pps_bt.bags.scenario import ScenarioError, check_bag, load_scenario
from pps_bt.bags.signals import BagSignals

pytest_plugins = ["pytester"]

SAMPLES = Path(__file__).parent / "bags"


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_synthetic(tmp_path_factory.mktemp("scenario") / "run")


def write(folder: Path, text: str, name: str = "s.scenario.yaml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
    return path


GOOD = """
    bag: run
    outcomes:
      Release: SUCCESS
      Offer: SUCCESS
    properties:
      clear: always distance(r_hand, partner.head) > {threshold}
      release_after_hold: >-
        before(status("Release") == SUCCESS,
               opc("name == octopus and relation(partner, holds, self)"))
      answers: within(0.5, said(partner, "give me"), said(robot, "I will give"))
"""


def test_a_good_scenario_passes(bag: Path) -> None:
    report = check_bag(load_scenario(write(bag.parent, GOOD.format(threshold=0.05))))
    assert report.passed and report.as_expected, report.format()
    assert [o.actual for o in report.outcomes] == ["SUCCESS", "SUCCESS"]
    assert report.coverage.ran == ("Give", "Give/Offer", "Give/Release")
    assert "PASS: 5 of 5 passed" in report.format()


def test_a_wrong_threshold_fails_at_the_instant_the_distance_crosses_it(bag: Path) -> None:
    threshold = 0.25  # the hand closes on the head at 0.1 m/s from 0.5 m
    report = check_bag(load_scenario(write(bag.parent, GOOD.format(threshold=threshold))))
    clear = report.property("clear")
    times = np.round(np.arange(0, 5.0001, 0.1), 10)
    d = np.array([np.linalg.norm(hand_at(t) - np.array([-0.6, 0.0, 0.4])) for t in times])
    expected = times[np.flatnonzero(d <= threshold)[0]]
    assert not clear.passed and clear.instant_s == pytest.approx(expected)
    assert not report.passed
    text = clear.format()
    assert f"failed at t = {expected:.3f} s" in text and "not > 0.25" in text
    assert f"{expected:.3f} <" in text  # the window marks the instant
    assert report.property("answers").passed


def test_xfail_marks_and_as_expected(bag: Path) -> None:
    text = GOOD.format(threshold=0.25).replace(
        "clear: always distance(r_hand, partner.head) > 0.25",
        "clear:\n        check: always distance(r_hand, partner.head) > 0.25\n"
        "        xfail: too strict")
    report = check_bag(load_scenario(write(bag.parent, text)))
    assert not report.passed and report.as_expected
    assert report.property("clear").spec.xfail == "too strict"


@pytest.mark.parametrize(("text", "line", "words"), [
    ("bag: run\nproperties:\n  a: always distance(r_hand, partner.head) >> 0.1\n", 3,
     "property 'a'.*expected a condition"),
    ("bag: run\nproperties:\n  a: always x > 0.1\n", 3, "not a signal call"),
    ("bag: run\nproperties:\n  a: always status('Give') > 1\n", 3, "do not compare"),
    ("bag: run\nproperties: [\n", 3, "not valid YAML"),
    ("bag: run\nwhen: now\nproperties:\n  a: eventually opc('x')\n", 2, "unknown key 'when'"),
    ("bag: run\noutcomes:\n  Give: DONE\n", 3, "not one of SUCCESS"),
    ("properties:\n  a: eventually opc('x')\n", 1, "no 'bag:'"),
    ("bag: run\n", 1, "expects nothing"),
    ("bag: run\nproperties:\n  a:\n    xfail: why\n", 3, "no 'check:'"),
])
def test_load_errors_are_file_line_and_say_how_to_fix(tmp_path: Path, text: str, line: int,
                                                      words: str) -> None:
    path = tmp_path / "bad.scenario.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError, match=words) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}:{line}:")


def test_a_missing_bag_names_the_line_and_the_command(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, "bag: nowhere\nproperties:\n  a: eventually "
                                   "opc('x')\n"))
    with pytest.raises(ScenarioError, match=r":1: no bag at .*nowhere.*pps-bt bag samples"):
        check_bag(scenario)


def test_unknown_signals_and_missing_topics_are_errors_not_passes(bag: Path) -> None:
    report = check_bag(load_scenario(write(bag.parent, """
        bag: run
        outcomes:
          Relase: SUCCESS
        properties:
          typo: always distance(r_hnd, partner.head) > 0.1
          no_pps: always activation(right_hand) < 0.5 or true
          no_topic: eventually said(robot, "x") or position(duck, q) > 0
    """)))
    assert not report.passed
    typo = report.property("typo")
    assert not typo.passed and typo.error is not None and "r_hand" in typo.error
    assert "ERROR typo" in report.format()
    assert report.outcomes[0].error is not None and "Release" in report.outcomes[0].error
    assert not report.property("no_topic").passed


def test_a_bag_without_the_topic_says_which(tmp_path: Path) -> None:
    record_synthetic(tmp_path / "run", pps=False)
    report = check_bag(load_scenario(write(tmp_path, """
        bag: run
        properties:
          pps: always activation(right_hand) < 0.5
    """)))
    result = report.property("pps")
    assert not result.passed and "/pps/activations" in (result.error or "")


def test_another_tree_is_replayed_first(bag: Path, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[dict[str, Any]] = []

    def replay(source: Path, **kwargs: Any) -> SimpleNamespace:
        calls.append({"bag": source, **kwargs})
        return SimpleNamespace(bag_path=bag)  # the "replayed" run: the same bag

    import pps_bt.bags.scenario as scenario_module

    monkeypatch.setattr(scenario_module.importlib, "import_module",
                        lambda name: SimpleNamespace(replay=replay))
    scenario = load_scenario(write(bag.parent, "bag: run\ntree: give\nproperties:\n"
                                   "  a: eventually status(\"Release\") == SUCCESS\n"))
    report = check_bag(scenario, replay_dir=tmp_path)
    assert report.replayed and report.passed
    assert calls == [{"bag": bag, "tree": "give", "level": "opc", "out": tmp_path}]
    assert "replayed at OPC level, open loop" in report.format()
    report = check_bag(scenario, bag)  # a bag given is judged as it is
    assert not report.replayed and len(calls) == 1

    def broken(source: Path, **kwargs: Any) -> None:
        raise ScenarioError("no /run/task in the bag")

    monkeypatch.setattr(scenario_module.importlib, "import_module",
                        lambda name: SimpleNamespace(replay=broken))
    with pytest.raises(ScenarioError, match="replay of .* with tree 'give' failed: no /run"):
        check_bag(scenario, replay_dir=tmp_path)

    def missing(name: str) -> None:
        raise ImportError(f"No module named {name!r}")

    monkeypatch.setattr(scenario_module.importlib, "import_module", missing)
    with pytest.raises(ScenarioError, match="tree 'give' needs a replay.*tree: recorded"):
        check_bag(scenario)


@pytest.mark.parametrize("name", ["give_octopus", "put_duck_in_basket"])
def test_the_sample_bags_are_small_and_have_a_scenario(name: str) -> None:
    # (pytest tests/bags/ judges the scenarios themselves)
    folder = SAMPLES / name
    assert sum(f.stat().st_size for f in folder.iterdir()) < 1_000_000
    scenario = load_scenario(SAMPLES / f"{name}.scenario.yaml")
    assert scenario.bag == folder and len(scenario.outcomes) == 4


def test_the_strict_sample_fails_where_the_signal_crosses_the_threshold() -> None:
    report = check_bag(load_scenario(SAMPLES / "give_octopus_strict.scenario.yaml"))
    assert report.as_expected and not report.passed
    result = report.property("hand_70cm_from_head")
    d = BagSignals(SAMPLES / "give_octopus").signal("distance", "r_hand", "partner.head")
    expected = d.times_s[np.flatnonzero(d.values <= 0.70)[0]]
    assert result.instant_s == pytest.approx(expected)
    assert report.property("given_in_15_s").instant_s is not None


def test_the_plugin_reports_per_property_with_xfail_and_coverage(
        pytester: pytest.Pytester, bag: Path) -> None:
    shutil.copytree(bag, pytester.path / "run")
    pytester.makeconftest("from pps_bt.bags.pytest_plugin import pytest_collect_file, "
                          "pytest_terminal_summary\n")
    write(pytester.path, GOOD.format(threshold=0.255), "a.scenario.yaml")
    write(pytester.path, """
        bag: run
        properties:
          clear: always distance(r_hand, partner.head) > 0.05
          answers:
            check: within(0.1, said(partner, "give me"), said(robot, "I will give"))
            xfail: the robot answers 0.5 s later
    """, "b.scenario.yaml")
    write(pytester.path, "bag: run\nproperties:\n  a: always nope(x) > 1\n", "c.scenario.yaml")
    write(pytester.path, "bag: run\nproperties: [\n", "d.scenario.yaml")
    result = pytester.runpytest_inprocess("-q", "-p", "no:cacheprovider")
    # a: the distance fails, 4 pass; b: 1 passes, 1 fails as expected; c: an unknown
    # signal; d: bad YAML
    result.assert_outcomes(passed=5, failed=3, xfailed=1)
    out = result.stdout.str()
    assert "failed at t = 2.500 s: distance(r_hand, partner.head) = 0.25, not > 0.255" in out
    assert "coverage: 3 of 3 nodes ran, 3 succeeded, 0 failed" in out
    assert "no signal function 'nope'" in out and "d.scenario.yaml:3: not valid YAML" in out
    assert "bag scenarios: expected failures" in out and "(within 0.1 s)" in out
