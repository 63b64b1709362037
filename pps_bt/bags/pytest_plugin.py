"""A pytest plugin that runs bag scenarios: ``pytest tests/bags/``.

Every ``*.scenario.yaml`` file becomes a test file with one item per expected sub-task
outcome (``outcome[Grasp]``) and one per property (``hand_clear_of_head``). The bag is
judged once per file (:func:`~pps_bt.bags.scenario.check_bag`); a failed item prints the
property, the instant it failed and why, the signals in the half second around that
instant, and which tree nodes ran, succeeded and failed. A property marked ``xfail:
why`` in the file is reported as an expected failure (strict: if it passes, the test
fails), and its report is printed at the end of the run. A file that does not load, a
missing bag or a signal the bag does not hold fails its items with the error's message
(an error is never an expected failure, and never a pass).

Use it from a ``conftest.py`` next to the scenarios (the hooks act on that folder only)::

    from pps_bt.bags.pytest_plugin import pytest_collect_file, pytest_terminal_summary
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from pps_bt.bags.scenario import (
    OutcomeResult,
    PropertyResult,
    Scenario,
    ScenarioReport,
    check_bag,
    load_scenario,
)
from pps_bt.errors import PPSBTError

__all__ = ["SUFFIX", "ScenarioFile", "ScenarioItem", "ScenarioFailure", "PropertyFailed",
           "pytest_collect_file", "pytest_terminal_summary"]

SUFFIX = ".scenario.yaml"
"""The file names the plugin collects."""

_REPORTS: list[ScenarioReport] = []


class ScenarioFailure(Exception):
    """An item of a scenario could not be judged (the file, the bag or a signal is at
    fault): its text is the whole explanation (no traceback)."""


class PropertyFailed(ScenarioFailure):
    """An item was judged and failed (the only failure an ``xfail`` mark expects)."""


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> ScenarioFile | None:
    """Collect ``*.scenario.yaml`` files."""
    if file_path.name.endswith(SUFFIX):
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


class ScenarioFile(pytest.File):
    """One scenario file: its items share one judgement of the bag."""

    scenario: Scenario | None = None
    load_error: str | None = None
    _report: ScenarioReport | None = None
    _error: str | None = None

    def collect(self) -> Iterator[pytest.Item]:
        try:
            self.scenario = load_scenario(self.path)
        except PPSBTError as exc:
            self.load_error = str(exc)
            yield ScenarioItem.from_parent(self, name="load", kind="load", key="")
            return
        for o in self.scenario.outcomes:
            yield ScenarioItem.from_parent(self, name=f"outcome[{o.node}]", kind="outcome",
                                           key=o.node)
        for p in self.scenario.properties:
            yield ScenarioItem.from_parent(self, name=p.name, kind="property", key=p.name)

    def report(self) -> ScenarioReport:
        """The scenario judged on its bag (once per file); raises the judging error."""
        if self._report is None and self._error is None:
            assert self.scenario is not None
            try:
                self._report = check_bag(self.scenario)
                _REPORTS.append(self._report)
            except PPSBTError as exc:
                self._error = str(exc)
        if self._error is not None:
            raise ScenarioFailure(self._error)
        assert self._report is not None
        return self._report


class ScenarioItem(pytest.Item):
    """One expected outcome or one property of a scenario."""

    def __init__(self, *, kind: str, key: str, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.kind, self.key = kind, key
        parent = self.parent
        assert isinstance(parent, ScenarioFile)
        scenario = parent.scenario
        reason = None
        if scenario is not None and kind == "property":
            reason = next(p for p in scenario.properties if p.name == key).xfail
        if reason is not None:
            self.add_marker(pytest.mark.xfail(reason=reason, strict=True,
                                              raises=PropertyFailed))

    def runtest(self) -> None:
        parent = self.parent
        assert isinstance(parent, ScenarioFile)
        if self.kind == "load":
            raise ScenarioFailure(parent.load_error or "the scenario does not load")
        report = parent.report()
        result: OutcomeResult | PropertyResult
        if self.kind == "outcome":
            result = next(o for o in report.outcomes if o.spec.node == self.key)
            text = result.format()
        else:
            result = report.property(self.key)
            text = result.format()
        if result.error is not None:
            raise ScenarioFailure(text)
        if not result.passed:
            raise PropertyFailed(f"{text}\n{report.coverage.format()}\n(bag: "
                                  f"{report.bag_path})")

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException],
                     style: Any = None) -> str | Any:
        if isinstance(excinfo.value, ScenarioFailure):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self) -> tuple[Path, int | None, str]:
        parent = self.parent
        assert isinstance(parent, ScenarioFile)
        line = None
        scenario = parent.scenario
        if scenario is not None:
            specs = scenario.outcomes if self.kind == "outcome" else scenario.properties
            for spec in specs:
                if getattr(spec, "node", None) == self.key or getattr(spec, "name", None) \
                        == self.key:
                    line = spec.line - 1
        return self.path, line, f"{self.path.name}::{self.name}"


def pytest_terminal_summary(terminalreporter: Any) -> None:
    """After the run: each scenario's tree coverage (nodes that ran, succeeded, failed),
    and the report of each property that failed as its ``xfail`` mark expected (pytest
    shows only the mark's reason for those)."""
    if not _REPORTS:
        return
    terminalreporter.section("bag scenarios: tree coverage")
    for report in _REPORTS:
        terminalreporter.write_line(f"{report.scenario.path.name} ({report.bag_path.name}): "
                                    + report.coverage.format().replace("\n", "\n    "))
    expected = [(r, p) for r in _REPORTS for p in r.properties
                if p.spec.xfail is not None and not p.passed and p.error is None]
    if expected:
        terminalreporter.section("bag scenarios: expected failures")
        for report, p in expected:
            terminalreporter.write_line(f"{report.scenario.path.name}::{p.format()}")
    _REPORTS.clear()
