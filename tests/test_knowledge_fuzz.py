"""The OPC's fuzzers with a small, derandomized budget (``pps-bt fuzz knowledge`` runs them
longer): random writes with a reopen after each accepted one, random queries, damaged files."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pps_bt.experiments.knowledge_fuzzers import (
    StoreMachine,
    check_file,
    check_query,
    file_edits,
    query_store,
    query_texts,
)

_QUICK = settings(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

TestStoreMachine = StoreMachine.TestCase
TestStoreMachine.settings = settings(_QUICK, max_examples=50, stateful_step_count=10)


@settings(_QUICK, max_examples=400)
@given(query_texts())
def test_a_query_gives_a_result_or_a_syntax_error(text: str) -> None:
    check_query(query_store(), text)


@settings(_QUICK, max_examples=40)
@given(st.data())
def test_a_damaged_file_opens_or_is_refused_unchanged(data: st.DataObject) -> None:
    _, files = data.draw(file_edits())
    check_file(files)


def test_the_query_check_fails_on_a_wrong_answer_or_a_raw_error() -> None:
    """The query fuzzer's check is not vacuous: a store that answers wrongly, or raises
    anything but QuerySyntaxError, fails it."""
    opc = query_store()
    check_query(opc, "kind == object and valence > 0")  # the real store passes
    assert [e.name for e in opc.ask("kind == object and valence > 0")] == ["duck"]

    class Wrong:
        """The real store, except that ``ask`` answers nothing."""

        def __getattr__(self, name: str) -> object:
            return getattr(opc, name)

        def ask(self, text: str) -> list[object]:
            return []

    with pytest.raises(AssertionError):
        check_query(Wrong(), "kind == object and valence > 0")  # type: ignore[arg-type]

    class Raw(Wrong):
        def ask(self, text: str) -> list[object]:
            raise ValueError("raw")

    with pytest.raises(ValueError, match="raw"):
        check_query(Raw(), "valence >")  # type: ignore[arg-type]


def test_the_store_machine_catches_a_store_that_drifts_from_its_twin() -> None:
    """The stateful fuzzer's invariant fails when the file store and its memory twin
    disagree (here: a write that reaches only the twin)."""
    machine = StoreMachine()
    try:
        machine.fill()
        machine.agree()  # both hold the same seven entities
        machine.twin.set("duck", source="test", valence=-0.5)
        with pytest.raises(AssertionError):
            machine.agree()
    finally:
        machine.teardown()
