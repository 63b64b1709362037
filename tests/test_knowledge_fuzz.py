"""The OPC's fuzzers with a small, derandomized budget (``pps-bt fuzz knowledge`` runs them
longer): random writes with a reopen after each accepted one, random queries, damaged files."""

from __future__ import annotations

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
