"""Scenario files: a bag, a tree, and what must hold in it (bag regression tests).

A scenario (``*.scenario.yaml``) names a bag, the tree that drives it and what the run
must show: the sub-tasks' outcomes, and named properties in the language of
:mod:`pps_bt.bags.temporal`::

    bag: give_octopus          # the bag folder, relative to this file
    tree: recorded             # the recorded tree (default), or a tree to replay it with
    description: the robot gives the octopus without coming near the partner's head
    outcomes:                  # sub-task node -> SUCCESS, FAILURE, INTERRUPTED or not run
      Grasp: SUCCESS
      Give: SUCCESS
    properties:                # name -> property, or name -> {check: ..., xfail: why}
      hand_clear_of_head: always distance(r_hand, partner.head) > 0.10
      release_after_take: >-
        before(status("Release") == SUCCESS,
               opc("name == octopus and relation(partner, holds, self)"))

:func:`load_scenario` reads and checks the file (every error is ``file:line: reason``);
:func:`check_bag` judges it on a bag and returns a :class:`ScenarioReport` (per property:
pass or fail with the instant of failure and the signals around it; per sub-task: the
outcome seen; the tree's coverage). A scenario whose tree is not ``recorded`` is first
replayed with that tree (:func:`pps_bt.bags.playback.replay`, at OPC level).
"""

from __future__ import annotations

import importlib
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap
from ruamel.yaml.error import MarkedYAMLError, YAMLError

from pps_bt.bags.errors import BagError
from pps_bt.bags.reader import BagReader
from pps_bt.bags.signals import BagSignals, SignalError
from pps_bt.bags.temporal import Property, PropertySyntaxError, Verdict, check, parse_property
from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = ["RECORDED", "OUTCOMES", "Scenario", "PropertySpec", "OutcomeSpec",
           "PropertyResult", "OutcomeResult", "Coverage", "ScenarioReport", "ScenarioError",
           "load_scenario", "check_bag"]

RECORDED = "recorded"
"""The ``tree`` of a scenario judged on the bag as recorded (no replay)."""

OUTCOMES = ("SUCCESS", "FAILURE", "INTERRUPTED", "not run")
"""What a sub-task may end as (the run report's outcomes)."""

_TOP = ("bag", "tree", "description", "outcomes", "properties")
_PROPERTY = ("check", "xfail", "description")


class ScenarioError(BagError, ConfigurationError):
    """A scenario file that cannot be read or judged: ``file:line: what and how to fix``."""


@dataclass(frozen=True)
class PropertySpec:
    """One named property of a scenario.

    Attributes:
        name: its key in ``properties``.
        text: the property as written.
        prop: the parsed property.
        line: 1-based line of its key in the file.
        xfail: why it is expected to fail (None: it must pass).
        description: what it means, in words.
    """

    name: str
    text: str
    prop: Property
    line: int
    xfail: str | None = None
    description: str = ""


@dataclass(frozen=True)
class OutcomeSpec:
    """One expected sub-task outcome: node name, outcome (one of :data:`OUTCOMES`), line."""

    node: str
    outcome: str
    line: int


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario file.

    Attributes:
        path: the file.
        bag: the bag it names, resolved against the file's folder.
        tree: :data:`RECORDED`, or the name of a tree to replay the bag with.
        description: free text.
        outcomes: the expected sub-task outcomes, in file order.
        properties: the named properties, in file order.
        bag_line: the line of ``bag:`` (for messages).
    """

    path: Path
    bag: Path
    tree: str = RECORDED
    description: str = ""
    outcomes: tuple[OutcomeSpec, ...] = ()
    properties: tuple[PropertySpec, ...] = ()
    bag_line: int = 1

    def where(self, line: int) -> str:
        """``file:line`` of a line of the file."""
        return f"{self.path}:{line}"


def _line(node: CommentedMap, key: str) -> int:
    try:
        return int(node.lc.key(key)[0]) + 1
    except (AttributeError, KeyError, TypeError):
        return int(getattr(node.lc, "line", 0)) + 1


def _text(value: Any, where: str, what: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ScenarioError(f"{where}: {what} must be a non-empty string, not {value!r}")
    return value.strip()


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and check a scenario file (see the module docstring for its keys).

    Raises:
        ScenarioError: no such file, a YAML syntax error, an unknown or missing key, a
            property that does not parse (with its column), an unknown outcome;
            each as ``file:line: reason``.
    """
    file = Path(path)
    if not file.is_file():
        raise ScenarioError(f"no scenario file at {file} (a *.scenario.yaml file)")
    try:
        data = YAML(typ="rt").load(file.read_text(encoding="utf-8"))
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise ScenarioError(f"{file}:{line}: not valid YAML: {exc.problem or exc}") from None
    except YAMLError as exc:
        raise ScenarioError(f"{file}: not valid YAML: {exc}") from None
    if not isinstance(data, CommentedMap):
        raise ScenarioError(f"{file}:1: a scenario is a mapping with keys {', '.join(_TOP)}")
    for key in data:
        if key not in _TOP:
            raise ScenarioError(f"{file}:{_line(data, key)}: unknown key {key!r}; the keys "
                                f"are {', '.join(_TOP)}")
    if "bag" not in data:
        raise ScenarioError(f"{file}:1: no 'bag:': name the bag folder (relative to this file)")
    bag_line = _line(data, "bag")
    bag = file.parent / _text(data["bag"], f"{file}:{bag_line}", "bag")
    tree = _text(data.get("tree", RECORDED), f"{file}:{_line(data, 'tree')}", "tree")
    description = str(data.get("description") or "").strip()
    outcomes = _outcomes(file, data)
    properties = _properties(file, data)
    if not outcomes and not properties:
        raise ScenarioError(f"{file}:1: the scenario expects nothing: give outcomes: or "
                            "properties:")
    return Scenario(file, bag, tree, description, outcomes, properties, bag_line)


