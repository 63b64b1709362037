"""The temporal-property language (pps_bt.bags.temporal): parsing with error positions, and
the semantics on hand-made series, against a direct loop over the instants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_bt.bags.signals import Series, SignalCall, SignalError
from pps_bt.bags.temporal import (
    Always,
    Before,
    PropertySyntaxError,
    PropertyTypeError,
    Verdict,
    check,
    parse_property,
)

T = np.round(np.arange(0.0, 10.0 + 1e-9, 0.5), 10)
D = 1.0 - 0.1 * T  # a distance closing at 0.1 m/s [m]
SERIES = {
    "distance": Series("distance(a, b)", "number", T, D, "m"),
    "status": Series('status("Release")', "string", np.array([0.0, 6.0]),
                     np.array(["RUNNING", "SUCCESS"], dtype=object)),
    "opc": Series('opc("held")', "bool", np.array([0.0, 4.0]), np.array([0.0, 1.0])),
    "said": Series('said(robot, "hi")', "event", np.array([3.0]), np.array([1.0])),
}


def run(text: str, series: dict[str, Series] | None = None) -> Verdict:
    table = SERIES if series is None else series
    return check(parse_property(text), lambda call: table[call.function], 0.0, 10.0)


def test_parse_builds_the_tree_and_lists_the_signals() -> None:
    p = parse_property('before(status("Release") == SUCCESS, opc("name == x"))')
    assert isinstance(p.root, Before)
    assert p.calls == (SignalCall("status", ("Release",)), SignalCall("opc", ("name == x",)))
    q = parse_property("always[1, 2.5] distance(r_hand, partner.head) > 0.1 and "
                       "not opc('x')")
    assert isinstance(q.root, Always) and (q.root.lo_s, q.root.hi_s) == (1.0, 2.5)
    assert q.calls[0] == SignalCall("distance", ("r_hand", "partner.head"))


@pytest.mark.parametrize(("text", "column", "words"), [
    ("distance(a, b) > 0.1", 1, "first instant only"),
    ("always distance(a, b) = 0.1", 23, "write =="),
    ("always (distance(a, b) > 0.1", 29, "close the parenthesis"),
    ("always dist > 0.1", 8, "not a signal call"),
    ('always status("R") == SUCESS', 23, "did you mean SUCCESS"),
    ("always distance(a, b) > 0.1cm", 28, "no unit"),
    ("always distance(a, b) > 0.1 distance(a, b) < 2", 29, "after a complete property"),
    ("eventually[3, 1] opc('x')", 11, "0 <= start <= end"),
    ("always opc('x') && opc('y')", 17, "write 'and'"),
    ("within(x, opc('a'), opc('b'))", 8, "delay"),
    ("always 'unclosed", 8, "never closed"),
    ("", 1, "empty"),
])
def test_syntax_errors_say_where_and_how_to_fix(text: str, column: int, words: str) -> None:
    with pytest.raises(PropertySyntaxError, match=words) as err:
        parse_property(text)
    assert err.value.position == column - 1
    assert f"(at column {column})" in str(err.value)
    assert str(err.value).splitlines()[-1] == "  " + " " * (column - 1) + "^"


@pytest.mark.parametrize(("text", "words"), [
    ("always distance(a, b)", "not a condition"),
    ('always status("R") > 1', "do not compare"),
    ('always status("R") == "DONE"', "a status is one of"),
    ('always opc("x") > true', "== and != only"),
])
def test_type_errors(text: str, words: str) -> None:
    with pytest.raises(PropertyTypeError, match=words):
        run(text)


@pytest.mark.parametrize("threshold", [0.95, 0.62, 0.35, 0.05])
def test_a_wrong_threshold_fails_at_the_first_instant_it_is_crossed(threshold: float) -> None:
    v = run(f"always distance(a, b) > {threshold}")
    expected = T[np.flatnonzero(~(D > threshold))[0]]
    assert not v.passed and v.instant_s == pytest.approx(expected)
    assert f"not > {threshold:g}" in v.reason
    assert run("always distance(a, b) > -0.1").passed  # 0.0 at 10 s is > -0.1


def test_eventually_and_windows() -> None:
    assert run("eventually distance(a, b) < 0.31").passed  # 0.3 at 7 s
    v = run("eventually[0, 5] distance(a, b) < 0.31")
    assert not v.passed and v.instant_s == 5.0 and "closest" in v.reason and "0.5" in v.reason
    assert run("eventually[6.5, 7] distance(a, b) < 0.31").passed
    assert not run("always[0, 6.5] distance(a, b) > 0.35").passed  # 0.35 at 6.5 s
    assert run("always[0, 6] distance(a, b) > 0.35").passed
    v = run("never[5, inf] distance(a, b) < 0.29")
    assert not v.passed and v.instant_s == 7.5 and "< 0.29" in v.reason


def test_before_after_within_until() -> None:
    # the status succeeds at 6 s, the OPC query holds from 4 s, the robot speaks at 3 s
    assert run('before(status("R") == SUCCESS, opc("held"))').passed
    v = run('before(opc("held"), status("R") == SUCCESS)')
    assert not v.passed and v.instant_s == 4.0 and "has not held yet" in v.reason
    assert run('within(2.0, opc("held"), status("R") == SUCCESS)').passed
    v = run('within(1.5, opc("held"), status("R") == SUCCESS)')
    assert not v.passed and v.instant_s == 4.0
    v = run('after(opc("held"), distance(a, b) > 0.55)')
    assert not v.passed and v.instant_s == 4.5  # 0.6 at 4 s, 0.55 at 4.5 s
    assert run('not opc("held") until said(robot, "hi")').passed
    v = run('opc("held") until said(robot, "hi")')
    assert not v.passed and v.instant_s == 0.0
    assert run('eventually[0, 3] said(robot, "hi")').passed
    assert not run('eventually[0, 2.9] said(robot, "hi")').passed


def test_vacuous_properties_say_so() -> None:
    never = Series('opc("never")', "bool", np.array([0.0]), np.array([0.0]))
    v = run('before(opc("never"), status("R") == SUCCESS)', {**SERIES, "opc": never})
    assert v.passed and v.vacuous
    assert not run('before(status("R") == SUCCESS, opc("held"))').vacuous


def test_unknown_instants_are_skipped_and_all_unknown_is_an_error() -> None:
    gap = D.copy()
    gap[(T > 2) & (T < 8)] = math.nan  # the partner left the view
    series = {**SERIES, "distance": Series("distance(a, b)", "number", T, gap, "m")}
    assert run("always distance(a, b) > 0.65 or distance(a, b) < 0.25", series).passed
    assert not run("always distance(a, b) > 0.65 or distance(a, b) < 0.25").passed
    v = run("always distance(a, b) > 0.2", series)
    assert not v.passed and v.instant_s == 8.0
    unknown = Series("distance(a, b)", "number", T, np.full(T.shape, math.nan), "m")
    with pytest.raises(SignalError, match="no sample with a known value"):
        run("always distance(a, b) > 0.2", {**SERIES, "distance": unknown})
    late = Series("distance(a, b)", "number", np.array([20.0]), np.array([1.0]), "m")
    with pytest.raises(SignalError, match="unknown on this bag"):
        run("always distance(a, b) > 0.2", {**SERIES, "distance": late})


def test_failure_window_shows_the_signals_around_the_instant() -> None:
    v = run("always distance(a, b) > 0.35")
    table = v.window(v.instant_s or 0.0, 0.5).splitlines()
    assert table[0].split() == ["t", "[s]", "distance(a,", "b)", "[m]"]
    assert [r.split()[0] for r in table[1:]] == ["6.000", "6.500", "7.000"]
    assert table[2].split()[1:] == ["<", "0.35"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_windowed_operators_agree_with_a_loop_over_the_instants(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.choice(np.arange(0.0, 20.0, 0.25), size=40, replace=False))
    x = rng.choice([0.0, 1.0, math.nan], size=t.size, p=[0.3, 0.6, 0.1])
    s = Series('opc("x")', "bool", t, x)
    for lo, hi in ((0.0, math.inf), (0.0, 2.0), (1.0, 3.5), (0.5, 0.5)):
        window = "" if math.isinf(hi) else f"[{lo:g}, {hi:g}]"
        for op in ("always", "eventually"):
            prop = parse_property(f"{op}{window} opc('x')")
            inside = x[(t >= t[0] + lo - 1e-9) & (t <= t[0] + hi + 1e-9)]
            known = inside[~np.isnan(inside)]
            if known.size == 0:
                with pytest.raises(SignalError):
                    check(prop, lambda c: s, t[0], t[-1])
                continue
            v = check(prop, lambda c: s, t[0], t[-1])
            want = bool((known == 1).all()) if op == "always" else bool((known == 1).any())
            assert v.passed == want, (op, lo, hi)
