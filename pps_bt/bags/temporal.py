"""Temporal properties over the signals of a bag: a small language and its checker.

A property is one line such as::

    always distance(r_hand, partner.head) > 0.10
    before(status("Release") == SUCCESS, opc("name == octopus and relation(partner, holds, self)"))
    within(3.0, said(partner, "give me"), said(robot, "I will give"))
    eventually[0, 25] status("Give") == SUCCESS

Grammar (keywords are lower case; ``#`` starts nothing, a property is one expression)::

    property   := expr EOF
    expr       := quantified | implication
    quantified := ("always" | "eventually" | "never") [window] expr
    window     := "[" NUMBER "," (NUMBER | "inf") "]"      seconds after the instant
    implication:= until ["implies" expr]
    until      := disjunct ["until" disjunct]
    disjunct   := conjunct ("or" conjunct)*
    conjunct   := unary ("and" unary)*
    unary      := "not" unary | primary
    primary    := "(" expr ")" | quantified
                | ("before" | "after") "(" expr "," expr ")"
                | "within" "(" NUMBER "," expr "," expr ")"
                | comparison
    comparison := term [("<" | "<=" | ">" | ">=" | "==" | "!=") term]
    term       := NUMBER | STRING | "true" | "false" | STATUS | call
    call       := NAME "(" [arg ("," arg)*] ")"        a signal (pps_bt.bags.signals)
    arg        := call | NAME | STRING | NUMBER       NAME may hold dots: partner.head

``STATUS`` is ``SUCCESS``, ``FAILURE``, ``RUNNING`` or ``INVALID``. A quantifier reaches
as far right as it can: ``always A and B`` is ``always (A and B)``.

Semantics. A property is judged on a timeline: the union of the sample stamps of every
signal it names, within the bag's span [s, sim time]. Each signal holds its last value
between its samples (an event is true only at its stamps); it is *unknown* before its
first sample and wherever the bag says nothing (a partner part while no partner is in
the OPC). ``and``, ``or``, ``not`` and ``implies`` are three-valued (Kleene). At an
instant t, with the window [a, b] (default [0, inf]) taken from t:

* ``always[a, b] P``: P is not false at any instant of [t+a, t+b] (unknown instants are
  skipped; if every instant is unknown, so is the result);
* ``eventually[a, b] P``: P is true at some instant of [t+a, t+b];
* ``never[a, b] P``: ``always[a, b] not P``;
* ``P until Q``: Q is true at some instant from t on, and P at every instant before it;
* ``before(A, B)``: whenever A is true (from t on), B was true at least once (at or
  before that instant): "A only after B";
* ``after(A, P)``: once A has been true, P is never false;
* ``within(D, A, B)``: each time A becomes true, B is true within D seconds.

A property is checked at the timeline's first instant, so every signal must be under a
temporal operator (``distance(a, b) > 0.1`` alone is refused: write ``always``). A
failure names its instant and why (:attr:`Verdict.reason`); a property whose value is
unknown there (no sample of a signal it needs) is an error, never a pass.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from pps_bt.bags.errors import BagError
from pps_bt.bags.signals import SIGNAL_KINDS, STATUSES, Kind, Series, SignalCall, SignalError
from pps_bt.errors import ConfigurationError

__all__ = [
    "Property", "PropertySyntaxError", "PropertyTypeError", "Verdict", "parse_property",
    "check", "Node", "Const", "Signal", "Compare", "Not", "And", "Or", "Implies", "Always",
    "Eventually", "Until", "Before", "After", "Within", "KEYWORDS",
]

KEYWORDS = ("always", "eventually", "never", "until", "implies", "before", "after", "within",
            "and", "or", "not", "true", "false", "inf")
"""The reserved words of the language."""

_OPS = ("<=", ">=", "==", "!=", "<", ">")


class PropertySyntaxError(BagError, ConfigurationError):
    """A property does not parse; the message shows the text with a caret at the error.

    Attributes:
        text: the property.
        position: 0-based offset of the error in ``text``.
        reason: what is wrong and how to write it instead.
    """

    def __init__(self, text: str, position: int, reason: str) -> None:
        self.text, self.position, self.reason = text, position, reason
        super().__init__(f"{reason} (at column {position + 1})\n  {text}\n  "
                         f"{' ' * position}^")


class PropertyTypeError(PropertySyntaxError):
    """A property parses but compares or combines values of the wrong kinds
    (a number as a condition, a status with a number, ...)."""


# ---------------------------------------------------------------------------- syntax tree
@dataclass(frozen=True, eq=False)
class _Node:
    span: tuple[int, int]


@dataclass(frozen=True, eq=False)
class Const(_Node):
    """A literal: a number, a string, a status name, true or false."""

    value: float | str | bool


@dataclass(frozen=True, eq=False)
class Signal(_Node):
    """A signal named by a call (``distance(r_hand, partner.head)``)."""

    call: SignalCall


@dataclass(frozen=True, eq=False)
class Compare(_Node):
    """``left op right``."""

    op: str
    left: Const | Signal
    right: Const | Signal


@dataclass(frozen=True, eq=False)
class Not(_Node):
    """``not item``."""

    item: Node


@dataclass(frozen=True, eq=False)
class And(_Node):
    """``a and b and ...``."""

    items: tuple[Node, ...]


@dataclass(frozen=True, eq=False)
class Or(_Node):
    """``a or b or ...``."""

    items: tuple[Node, ...]


@dataclass(frozen=True, eq=False)
class Implies(_Node):
    """``a implies b``."""

    left: Node
    right: Node


@dataclass(frozen=True, eq=False)
class Always(_Node):
    """``always[lo, hi] item`` (``never`` is ``always not``); the window in seconds after
    the instant."""

    lo_s: float
    hi_s: float
    item: Node


@dataclass(frozen=True, eq=False)
class Eventually(_Node):
    """``eventually[lo, hi] item``."""

    lo_s: float
    hi_s: float
    item: Node


@dataclass(frozen=True, eq=False)
class Until(_Node):
    """``left until right``."""

    left: Node
    right: Node


@dataclass(frozen=True, eq=False)
class Before(_Node):
    """``before(a, b)``: whenever a holds, b has held."""

    a: Node
    b: Node


@dataclass(frozen=True, eq=False)
class After(_Node):
    """``after(a, p)``: once a has held, p holds."""

    a: Node
    p: Node


@dataclass(frozen=True, eq=False)
class Within(_Node):
    """``within(d, a, b)``: each rise of a is followed by b within d seconds."""

    d_s: float
    a: Node
    b: Node


Node = Union[Const, Signal, Compare, Not, And, Or, Implies, Always, Eventually, Until,  # noqa: UP007
             Before, After, Within]
_TEMPORAL = (Always, Eventually, Until, Before, After, Within)


# ---------------------------------------------------------------------------- tokens
@dataclass(frozen=True)
class _Token:
    kind: str  # NAME NUMBER STRING OP PUNCT EOF
    text: str
    pos: int
    value: Any = None


def _tokenize(text: str) -> list[_Token]:
    out: list[_Token] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
            continue
        start = i
        if c in "\"'":
            i += 1
            chars = []
            while i < n and text[i] != c:
                if text[i] == "\\" and i + 1 < n and text[i + 1] in (c, "\\"):
                    i += 1
                chars.append(text[i])
                i += 1
            if i >= n:
                raise PropertySyntaxError(text, start, f"the string opened with {c} is "
                                          "never closed")
            i += 1
            out.append(_Token("STRING", text[start:i], start, "".join(chars)))
        elif c.isdigit() or (c in "-." and i + 1 < n and (text[i + 1].isdigit()
                                                          or text[i + 1] == ".")):
            i += 1
            while i < n and (text[i].isdigit() or text[i] in ".eE" or
                             (text[i] in "+-" and text[i - 1] in "eE")):
                i += 1
            literal = text[start:i]
            try:
                value = float(literal)
            except ValueError:
                raise PropertySyntaxError(text, start, f"{literal!r} is not a number") from None
            if i < n and (text[i].isalpha() or text[i] == "_"):
                raise PropertySyntaxError(text, i, f"unexpected {text[i]!r} after the number "
                                          f"{literal} (numbers carry no unit: metres, "
                                          "seconds)")
            out.append(_Token("NUMBER", literal, start, value))
        elif c.isalpha() or c == "_":
            while i < n and (text[i].isalnum() or text[i] in "_."):
                i += 1
            word = text[start:i]
            if word.endswith("."):
                raise PropertySyntaxError(text, i - 1, f"{word!r} ends with a dot")
            out.append(_Token("NAME", word, start, word))
        elif text[i:i + 2] in _OPS[:4]:
            out.append(_Token("OP", text[i:i + 2], start))
            i += 2
        elif c in "<>":
            out.append(_Token("OP", c, start))
            i += 1
        elif c == "=":
            raise PropertySyntaxError(text, start, "a single '=' is not a comparison: write ==")
        elif c in "()[],":
            out.append(_Token("PUNCT", c, start))
            i += 1
        elif text[i:i + 2] in ("&&", "||") or c == "!":
            word = {"&&": "and", "||": "or"}.get(text[i:i + 2], "not")
            raise PropertySyntaxError(text, start, f"write {word!r}, not {text[i:i + 2]!r}")
        else:
            raise PropertySyntaxError(text, start, f"unexpected character {c!r}")
    out.append(_Token("EOF", "", n))
    return out


# ---------------------------------------------------------------------------- parser
class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.k = 0

    @property
    def tok(self) -> _Token:
        return self.tokens[self.k]

    def error(self, reason: str, tok: _Token | None = None) -> PropertySyntaxError:
        return PropertySyntaxError(self.text, (tok or self.tok).pos, reason)

    def is_word(self, *words: str) -> bool:
        return self.tok.kind == "NAME" and self.tok.text in words

    def is_punct(self, c: str) -> bool:
        return self.tok.kind == "PUNCT" and self.tok.text == c

    def take(self) -> _Token:
        tok = self.tok
        self.k += 1
        return tok

    def expect(self, c: str, what: str) -> _Token:
        if not self.is_punct(c):
            got = "the end" if self.tok.kind == "EOF" else repr(self.tok.text)
            raise self.error(f"expected {c!r} {what}, found {got}")
        return self.take()

    def end(self, start: int) -> tuple[int, int]:
        prev = self.tokens[self.k - 1]
        return (start, prev.pos + len(prev.text))

    def property(self) -> Node:
        if self.tok.kind == "EOF":
            raise self.error("the property is empty")
        node = self.expr()
        if self.tok.kind != "EOF":
            hint = " (join two conditions with and / or)" if self.tok.kind != "PUNCT" else ""
            raise self.error(f"unexpected {self.tok.text!r} after a complete property{hint}")
        return node

    def expr(self) -> Node:
        if self.is_word("always", "eventually", "never"):
            return self.quantified()
        return self.implication()

    def number(self, what: str) -> float:
        if self.is_word("inf"):
            self.take()
            return math.inf
        if self.tok.kind != "NUMBER":
            raise self.error(f"expected a number {what}")
        return float(self.take().value)

    def quantified(self) -> Node:
        tok = self.take()
        lo, hi = 0.0, math.inf
        if self.is_punct("["):
            bracket = self.take()
            lo = self.number("(the window's start [s])")
            self.expect(",", "between the window's bounds")
            hi = self.number("(the window's end [s], or inf)")
            self.expect("]", "to close the window")
            if not (0 <= lo <= hi) or math.isinf(lo):
                raise self.error(f"the window [{lo:g}, {hi:g}] must have 0 <= start <= end "
                                 "[s]", bracket)
        if self.tok.kind == "EOF":
            raise self.error(f"{tok.text} needs a condition after it")
        item = self.expr()
        span = self.end(tok.pos)
        if tok.text == "eventually":
            return Eventually(span, lo, hi, item)
        if tok.text == "never":
            return Always(span, lo, hi, Not(item.span, item))
        return Always(span, lo, hi, item)

    def implication(self) -> Node:
        start = self.tok.pos
        left = self.until()
        if self.is_word("implies"):
            self.take()
            right = self.expr()
            return Implies(self.end(start), left, right)
        return left

    def until(self) -> Node:
        start = self.tok.pos
        left = self.disjunct()
        if self.is_word("until"):
            self.take()
            right = self.disjunct()
            return Until(self.end(start), left, right)
        return left

    def disjunct(self) -> Node:
        start = self.tok.pos
        items = [self.conjunct()]
        while self.is_word("or"):
            self.take()
            items.append(self.conjunct())
        return items[0] if len(items) == 1 else Or(self.end(start), tuple(items))

    def conjunct(self) -> Node:
        start = self.tok.pos
        items = [self.unary()]
        while self.is_word("and"):
            self.take()
            items.append(self.unary())
        return items[0] if len(items) == 1 else And(self.end(start), tuple(items))

    def unary(self) -> Node:
        if self.is_word("not"):
            tok = self.take()
            item = self.unary()
            return Not(self.end(tok.pos), item)
        return self.primary()

    def primary(self) -> Node:
        tok = self.tok
        if self.is_punct("("):
            self.take()
            node = self.expr()
            self.expect(")", "to close the parenthesis")
            return node
        if self.is_word("always", "eventually", "never"):
            return self.quantified()
        if self.is_word("before", "after", "within"):
            self.take()
            self.expect("(", f"after {tok.text}")
            d = None
            if tok.text == "within":
                d = self.number("(the delay [s]) as within's first argument")
                if not (d >= 0 and math.isfinite(d)):
                    raise self.error(f"within's delay {d:g} must be a finite time >= 0 [s]")
                self.expect(",", "after the delay")
            a = self.expr()
            self.expect(",", f"between {tok.text}'s conditions")
            b = self.expr()
            self.expect(")", f"to close {tok.text}(...)")
            span = self.end(tok.pos)
            if d is not None:
                return Within(span, d, a, b)
            return Before(span, a, b) if tok.text == "before" else After(span, a, b)
        return self.comparison()

    def comparison(self) -> Node:
        start = self.tok.pos
        left = self.term()
        if self.tok.kind == "OP":
            op = self.take().text
            right = self.term()
            return Compare(self.end(start), op, left, right)
        return left

    def term(self) -> Const | Signal:
        tok = self.tok
        if tok.kind == "NUMBER":
            self.take()
            return Const((tok.pos, tok.pos + len(tok.text)), float(tok.value))
        if tok.kind == "STRING":
            self.take()
            return Const((tok.pos, tok.pos + len(tok.text)), str(tok.value))
        if tok.kind == "NAME":
            if tok.text in ("true", "false"):
                self.take()
                return Const((tok.pos, tok.pos + len(tok.text)), tok.text == "true")
            if tok.text in STATUSES:
                self.take()
                return Const((tok.pos, tok.pos + len(tok.text)), tok.text)
            close = difflib.get_close_matches(tok.text, STATUSES, 1)
            if close and self.tokens[self.k + 1].text != "(":
                raise self.error(f"{tok.text!r} is not a status: did you mean {close[0]}?")
            if tok.text in KEYWORDS:
                raise self.error(f"{tok.text!r} cannot stand here: a condition is expected")
            call = self.call()
            return Signal(self.end(tok.pos), call)
        got = "the end" if tok.kind == "EOF" else repr(tok.text)
        raise self.error(f"expected a condition (a signal, a number, a string), found {got}")

    def call(self) -> SignalCall:
        tok = self.take()
        if not self.is_punct("("):
            raise self.error(f"{tok.text!r} is not a signal call or a constant: signals take "
                             f"parentheses ({tok.text}(...)); statuses are "
                             f"{', '.join(STATUSES)}; strings are quoted", tok)
        self.take()
        args: list[str | float | SignalCall] = []
        if not self.is_punct(")"):
            while True:
                a = self.tok
                if a.kind == "NAME" and self.tokens[self.k + 1].text == "(" \
                        and self.tokens[self.k + 1].kind == "PUNCT":
                    args.append(self.call())
                elif a.kind in ("NAME", "STRING"):
                    args.append(str(self.take().value))
                elif a.kind == "NUMBER":
                    args.append(float(self.take().value))
                else:
                    raise self.error(f"expected an argument of {tok.text}(...)")
                if self.is_punct(","):
                    self.take()
                    continue
                break
        self.expect(")", f"to close {tok.text}(...)")
        return SignalCall(tok.text, tuple(args))


# ---------------------------------------------------------------------------- property
@dataclass(frozen=True)
class Property:
    """A parsed property.

    Attributes:
        text: as written.
        root: its syntax tree.
        calls: the signals it names, in order of first appearance.
    """

    text: str
    root: Node
    calls: tuple[SignalCall, ...] = field(default=())

    def source(self, node: Node) -> str:
        """The text of one node of :attr:`root`."""
        return self.text[node.span[0]:node.span[1]].strip()


def _children(node: Node) -> Sequence[Node]:
    if isinstance(node, Compare):
        return (node.left, node.right)
    if isinstance(node, Not):
        return (node.item,)
    if isinstance(node, And | Or):
        return node.items
    if isinstance(node, Implies | Until):
        return (node.left, node.right)
    if isinstance(node, Always | Eventually):
        return (node.item,)
    if isinstance(node, Before | Within):
        return (node.a, node.b)
    if isinstance(node, After):
        return (node.a, node.p)
    return ()


def parse_property(text: str) -> Property:
    """Parse one property.

    Raises:
        PropertySyntaxError: with the position of the first error and how to fix it; also
            when a signal is not under a temporal operator.
        PropertyTypeError: a comparison of mismatched kinds, a number as a condition
            (known from the signal functions, :data:`~pps_bt.bags.signals.SIGNAL_KINDS`).
    """
    if not isinstance(text, str):
        raise PropertySyntaxError(repr(text), 0, f"a property is a string, not "
                                  f"{type(text).__name__}")
    root = _Parser(text).property()
    calls: dict[SignalCall, None] = {}

    def walk(node: Node, scoped: bool) -> None:
        if isinstance(node, Signal | Compare) and not scoped:
            raise PropertySyntaxError(
                text, node.span[0], f"{text[node.span[0]:node.span[1]]!r} would be checked "
                "at the first instant only: put it under always, eventually, never, until, "
                "before, after or within")
        if isinstance(node, Signal):
            calls.setdefault(node.call)
        for child in _children(node):
            walk(child, scoped or isinstance(node, _TEMPORAL))

    walk(root, False)
    prop = Property(text, root, tuple(calls))
    kinds = {c: SIGNAL_KINDS.get(c.function) for c in prop.calls}
    _Checker(prop, np.zeros(0), {}, kinds).check_types(root)
    return prop


# ---------------------------------------------------------------------------- checking
@dataclass(frozen=True)
class Verdict:
    """A property judged on a bag.

    Attributes:
        passed: True or False (an unknown result raises instead).
        instant_s: sim time of the failure [s] (None when it passed).
        reason: why it failed, quoting the property's parts and the values seen.
        vacuous: a before / after / within / implies whose trigger never held.
        timeline_s: (n,) the instants it was judged on [s].
        samples: signal name -> its (n,) values on the timeline.
        units: signal name -> its unit.
    """

    passed: bool
    instant_s: float | None
    reason: str
    vacuous: bool
    timeline_s: np.ndarray
    samples: dict[str, np.ndarray]
    units: dict[str, str]

    def window(self, time_s: float, half_width_s: float = 0.5, rows: int = 9) -> str:
        """The signals at the instants of [t - w, t + w] (at most ``rows``, the failure's
        instant among them), as a small text table."""
        t = self.timeline_s
        idx = np.flatnonzero(np.abs(t - time_s) <= half_width_s + 1e-9)
        if idx.size > rows:
            centre = int(np.argmin(np.abs(t - time_s)))
            keep = np.linspace(idx[0], idx[-1], rows).round().astype(int)
            idx = np.unique(np.concatenate([keep, [centre]]))
        names = list(self.samples)
        heads = ["t [s]"] + [f"{n} [{self.units[n]}]" if self.units.get(n) else n
                             for n in names]
        table = [[f"{t[i]:.3f}" + (" <" if abs(t[i] - time_s) < 1e-9 else "")]
                 + [_fmt(self.samples[n][i]) for n in names] for i in idx]
        widths = [max(len(h), *(len(r[c]) for r in table)) if table else len(h)
                  for c, h in enumerate(heads)]
        lines = ["  ".join(h.ljust(w) for h, w in zip(heads, widths, strict=True))]
        lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in table]
        return "\n".join(line.rstrip() for line in lines)


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "unknown"
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    return str(v)


_NAN = math.nan


def _and(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.where((a == 0) | (b == 0), 0.0, np.where((a == 1) & (b == 1), 1.0, _NAN))


def _or(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.where((a == 1) | (b == 1), 1.0, np.where((a == 0) & (b == 0), 0.0, _NAN))


def _not(a: np.ndarray) -> np.ndarray:
    return np.where(np.isnan(a), _NAN, 1.0 - a)


class _Checker:
    """Values of every node on the timeline (memoised), and why a node is false."""

    def __init__(self, prop: Property, timeline: np.ndarray,
                 samples: dict[SignalCall, np.ndarray],
                 kinds: Mapping[SignalCall, Kind | None]) -> None:
        self.prop, self.t, self.samples, self.kinds = prop, timeline, samples, kinds
        self.n = int(timeline.size)
        self.memo: dict[int, np.ndarray] = {}
        self.vacuous = False

    # -- kinds ------------------------------------------------------------------------
    def kind(self, node: Node) -> str:
        if isinstance(node, Const):
            if isinstance(node.value, bool):
                return "bool"
            return "number" if isinstance(node.value, float) else "string"
        if isinstance(node, Signal):
            k = self.kinds.get(node.call)
            if k is None:  # an unknown function: the signal lookup reports it
                return "any"
            return "bool" if k == "event" else k
        return "bool"

    def type_error(self, node: Node, reason: str) -> PropertyTypeError:
        return PropertyTypeError(self.prop.text, node.span[0], reason)

    def check_types(self, node: Node) -> None:
        if isinstance(node, Compare):
            lk, rk = self.kind(node.left), self.kind(node.right)
            if "any" in (lk, rk):
                return
            if lk != rk:
                raise self.type_error(node, f"{self.prop.source(node.left)} is a {lk} and "
                                      f"{self.prop.source(node.right)} a {rk}: they do not "
                                      "compare")
            if lk != "number" and node.op not in ("==", "!="):
                raise self.type_error(node, f"{lk}s compare with == and != only, not "
                                      f"{node.op}")
            for const, other in ((node.left, node.right), (node.right, node.left)):
                if isinstance(const, Const) and isinstance(other, Signal) and \
                        other.call.function == "status" and const.value not in STATUSES:
                    raise self.type_error(const, f"a status is one of {', '.join(STATUSES)}, "
                                          f"not {const.value!r}")
            return
        if isinstance(node, Const | Signal):
            if self.kind(node) not in ("bool", "any"):
                raise self.type_error(node, f"{self.prop.source(node)} is a {self.kind(node)}, "
                                      "not a condition: compare it (e.g. > 0.1, == SUCCESS)")
            return
        for child in _children(node):
            self.check_types(child)

    # -- values -----------------------------------------------------------------------
    def value(self, node: Node) -> np.ndarray:
        got = self.memo.get(id(node))
        if got is None:
            got = self.memo[id(node)] = self._value(node)
        return got

    def raw(self, node: Const | Signal) -> np.ndarray:
        if isinstance(node, Signal):
            return self.samples[node.call]
        out = np.empty(self.n, dtype=object if isinstance(node.value, str) else np.float64)
        out[:] = float(node.value) if not isinstance(node.value, str) else node.value
        return out

    def window(self, lo_s: float, hi_s: float) -> tuple[np.ndarray, np.ndarray]:
        lo = np.searchsorted(self.t, self.t + lo_s - 1e-9, side="left")
        hi = self.n if math.isinf(hi_s) else np.searchsorted(self.t, self.t + hi_s + 1e-9,
                                                            side="right")
        return lo, np.asarray(hi) if not isinstance(hi, int) else np.full(self.n, hi)

    @staticmethod
    def count(mask: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        c = np.concatenate([[0], np.cumsum(mask)])
        out: np.ndarray = c[hi] - c[lo]
        return out

    def always(self, x: np.ndarray, lo_s: float = 0.0, hi_s: float = math.inf) -> np.ndarray:
        lo, hi = self.window(lo_s, hi_s)
        n_false, n_known = self.count(x == 0, lo, hi), self.count(~np.isnan(x), lo, hi)
        return np.where(n_false > 0, 0.0, np.where(n_known > 0, 1.0, _NAN))

    def eventually(self, x: np.ndarray, lo_s: float = 0.0, hi_s: float = math.inf
                   ) -> np.ndarray:
        lo, hi = self.window(lo_s, hi_s)
        n_true, n_known = self.count(x == 1, lo, hi), self.count(~np.isnan(x), lo, hi)
        return np.where(n_true > 0, 1.0, np.where(n_known > 0, 0.0, _NAN))

    @staticmethod
    def once(x: np.ndarray) -> np.ndarray:
        return np.maximum.accumulate(x == 1).astype(np.float64) if x.size else x

    @staticmethod
    def rise(x: np.ndarray) -> np.ndarray:
        on = x == 1
        prev = np.concatenate([[False], on[:-1]])
        return np.where(np.isnan(x), _NAN, (on & ~prev).astype(np.float64))

    def _value(self, node: Node) -> np.ndarray:
        if isinstance(node, Const | Signal):
            return self.raw(node).astype(np.float64)
        if isinstance(node, Compare):
            a, b = self.raw(node.left), self.raw(node.right)
            if a.dtype == object or b.dtype == object:
                known = np.array([x is not None and y is not None for x, y in zip(a, b,
                                                                                 strict=True)])
                eq = np.array([x == y for x, y in zip(a, b, strict=True)])
                res = eq if node.op == "==" else ~eq
                return np.where(known, res.astype(np.float64), _NAN)
            ops: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
                "<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal,
                "==": np.equal, "!=": np.not_equal}
            known = ~(np.isnan(a) | np.isnan(b))
            with np.errstate(invalid="ignore"):
                return np.where(known, ops[node.op](a, b).astype(np.float64), _NAN)
        if isinstance(node, Not):
            return _not(self.value(node.item))
        if isinstance(node, And | Or):
            acc = self.value(node.items[0])
            for item in node.items[1:]:
                acc = (_and if isinstance(node, And) else _or)(acc, self.value(item))
            return acc
        if isinstance(node, Implies):
            return _or(_not(self.value(node.left)), self.value(node.right))
        if isinstance(node, Always):
            return self.always(self.value(node.item), node.lo_s, node.hi_s)
        if isinstance(node, Eventually):
            return self.eventually(self.value(node.item), node.lo_s, node.hi_s)
        if isinstance(node, Until):
            a, b = self.value(node.left), self.value(node.right)
            out = np.empty(self.n)
            nxt = 0.0  # past the end: right never held
            for i in range(self.n - 1, -1, -1):
                nxt = float(_or(b[i:i + 1], _and(a[i:i + 1], np.array([nxt])))[0])
                out[i] = nxt
            return out
        if isinstance(node, Before):
            return self.always(_or(_not(self.value(node.a)), self.once(self.value(node.b))))
        if isinstance(node, After):
            return self.always(_or(_not(self.once(self.value(node.a))), self.value(node.p)))
        if isinstance(node, Within):
            rise = self.rise(self.value(node.a))
            return self.always(_or(_not(rise), self.eventually(self.value(node.b), 0.0,
                                                               node.d_s)))
        raise TypeError(f"not a property node: {node!r}")

    # -- why --------------------------------------------------------------------------
    def at(self, i: int) -> str:
        return f"t = {self.t[i]:.3f} s"

    def span(self, i: int, lo_s: float, hi_s: float) -> tuple[int, int]:
        lo, hi = self.window(lo_s, hi_s)
        return int(lo[i]), int(hi[i])

    def why(self, node: Node, i: int) -> tuple[float, str]:
        """The instant [s] and the reason ``node`` is false at index ``i``."""
        src = self.prop.source
        if isinstance(node, Compare):
            a, b = self.raw(node.left)[i], self.raw(node.right)[i]
            return self.t[i], f"{src(node.left)} = {_fmt(a)}, not {node.op} {_fmt(b)}"
        if isinstance(node, Const | Signal):
            return self.t[i], f"{src(node)} is false"
        if isinstance(node, Not):
            item = node.item
            if isinstance(item, Compare):
                a, b = self.raw(item.left)[i], self.raw(item.right)[i]
                return self.t[i], f"{src(item.left)} = {_fmt(a)}, {item.op} {_fmt(b)}"
            return self.t[i], f"{src(item)} is true"
        if isinstance(node, And):
            item = next(c for c in node.items if self.value(c)[i] == 0)
            return self.why(item, i)
        if isinstance(node, Or):
            reasons = [self.why(c, i)[1] for c in node.items]
            return self.t[i], "; and ".join(reasons)
        if isinstance(node, Implies):
            t, reason = self.why(node.right, i)
            return t, f"{src(node.left)} holds at {self.at(i)} but {reason}"
        if isinstance(node, Always):
            lo, hi = self.span(i, node.lo_s, node.hi_s)
            x = self.value(node.item)
            j = lo + int(np.flatnonzero(x[lo:hi] == 0)[0])
            t, reason = self.why(node.item, j)
            return t, f"at {self.at(j)}: {reason}"
        if isinstance(node, Eventually):
            lo, hi = self.span(i, node.lo_s, node.hi_s)
            a, b = self.t[i] + node.lo_s, min(self.t[i] + node.hi_s, float(self.t[-1]))
            return self.t[hi - 1], (f"{src(node.item)} is never true in [{a:.3f}, {b:.3f}] s"
                                    f"{self.closest(node.item, lo, hi)}")
        if isinstance(node, Until):
            a, b = self.value(node.left), self.value(node.right)
            for j in range(i, self.n):
                if b[j] == 1:
                    break
                if a[j] != 1:
                    t, reason = self.why(node.left, j) if a[j] == 0 else \
                        (self.t[j], f"{src(node.left)} is unknown")
                    return t, f"before {src(node.right)} held, at {self.at(j)}: {reason}"
            return self.t[-1], f"{src(node.right)} never holds"
        if isinstance(node, Before):
            bad = (self.value(node.a) == 1) & (self.once(self.value(node.b)) == 0)
            j = i + int(np.flatnonzero(bad[i:])[0])
            return self.t[j], (f"{src(node.a)} holds at {self.at(j)} but "
                               f"{src(node.b)} has not held yet")
        if isinstance(node, After):
            on = self.once(self.value(node.a))
            bad = (on == 1) & (self.value(node.p) == 0)
            j = i + int(np.flatnonzero(bad[i:])[0])
            first = int(np.flatnonzero(on == 1)[0])
            t, reason = self.why(node.p, j)
            return t, f"after {src(node.a)} (from {self.at(first)}), at {self.at(j)}: {reason}"
        if isinstance(node, Within):
            rise = self.rise(self.value(node.a))
            ev = self.eventually(self.value(node.b), 0.0, node.d_s)
            j = i + int(np.flatnonzero((rise[i:] == 1) & (ev[i:] == 0))[0])
            due = self.t[j] + node.d_s
            short = " (the bag ends first)" if due > self.t[-1] + 1e-9 else ""
            return self.t[j], (f"{src(node.a)} becomes true at {self.at(j)} and "
                               f"{src(node.b)} is not true by t = "
                               f"{min(due, float(self.t[-1])):.3f} s (within "
                               f"{node.d_s:g} s){short}")
        raise TypeError(f"not a property node: {node!r}")

    def closest(self, node: Node, lo: int, hi: int) -> str:
        """For an ``eventually a < c`` that failed: how near a came, and when."""
        if not (isinstance(node, Compare) and isinstance(node.left, Signal)
                and self.kind(node.left) == "number" and node.op in ("<", "<=", ">", ">=")):
            return ""
        v = self.raw(node.left)[lo:hi].astype(np.float64)
        if np.isnan(v).all():
            return ""
        j = int(np.nanargmin(v) if node.op in ("<", "<=") else np.nanargmax(v))
        return (f" (closest: {self.prop.source(node.left)} = {_fmt(v[j])} at "
                f"{self.at(lo + j)})")

    def is_vacuous(self, node: Node) -> bool:
        if isinstance(node, Before | After | Within):
            return not bool((self.value(node.a) == 1).any())
        if isinstance(node, Implies):
            return not bool((self.value(node.left) == 1).any())
        if isinstance(node, Always):
            return self.is_vacuous(node.item)
        return False


def check(prop: Property, series: Callable[[SignalCall], Series], start_s: float,
          end_s: float) -> Verdict:
    """Judge ``prop`` on the signals ``series(call)`` gives, over [start_s, end_s] [s].

    Raises:
        PropertyTypeError: a comparison of mismatched kinds, a number as a condition.
        SignalError: a signal without a known sample in the window, or a property whose
            value is unknown (nothing to judge it on).
    """
    got = {call: series(call) for call in prop.calls}
    for call, s in got.items():
        if s.kind != "event" and s.known() == 0:
            raise SignalError(f"the signal {call} has no sample with a known value in this "
                              f"bag ({', '.join(s.topics) or 'no topic'}): the property "
                              f"{prop.text!r} cannot be judged (record what it needs, or "
                              "fix the name)")
    stamps = [s.times_s for s in got.values()] + [np.array([start_s])]
    timeline = np.unique(np.concatenate(stamps))
    timeline = timeline[(timeline >= start_s - 1e-9) & (timeline <= end_s + 1e-9)]
    samples = {call: s.sample(timeline) for call, s in got.items()}
    checker = _Checker(prop, timeline, samples, {c: s.kind for c, s in got.items()})
    checker.check_types(prop.root)
    value = checker.value(prop.root)[0]
    shown = {str(c): v for c, v in samples.items()}
    units = {str(c): s.unit for c, s in got.items()}
    if math.isnan(value):
        raise SignalError(f"the property {prop.text!r} is unknown on this bag: its signals "
                          f"have no known value together ({', '.join(shown)}); record what it "
                          "needs or narrow it")
    if value == 1:
        return Verdict(True, None, "", checker.is_vacuous(prop.root), timeline, shown, units)
    instant, reason = checker.why(prop.root, 0)
    return Verdict(False, float(instant), reason, False, timeline, shown, units)