def _outcomes(file: Path, data: CommentedMap) -> tuple[OutcomeSpec, ...]:
    node = data.get("outcomes")
    if node is None:
        return ()
    if not isinstance(node, CommentedMap):
        raise ScenarioError(f"{file}:{_line(data, 'outcomes')}: outcomes is a mapping "
                            "node name -> outcome")
    out = []
    for name, value in node.items():
        line = _line(node, name)
        if str(value) not in OUTCOMES:
            raise ScenarioError(f"{file}:{line}: outcome {value!r} of {name!r} is not one of "
                                f"{', '.join(OUTCOMES)}")
        out.append(OutcomeSpec(str(name), str(value), line))
    return tuple(out)


def _properties(file: Path, data: CommentedMap) -> tuple[PropertySpec, ...]:
    node = data.get("properties")
    if node is None:
        return ()
    if not isinstance(node, CommentedMap):
        raise ScenarioError(f"{file}:{_line(data, 'properties')}: properties is a mapping "
                            "name -> property")
    out = []
    for name, value in node.items():
        line = _line(node, name)
        where = f"{file}:{line}"
        xfail, description = None, ""
        if isinstance(value, CommentedMap):
            for key in value:
                if key not in _PROPERTY:
                    raise ScenarioError(f"{file}:{_line(value, key)}: unknown key {key!r} of "
                                        f"property {name!r}; the keys are "
                                        f"{', '.join(_PROPERTY)}")
            if "check" not in value:
                raise ScenarioError(f"{where}: property {name!r} has no 'check:'")
            if "xfail" in value:
                xfail = _text(value["xfail"], f"{file}:{_line(value, 'xfail')}",
                              "xfail (the reason)")
            description = str(value.get("description") or "").strip()
            value = value["check"]
        text = _text(value, where, f"property {name!r}")
        text = " ".join(text.split())  # a folded YAML block reads as one line
        try:
            prop = parse_property(text)
        except PropertySyntaxError as exc:
            raise ScenarioError(f"{where}: property {name!r}: {exc}") from None
        out.append(PropertySpec(str(name), text, prop, line, xfail, description))
    return tuple(out)


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class PropertyResult:
    """One property judged.

    Attributes:
        spec: the property.
        passed: it held (False on a failure and on an error).
        instant_s: when it failed [s, sim time] (None if it passed or could not be judged).
        reason: why it failed.
        error: why it could not be judged (a missing topic or signal); None otherwise.
        verdict: the checker's verdict (signals on its timeline) when it was judged.
    """

    spec: PropertySpec
    passed: bool
    instant_s: float | None = None
    reason: str = ""
    error: str | None = None
    verdict: Verdict | None = None

    def format(self, window_s: float = 0.5) -> str:
        """Pass / fail / error with the reason and, on a failure, the signals in the
        ``window_s`` [s] around its instant."""
        head = "PASS" if self.passed else ("ERROR" if self.error else "FAIL")
        vac = " (vacuous: its trigger never held)" if self.verdict and self.verdict.vacuous \
            else ""
        lines = [f"{head} {self.spec.name} (line {self.spec.line}): {self.spec.text}{vac}"]
        if self.error:
            lines.append("    " + self.error.replace("\n", "\n    "))
        elif not self.passed and self.verdict is not None and self.instant_s is not None:
            reason = self.reason.removeprefix(f"at t = {self.instant_s:.3f} s: ")
            lines.append(f"    failed at t = {self.instant_s:.3f} s: {reason}")
            table = self.verdict.window(self.instant_s, window_s)
            lines.append("    " + table.replace("\n", "\n    "))
        return "\n".join(lines)


@dataclass(frozen=True)
class OutcomeResult:
    """One sub-task outcome checked: expected, seen (with its start and end [s]), error."""

    spec: OutcomeSpec
    actual: str
    start_s: float = math.nan
    end_s: float = math.nan
    error: str | None = None

    @property
    def passed(self) -> bool:
        """The outcome seen is the one expected."""
        return self.error is None and self.actual == self.spec.outcome

    def format(self) -> str:
        """One line: PASS/FAIL, node, expected and seen."""
        head = "PASS" if self.passed else ("ERROR" if self.error else "FAIL")
        if self.error:
            return f"{head} outcome {self.spec.node} (line {self.spec.line}): {self.error}"
        when = ""
        if not math.isnan(self.end_s):
            when = f" ({self.start_s:.1f} s .. {self.end_s:.1f} s)"
        elif not math.isnan(self.start_s):
            when = f" (from {self.start_s:.1f} s)"
        return (f"{head} outcome {self.spec.node} (line {self.spec.line}): expected "
                f"{self.spec.outcome}, got {self.actual}{when}")


@dataclass(frozen=True)
class Coverage:
    """Which tree nodes ran (left INVALID at some tick), succeeded and failed, by path."""

    nodes: tuple[str, ...] = ()
    ran: tuple[str, ...] = ()
    succeeded: tuple[str, ...] = ()
    failed: tuple[str, ...] = ()

    @classmethod
    def from_statuses(cls, seen: Mapping[str, set[str]]) -> Coverage:
        """From node path -> statuses shown (:meth:`BagSignals.coverage`)."""
        nodes = tuple(seen)
        return cls(nodes, tuple(n for n in nodes if seen[n] - {"INVALID"}),
                   tuple(n for n in nodes if "SUCCESS" in seen[n]),
                   tuple(n for n in nodes if "FAILURE" in seen[n]))

    def format(self, limit: int = 12) -> str:
        """A few lines: counts, then the nodes that failed and those that never ran."""
        def short(paths: tuple[str, ...]) -> str:
            names = [p.rsplit("/", 1)[-1] for p in paths]
            tail = f", ... ({len(names) - limit} more)" if len(names) > limit else ""
            return ", ".join(names[:limit]) + tail
        if not self.nodes:
            return "coverage: no tree recorded"
        never = tuple(n for n in self.nodes if n not in self.ran)
        lines = [f"coverage: {len(self.ran)} of {len(self.nodes)} nodes ran, "
                 f"{len(self.succeeded)} succeeded, {len(self.failed)} failed"]
        if self.failed:
            lines.append("  failed: " + short(self.failed))
        if never:
            lines.append("  never ran: " + short(never))
        return "\n".join(lines)


@dataclass(frozen=True)
class ScenarioReport:
    """A scenario judged on a bag.

    Attributes:
        scenario: the scenario.
        bag_path: the bag judged (the replayed one when the tree was replayed).
        replayed: the bag was replayed with the scenario's tree first.
        outcomes: each expected sub-task outcome, checked.
        properties: each property, judged.
        coverage: the tree's node coverage in the bag.
        given: the bag was given to :func:`check_bag` (judged as it is, e.g. a bag that
            ``pps-bt replay`` wrote), not read from the scenario.
    """

    scenario: Scenario
    bag_path: Path
    replayed: bool
    outcomes: tuple[OutcomeResult, ...]
    properties: tuple[PropertyResult, ...]
    coverage: Coverage = field(default_factory=Coverage)
    given: bool = False

    @property
    def passed(self) -> bool:
        """Every outcome and every property passed (an error is not a pass)."""
        return all(o.passed for o in self.outcomes) and all(p.passed for p in self.properties)

    @property
    def as_expected(self) -> bool:
        """Every failure is one the scenario marks ``xfail``, and nothing marked passed."""
        return all(o.passed for o in self.outcomes) and all(
            p.passed == (p.spec.xfail is None) for p in self.properties)

    def property(self, name: str) -> PropertyResult:
        """The result of the property ``name``."""
        for p in self.properties:
            if p.spec.name == name:
                return p
        raise KeyError(f"no property {name!r} in {self.scenario.path}; it has "
                       f"{[p.spec.name for p in self.properties]}")

    def format(self) -> str:
        """The whole report as text: one block per outcome and property, the coverage,
        and a last line with the counts."""
        tree = "the recorded tree"
        if self.replayed:
            tree = f"tree {self.scenario.tree!r} (replayed at OPC level, open loop)"
        elif self.given:
            tree = "the bag as given"
        lines = [f"scenario {self.scenario.path} on {self.bag_path} ({tree})"]
        lines += ["  " + o.format() for o in self.outcomes]
        lines += ["  " + p.format().replace("\n", "\n  ") for p in self.properties]
        lines.append("  " + self.coverage.format().replace("\n", "\n  "))
        items = len(self.outcomes) + len(self.properties)
        ok = sum(o.passed for o in self.outcomes) + sum(p.passed for p in self.properties)
        lines.append(f"{'PASS' if self.passed else 'FAIL'}: {ok} of {items} passed")
        return "\n".join(lines)


# ---------------------------------------------------------------------------- checking
def _replay(scenario: Scenario, replay_dir: Path | None) -> Path:
    try:  # imported by name: the playback module is optional and imports this one
        playback = importlib.import_module("pps_bt.bags.playback")
        replay = playback.replay
    except (ImportError, AttributeError) as exc:
        raise ScenarioError(
            f"{scenario.where(1)}: tree {scenario.tree!r} needs a replay of the bag "
            f"(pps_bt.bags.playback.replay), which this pps-bt does not have ({exc}); "
            f"judge the recorded run with tree: {RECORDED}") from None
    out = replay_dir or Path(tempfile.mkdtemp(prefix="pps-bt-replay-"))
    try:
        result = replay(scenario.bag, tree=scenario.tree, level="opc", out=out)
    except PPSBTError as exc:
        raise ScenarioError(f"{scenario.where(1)}: the replay of {scenario.bag} with tree "
                            f"{scenario.tree!r} failed: {exc}") from exc
    return Path(result.bag_path)


def check_bag(scenario: Scenario, bag_path: str | os.PathLike[str] | None = None, *,
              replay_dir: str | os.PathLike[str] | None = None) -> ScenarioReport:
    """Judge ``scenario`` on a bag.

    Args:
        scenario: from :func:`load_scenario`.
        bag_path: the bag to judge as it is (e.g. the output of a replay); None: the
            scenario's own bag, first replayed with the scenario's tree unless that is
            :data:`RECORDED`.
        replay_dir: where that replay writes its bag (default: a new temporary folder).

    Returns:
        The report; a property that cannot be judged (a topic or signal the bag lacks)
        is reported as an error, which is not a pass.

    Raises:
        ScenarioError: the bag cannot be opened, or a replay is needed and unavailable.
    """
    replayed, given = False, bag_path is not None
    if bag_path is None:
        if not scenario.bag.exists():
            raise ScenarioError(
                f"{scenario.where(scenario.bag_line)}: no bag at {scenario.bag} (the path is "
                "relative to the scenario file); record one with pps-bt run DIALOGUE --out "
                "DIR, or regenerate the samples with pps-bt bag samples --out tests/bags")
        if scenario.tree != RECORDED:
            bag_path = _replay(scenario, Path(replay_dir) if replay_dir else None)
            replayed = True
        else:
            bag_path = scenario.bag
    try:
        signals = BagSignals(BagReader(bag_path))
    except PPSBTError as exc:
        raise ScenarioError(f"{scenario.where(scenario.bag_line)}: {exc}") from None
    if signals.bag.message_count == 0:
        raise ScenarioError(f"{scenario.where(scenario.bag_line)}: the bag {bag_path} holds "
                            "no message: nothing to judge")
    outcomes = []
    for spec in scenario.outcomes:
        try:
            actual, start, end = signals.outcomes([spec.node])[spec.node]
            outcomes.append(OutcomeResult(spec, actual, start, end))
        except SignalError as exc:
            outcomes.append(OutcomeResult(spec, "", error=str(exc)))
    results = []
    for p in scenario.properties:
        try:
            verdict = check(p.prop, signals.signal, signals.start_s, signals.end_s)
        except (SignalError, PropertySyntaxError) as exc:
            results.append(PropertyResult(p, False, error=str(exc)))
            continue
        results.append(PropertyResult(p, verdict.passed, verdict.instant_s, verdict.reason,
                                      None, verdict))
    return ScenarioReport(scenario, Path(bag_path), replayed, tuple(outcomes), tuple(results),
                          Coverage.from_statuses(signals.coverage()), given)
