"""The OPC's hypothesis fuzzers, shared by the test suite (small budget) and
``pps-bt fuzz knowledge`` (large budget, :mod:`pps_bt.experiments.knowledge_fuzz`).

* :class:`StoreMachine`: a file store and a plain-memory twin receive the same random
  writes (adds, sets, deletes, locks, expiries, transactions, some rolled back by an
  exception) with hostile values (``str`` subclasses, lone surrogates, huge and tiny
  floats, deep or large properties, overflowing quaternions, bad writer names). Both
  accept or both refuse with the same :class:`KnowledgeError`; a refusal changes nothing;
  after every accepted write the file is closed and opened again (writable and read-only),
  and the reopened store must equal the live one: snapshot, history, query answers. Asks
  are checked against the reference evaluator; snapshots go through JSON and back.
* :func:`query_texts`: queries from the grammar, mutated ones, random text and bytes,
  deep, long and out-of-range ones; :func:`check_query` says that only a result (equal to
  the reference evaluator's) or a :class:`QuerySyntaxError` comes out.
* :func:`file_edits` / :func:`check_file`: a valid database (or one with a hot WAL) with
  random bytes changed: it opens, or it is refused with a :class:`KnowledgeError` and left
  byte for byte; a read-only open never changes it.

:data:`COUNTS` counts what ran (cases tried).
"""

from __future__ import annotations

import enum
import functools
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from pps_bt.knowledge import (
    AREAS,
    KINDS,
    OPC,
    Agent,
    Entity,
    KnowledgeError,
    Object,
    QuerySyntaxError,
    Relation,
    evaluate,
    parse,
)

__all__ = [
    "COUNTS",
    "StoreMachine",
    "Write",
    "writes",
    "query_texts",
    "check_query",
    "query_store",
    "file_edits",
    "check_file",
]

COUNTS: dict[str, int] = {
    "store_programs": 0,
    "store_steps": 0,
    "store_reopens": 0,
    "queries": 0,
    "files": 0,
}
"""Cases tried since the process started (the fuzz command reports them)."""

NAMES = ("duck", "cup", "partner", "table1", "knife")
RELATION_NAMES = ("duck on cup", "partner holds duck", "cup on table1")
SURROGATES = ("\udcff", "\ud800")


class Label(str, enum.Enum):
    """A ``str`` enum, as a detector's class list may be."""

    DUCK = "duck"
    CUP = "cup"


class _Abort(Exception):
    """Raised inside a transaction to roll it back."""


# -- values -------------------------------------------------------------------------------


def mostly(
    good: st.SearchStrategy[Any], bad: st.SearchStrategy[Any], hostile: bool
) -> st.SearchStrategy[Any]:
    """``good`` values only, or (``hostile``) good and bad ones.

    The store machine draws most writes from the good values (the reopen after an accepted
    write is what it tests) and some from the hostile ones (a refusal must change nothing).
    """
    return st.one_of(good, bad) if hostile else good


def _same(value: Any) -> Any:
    return value


def _pick(values: tuple[Any, ...]) -> st.SearchStrategy[Any]:
    """``sampled_from(values)`` for large values, without a repr of them all."""
    return st.integers(0, len(values) - 1).map(values.__getitem__)


def _long_text(least: int, most: int) -> st.SearchStrategy[str]:
    return st.integers(least, most).map(lambda n: "x" * n)


def texts(hostile: bool = True) -> st.SearchStrategy[Any]:
    """Strings as callers hand them over: plain, unicode, NumPy, enum; surrogates, too long."""
    good = st.one_of(
        st.sampled_from(NAMES + ("ünïcødé", "鸭子", "🦆 duck", "a'b\\c")),
        st.sampled_from(NAMES).map(np.str_),
        st.sampled_from(list(Label)),
        _long_text(4000, 4096),
    )
    bad = st.one_of(
        st.lists(st.one_of(st.characters(), st.sampled_from(SURROGATES)), max_size=6).map(
            "".join
        ),
        st.sampled_from(["", " duck", "a\nb", "duck\udcff"]),
        _long_text(4097, 5000),
        st.sampled_from([3, b"duck", None]),
    )
    return mostly(good, bad, hostile)


_EXTREMES = [1e308, -1e308, 1e200, 5e-324, -5e-324, -0.0, 2.0**53, 1e-300]


def unit_floats(low: float = -1.0, hostile: bool = True) -> st.SearchStrategy[Any]:
    """Numbers meant for [low, 1] (valence, confidence), and some that are not."""
    good = st.one_of(
        st.floats(low, 1.0),
        st.floats(low, 1.0, width=32).map(np.float32),
        st.sampled_from([low, 1, 0, -0.0, 5e-324]),
    )
    bad = st.sampled_from([math.nan, math.inf, 1.5, 10**400, True, "0.5", None])
    return mostly(good, bad, hostile)


def coordinates(hostile: bool = True) -> st.SearchStrategy[Any]:
    """Coordinates [m]: any finite double (extremes too); some NaN, infinite, huge ints."""
    good = st.one_of(
        st.floats(-2.0, 2.0), st.sampled_from(_EXTREMES), st.integers(-3, 3).map(np.int64)
    )
    bad = st.sampled_from([math.nan, -math.inf, 10**400, "1", True])
    return mostly(good, bad, hostile)


def vectors(size: int, hostile: bool = True) -> st.SearchStrategy[Any]:
    """Vectors of ``size`` numbers, as tuples, lists or arrays; some of the wrong shape."""
    exact = st.lists(coordinates(hostile), min_size=size, max_size=size)
    good = st.one_of(
        exact.map(tuple),
        exact,
        st.lists(st.floats(0.0, 2.0), min_size=size, max_size=size).map(np.array),
    )
    bad = st.one_of(
        st.lists(st.floats(-1, 1), max_size=size - 1),
        st.lists(st.floats(-1, 1), min_size=size + 1, max_size=size + 2),
        st.sampled_from(["abc", 3.0, {"x": 1}]),
    )
    return mostly(good, bad, hostile)


def quaternions(hostile: bool = True) -> st.SearchStrategy[Any]:
    """Orientations, with the degenerate and overflowing ones."""
    good = st.one_of(
        st.tuples(st.floats(0.1, 1.0), *[st.floats(-1.0, 1.0)] * 3),
        st.sampled_from(
            [
                (1e200, 0.0, 0.0, 0.0),
                (1e308, 1e308, 1e308, 1e308),
                (-1e308, 1e308, 0.0, 0.0),
                (1e-5, 0.0, 0.0, 0.0),
                (1.0, 1.0, 1.0, 1.0),
                (0.5, 0.5, 0.5, 0.5),
                (1.0, 5e-324, 0.0, 0.0),
            ]
        ),
    )
    bad = st.sampled_from(
        [(0.0, 0.0, 0.0, 0.0), (1e-300, 0.0, 0.0, 0.0), (5e-324, 0.0, 0.0, 0.0), (math.nan,) * 4]
    )
    return mostly(good, bad, hostile)


def _nested(depth: int) -> Any:
    value: Any = 1
    for _ in range(depth):
        value = [value]
    return value


def keys(hostile: bool = True) -> st.SearchStrategy[Any]:
    """Mapping keys and property names: identifiers (some NumPy strings); some that are not."""
    good = st.one_of(
        st.sampled_from(["tags", "emotions", "size", "note", "deep", "happy", "x"]),
        st.sampled_from(["tags", "note"]).map(np.str_),
    )
    bad = st.one_of(
        st.sampled_from(["1a", "and", "a b", "id", "kind", "é"]), _long_text(4097, 4100)
    )
    return mostly(good, bad, hostile)


def property_values(hostile: bool = True) -> st.SearchStrategy[Any]:
    """Free property values: JSON-like trees, nested to the limit; beyond it, unstorable."""
    scalars = st.one_of(
        st.none(),
        st.booleans(),
        st.floats(allow_nan=False, allow_infinity=False),
        st.sampled_from(_EXTREMES),
        st.integers(-(2**53), 2**53),
        st.integers(-5, 5).map(np.int64),
        st.floats(-1, 1, width=32).map(np.float32),
        texts(hostile),
    )
    trees = st.recursive(
        scalars,
        lambda children: st.one_of(
            st.lists(children, max_size=4),
            st.lists(children, max_size=3).map(tuple),
            st.dictionaries(keys(hostile), children, max_size=3),
            st.lists(st.floats(-1, 1), max_size=4).map(np.array),
        ),
        max_leaves=10,
    )
    good = st.one_of(
        trees,
        st.integers(0, 16).map(_nested),
        _pick((list(range(64)), [[0.5] * 63] * 16, np.array(["duck", "cup"]))),
    )
    bad = st.one_of(
        st.integers(17, 40).map(_nested),
        _pick(
            (
                {1},
                b"bytes",
                list(range(65)),
                np.arange(70.0),
                np.longdouble(1.0),
                [[0.5] * 64] * 17,
                complex(1, 2),
                math.nan,
                2**53 + 1,
                [1, [2, [math.inf]]],
                {"ok": {"bad key": 1}},
            )
        ),
    )
    return mostly(good, bad, hostile)


def sources(hostile: bool = True) -> st.SearchStrategy[Any]:
    """Writer names (and lock owners), some unusable."""
    good = st.one_of(
        st.sampled_from(["perception", "tree", "unknown", "écrivain"]),
        st.just("perception").map(np.str_),
    )
    bad = st.one_of(st.sampled_from(["p\udcff", "", 3, None]), _long_text(4097, 4100))
    return mostly(good, bad, hostile)


def refs(hostile: bool = True) -> st.SearchStrategy[Any]:
    """References to entities: names, ids, relation names; some that name nothing."""
    good = st.one_of(
        st.sampled_from(NAMES + RELATION_NAMES),
        st.integers(1, 10),
        st.sampled_from(NAMES).map(np.str_),
    )
    return mostly(good, st.sampled_from([0, True, 2.0, "ghost", None]), hostile)


OBJECT_FIELDS = (
    "position", "orientation", "dimensions", "label", "colour", "label_confidence", "valence",
    "contactable", "present", "area", "lifetime_s",
)  # fmt: skip


def object_field(name: str, hostile: bool = True) -> st.SearchStrategy[Any]:
    """Values of one typed field of an Object."""
    if name in ("position", "dimensions"):
        good = st.one_of(st.none(), st.tuples(*[st.floats(0.0, 1.0)] * 3))
        if name == "position":
            good = st.one_of(good, vectors(3, False))
        return mostly(good, st.one_of(vectors(3, True), st.just((-0.1, 0.1, 0.1))), hostile)
    if name == "orientation":
        return quaternions(hostile)
    if name in ("label", "colour"):
        return st.one_of(st.none(), texts(hostile))
    if name in ("label_confidence", "valence"):
        return unit_floats(0.0 if name == "label_confidence" else -1.0, hostile)
    if name in ("contactable", "present"):
        return mostly(st.sampled_from([True, False, np.bool_(True)]), st.just(1), hostile)
    if name == "area":
        good = st.one_of(st.none(), st.sampled_from(AREAS), st.sampled_from(AREAS).map(np.str_))
        return mostly(good, st.just("kitchen"), hostile)
    good = st.one_of(st.none(), st.floats(0.5, 5.0))  # lifetime_s
    return mostly(good, st.sampled_from([0.0, -1.0, math.inf]), hostile)


def object_fields(hostile: bool = True) -> st.SearchStrategy[dict[str, Any]]:
    """Keyword arguments of an Object (a few typed fields and free properties)."""
    return st.fixed_dictionaries(
        {},
        optional={
            **{name: object_field(name, hostile) for name in OBJECT_FIELDS},
            "properties": st.dictionaries(keys(hostile), property_values(hostile), max_size=3),
        },
    )


def changes(hostile: bool = True) -> st.SearchStrategy[dict[str, Any]]:
    """The keyword arguments of a ``set``: typed fields, free properties, renames."""
    typed = st.one_of(
        *(st.tuples(st.just(name), object_field(name, hostile)) for name in OBJECT_FIELDS)
    )
    free = st.tuples(
        st.sampled_from(["tags", "note", "deep", "emotions", "size"]),
        st.one_of(st.none(), property_values(hostile)),
    )
    odd = st.tuples(
        st.sampled_from(["name", "body_parts", "id", "kind", "stamp", "subject", "1a"]),
        st.one_of(st.sampled_from(NAMES), texts(), st.just({"head": ((0.1, 0.2, 0.3), 0.9)})),
    )
    return st.lists(mostly(st.one_of(typed, free), odd, hostile), max_size=3).map(dict)


# -- writes -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Write:
    """One write verb with its arguments, applied alike to any store (printed on failure).

    Attributes:
        verb: ``add``, ``set``, ``delete``, ``lock``, ``unlock`` or ``expire``.
        kind: the entity kind built for ``add``.
        ref: the entity written (id or name).
        fields: keyword arguments of the entity (``add``) or of ``set``.
        source: the writer (or the lock owner).
    """

    verb: str
    kind: str = "object"
    ref: Any = None
    fields: Mapping[str, Any] = field(default_factory=dict)
    source: Any = "fuzz"

    def __call__(self, opc: OPC) -> None:
        if self.verb == "add":
            opc.add(KINDS[self.kind](**self.fields), source=self.source)
        elif self.verb == "set":
            opc.set(self.ref, source=self.source, **self.fields)
        elif self.verb == "delete":
            opc.delete(self.ref, source=self.source)
        elif self.verb == "lock":
            opc.lock(self.ref, self.source)
        elif self.verb == "unlock":
            opc.unlock(self.ref, self.source)
        else:
            opc.expire()


def writes(hostile: bool = True) -> st.SearchStrategy[Write]:
    """Random writes of every verb."""
    return st.deferred(lambda: _writes(hostile))  # deferred: a short repr in reports


def _writes(hostile: bool) -> st.SearchStrategy[Write]:
    name = st.one_of(st.sampled_from(NAMES), texts(hostile))
    add_object = st.builds(
        lambda n, f, s: Write("add", "object", fields={"name": n, **f}, source=s),
        name,
        object_fields(hostile),
        sources(hostile),
    )
    add_agent = st.builds(
        lambda n, parts, props, s: Write(
            "add", "agent", fields={"name": n, "body_parts": parts, "properties": props}, source=s
        ),
        name,
        st.dictionaries(
            st.one_of(st.sampled_from(["head", "right_hand", "1x"]), st.just("head").map(np.str_)),
            st.tuples(vectors(3, hostile), unit_floats(0.0, hostile)),
            max_size=3,
        ),
        st.dictionaries(keys(hostile), property_values(hostile), max_size=2),
        sources(hostile),
    )
    add_relation = st.builds(
        lambda subject, verb, obj, place, s: Write(
            "add",
            "relation",
            fields={"subject": subject, "verb": verb, "object": obj, "place": place},
            source=s,
        ),
        st.sampled_from(NAMES + RELATION_NAMES),
        st.sampled_from(["on", "holds", "near"]),
        st.sampled_from(NAMES),
        st.one_of(st.none(), st.sampled_from(NAMES)),
        sources(hostile),
    )
    add_action = st.builds(
        lambda n: Write("add", "action", fields={"name": n}), st.sampled_from(["give", "take"])
    )
    sets = st.builds(
        lambda r, c, s: Write("set", ref=r, fields=c, source=s),
        refs(hostile),
        changes(hostile),
        sources(hostile),
    )
    return st.one_of(
        add_object,
        add_agent,
        add_relation,
        add_action,
        *(sets.map(_same) for _ in range(3)),  # the verb perception uses most
        st.builds(lambda r, s: Write("delete", ref=r, source=s), refs(hostile), sources(hostile)),
        st.builds(lambda r, s: Write("lock", ref=r, source=s), refs(hostile), sources(hostile)),
        st.builds(lambda r, s: Write("unlock", ref=r, source=s), refs(hostile), sources(hostile)),
        st.just(Write("expire")),
    )


# -- queries ------------------------------------------------------------------------------

_PATHS = (
    "kind", "name", "valence", "label", "colour", "position[2]", "position[0]",
    "orientation[0]", "dimensions[1]", "body_parts.head.confidence",
    "body_parts.head.position[2]", "stamp.time_s", "stamp.source", "tags[0]", "tags[1]",
    "emotions.happy", "id", "area", "present", "label_confidence", "note", "deep[0][0]",
    "subject", "verb", "lifetime_s", "x", "size.w",
)  # fmt: skip
_WORDS = NAMES + ("object", "agent", "relation", "action", "human", "shared", "toy", "鸭子")


def _quote(text: str) -> str:
    quote = "'" if "'" not in text or '"' in text else '"'
    return quote + text.replace("\\", "\\\\").replace(quote, "\\" + quote) + quote


def query_texts() -> st.SearchStrategy[str]:
    """Query strings: from the grammar, mutated, random text and bytes, deep and huge."""
    return st.deferred(_query_texts)  # deferred: a short repr in reports


def _query_texts() -> st.SearchStrategy[str]:
    number = st.one_of(
        st.floats(allow_nan=False, allow_infinity=False).map(repr),
        st.integers(-(10**6), 10**6).map(str),
        st.sampled_from(
            ["1e308", "-1e308", "1e999", "5e-324", "-0.0", ".5", "-.5", "1.", "1e5x", "0x10",
             "1_000", "٣", "9" * 400, "1e-400", "-", "."]
        ),
    )  # fmt: skip
    literal = st.one_of(
        number,
        st.sampled_from(_WORDS + ("true", "false", "self", "and")),
        st.one_of(st.sampled_from(_WORDS), st.text(max_size=6)).map(_quote),
    )
    op = st.sampled_from(["<", "<=", ">", ">=", "==", "!=", "=", "=>", "<>"])
    path = st.one_of(
        st.sampled_from(_PATHS),
        st.sampled_from(["position[63]", "position[64]", "tags[" + "9" * 30 + "]", "a..b"]),
    )
    comparison = st.tuples(path, op, literal).map(" ".join)
    term = st.sampled_from(NAMES + ("?", "self", "'duck on cup'", "on", "holds", "''"))
    relation = st.tuples(term, term, term).map(lambda t: f"relation({t[0]}, {t[1]}, {t[2]})")
    atom = st.one_of(comparison, path.map("has {}".format), relation)
    grammar = st.recursive(
        atom,
        lambda inner: st.one_of(
            st.tuples(inner, st.sampled_from([" and ", " && ", " or ", " || "]), inner).map(
                "".join
            ),
            inner.map("not {}".format),
            inner.map("!{}".format),
            inner.map("({})".format),
        ),
        max_leaves=8,
    )
    mutated = st.tuples(
        grammar, st.integers(0, 200), st.integers(0, 5), st.text(max_size=3)
    ).map(lambda t: t[0][: t[1]] + t[3] + t[0][t[1] + t[2] :])
    raw_text = st.lists(
        st.one_of(st.characters(), st.sampled_from(SURROGATES + ("(", ")", "'", '"', "\\"))),
        max_size=40,
    ).map("".join)
    raw_bytes = st.binary(max_size=40).map(lambda b: b.decode("utf-8", "surrogateescape"))
    deep = st.one_of(
        st.integers(0, 130).map(lambda n: "(" * n + "valence < 0" + ")" * n),
        st.integers(0, 130).map(lambda n: "not " * n + "has label"),
        st.integers(0, 130).map(lambda n: "!(" * n + "kind == object" + ")" * n),
        st.integers(0, 2000).map(lambda n: "valence < 0" + " or label == duck" * n),
    )
    huge = _pick(
        (
            "position[" + "9" * 5000 + "] > 0",
            "valence < " + "9" * 400,
            "valence < 1e999",
            "x" * 20000,
            "label == '" + "x" * 16380 + "'",
            "(" * 10000,
            "\\",
        )
    )
    return st.one_of(grammar, mutated, raw_text, raw_bytes, deep, huge)


@functools.lru_cache(maxsize=1)
def query_store() -> OPC:
    """A store in memory with every kind of value a query may meet (built once)."""
    opc = OPC(clock=lambda: 2.0)
    duck: dict[str, Any] = {"tags": ["toy", "yellow"], "size": {"w": 0.1}}  # as given
    partner: dict[str, Any] = {"emotions": {"happy": 0.7}, "x": 2**53}
    parts: dict[str, Any] = {"head": ((-0.9, 0.0, 0.6), 0.95)}
    opc.add(
        Object(name="duck", position=(-0.3, 0.1, 0.05), valence=0.5, label=np.str_("duck"),
               area="shared", properties=duck)
    )  # fmt: skip
    opc.add(Object(name="cup", valence=-0.0, label=Label.CUP, orientation=(1e200, 0, 0, 0)))
    opc.add(Object(name="knife", valence=-1.0, label="鸭子", properties={"note": 1e308}))
    opc.add(Object(name="table1", present=False, properties={"deep": _nested(16)}))
    opc.add(Agent(name="partner", body_parts=parts, properties=partner))
    opc.add(Relation(subject="duck", verb="on", object="cup"))
    opc.add(Relation(subject="partner", verb="holds", object="duck"))
    opc.add(Relation(subject="duck on cup", verb="near", object="knife"))
    return opc


def _reference(opc: OPC, text: str) -> list[int]:
    node = parse(text)
    everything = opc.all()
    triples = [(r.subject, r.verb, r.object) for r in everything if isinstance(r, Relation)]
    return [e.id or 0 for e in everything if evaluate(node, e.query_view(), triples)]


def check_query(opc: OPC, text: str) -> None:
    """Only a result (the reference evaluator's) or a QuerySyntaxError comes out of ``text``."""
    COUNTS["queries"] += 1
    try:
        parse(text)
    except QuerySyntaxError as exc:
        assert exc.query == text and 0 <= exc.position <= len(text), exc
        assert str(exc).startswith(f"bad query at position {exc.position}")
        try:
            opc.ask(text)
        except QuerySyntaxError as again:
            assert again.position == exc.position
        else:
            raise AssertionError(f"ask({text!r}) answered a query that parse() refused") from None
        return
    assert [e.id for e in opc.ask(text)] == _reference(opc, text), text


# -- files --------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _templates() -> dict[str, dict[str, bytes]]:
    """Two valid databases as bytes: closed cleanly, and with a hot WAL (a killed writer)."""
    out: dict[str, dict[str, bytes]] = {}
    with tempfile.TemporaryDirectory(prefix="pps-bt-fuzz-") as folder:
        clean = Path(folder) / "clean.db"
        opc = OPC(clean, history=True, clock=lambda: 1.0)
        tags: dict[str, Any] = {"tags": ["toy"], "n": 3}
        opc.add(Object(name="duck", valence=0.5, properties=tags))
        opc.add(Object(name="cup", position=(0.1, 0.2, 0.3)))
        opc.add(Relation(subject="duck", verb="on", object="cup"))
        opc.lock("cup", "tree")
        opc.set("duck", valence=-0.5)
        opc.close()
        out["clean"] = {"opc.db": clean.read_bytes()}
        hot = Path(folder) / "hot.db"
        shutil.copyfile(clean, hot)
        script = (
            "import os, sys\n"
            "from pps_bt.knowledge import OPC, Object\n"
            "opc = OPC(sys.argv[1], history=True, clock=lambda: 2.0)\n"
            "opc.add(Object(name='knife', valence=-1.0))\n"
            "opc.set('duck', valence=0.25)\n"
            "os._exit(0)\n"
        )
        subprocess.run([sys.executable, "-c", script, str(hot)], check=True, timeout=120)
        out["hot"] = {"opc.db": hot.read_bytes(), "opc.db-wal": Path(f"{hot}-wal").read_bytes()}
    return out


@st.composite
def file_edits(draw: st.DrawFn) -> tuple[str, dict[str, bytes]]:
    """A template database with a few random byte edits, truncations or appended bytes."""
    name = draw(st.sampled_from(["clean", "hot"]))
    files = dict(_templates()[name])
    target = draw(st.sampled_from(sorted(files)))
    data = bytearray(files[target])
    for _ in range(draw(st.integers(1, 4))):
        offset = draw(st.integers(0, len(data) - 1))
        chunk = draw(st.binary(min_size=1, max_size=8))
        data[offset : offset + len(chunk)] = chunk
    cut = draw(st.one_of(st.none(), st.integers(0, len(data))))
    if cut is not None:
        data = data[:cut]
    files[target] = bytes(data) + draw(st.binary(max_size=4))
    return name, files


def check_file(files: Mapping[str, bytes]) -> None:
    """Opening the files read-only never changes them; a refusal never changes them."""
    COUNTS["files"] += 1
    folder = tempfile.mkdtemp(prefix="pps-bt-fuzz-")
    try:
        for name, data in files.items():
            Path(folder, name).write_bytes(data)
        path = os.path.join(folder, "opc.db")
        before = _listing(folder)
        try:
            with OPC(path, read_only=True) as reader:
                reader.snapshot()
                if reader.keeps_history:
                    reader.history()
        except KnowledgeError:
            pass
        assert _listing(folder) == before, "a read-only open changed the files"
        try:
            with OPC(path, clock=lambda: 3.0) as writer:
                writer.add(Object(name="fuzz_probe"))
        except KnowledgeError:
            assert _listing(folder) == before, "a refused file was changed"
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _listing(folder: str) -> dict[str, bytes]:
    return {name: Path(folder, name).read_bytes() for name in sorted(os.listdir(folder))}


# -- the store machine --------------------------------------------------------------------


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


_QUERIES = (
    "kind == object",
    "label == duck",
    "label == cup",
    "valence < 0",
    "has tags",
    "tags[0] == toy",
    "relation(?, on, ?)",
    "kind == object and relation(partner, holds, self)",
    "stamp.source == perception",
    "orientation[0] >= 0.5",
    "not has label",
)


_FIRST_WRITES = (
    Write("add", fields={"name": "duck", "label": np.str_("duck"), "valence": 0.5,
                         "orientation": (1e200, 0.0, 0.0, 0.0), "lifetime_s": 4.0,
                         "properties": {"tags": ["toy", "yellow"], "deep": _nested(16)}}),
    Write("add", fields={"name": "cup", "label": Label.CUP, "position": (0.1, -0.2, 1e-300)}),
    Write("add", "agent", fields={"name": "partner", "body_parts": {"head": ((0, 0, 0.6), 0.9)},
                                  "properties": {"emotions": {"happy": 0.7}}}),
    Write("add", fields={"name": "table1", "area": np.str_("shared")}, source=np.str_("tree")),
    Write("add", "relation", fields={"subject": "duck", "verb": "on", "object": "cup"}),
    Write("add", "relation", fields={"subject": "partner", "verb": "holds", "object": "duck"}),
    Write("add", "relation", fields={"subject": "duck on cup", "verb": "on", "object": "table1"}),
    Write("lock", ref="cup", source="tree"),
)  # fmt: skip


def _ids(entities: list[Entity]) -> list[int]:
    return [e.id or 0 for e in entities]


class StoreMachine(RuleBasedStateMachine):
    """A file store and its plain-memory twin under random writes (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        COUNTS["store_programs"] += 1
        self.folder = tempfile.mkdtemp(prefix="pps-bt-fuzz-")
        self.path = os.path.join(self.folder, "opc.db")
        self.clock = _Clock()
        self.store = OPC(self.path, history=True, clock=self.clock)
        self.twin = OPC(history=True, clock=self.clock)
        self.copies = 0

    def teardown(self) -> None:
        self.store.close()
        shutil.rmtree(self.folder, ignore_errors=True)

    def _apply(self, write: Callable[[OPC], None]) -> None:
        """Apply to both stores: same outcome; a refusal changes nothing; reopen if accepted."""
        COUNTS["store_steps"] += 1
        before = self.store.snapshot()
        outcomes: list[type[BaseException] | None] = []
        for opc in (self.store, self.twin):
            try:
                write(opc)
                outcomes.append(None)
            except (KnowledgeError, _Abort) as exc:
                outcomes.append(type(exc))
        assert outcomes[0] == outcomes[1], f"file store: {outcomes[0]}, memory: {outcomes[1]}"
        if outcomes[0] is not None:
            assert self.store.snapshot() == before, "a refused write changed the store"
            return
        self._reopen()

    def _reopen(self) -> None:
        COUNTS["store_reopens"] += 1
        live = self.store.snapshot()
        answers = {q: _ids(self.store.ask(q)) for q in _QUERIES}
        history = [r.to_json() for r in self.store.history()]
        self.store.close()
        with OPC(self.path, read_only=True) as reader:
            assert reader.snapshot()["entities"] == live["entities"]
            assert {q: _ids(reader.ask(q)) for q in _QUERIES} == answers
        self.store = OPC(self.path, history=True, clock=self.clock)
        assert self.store.snapshot() == live, "the reopened store differs from the live one"
        assert {q: _ids(self.store.ask(q)) for q in _QUERIES} == answers
        assert [r.to_json() for r in self.store.history()] == history

    @initialize()
    def fill(self) -> None:
        """Start from a few entities (one transaction), so that writes find what they name."""

        def run(opc: OPC) -> None:
            with opc.transaction():
                for write in _FIRST_WRITES:
                    write(opc)

        self._apply(run)
        assert len(self.store) == len(self.twin) == 7

    @rule(write=writes(hostile=False))
    def write(self, write: Write) -> None:
        self._apply(write)

    @rule(write=writes(hostile=False))
    def write_more(self, write: Write) -> None:  # valid writes twice as often as hostile ones
        self._apply(write)

    @rule(write=writes(hostile=True))
    def write_hostile(self, write: Write) -> None:
        self._apply(write)

    @rule(
        batch=st.lists(st.one_of(writes(hostile=False), writes()), min_size=1, max_size=4),
        abort=st.booleans(),
    )
    def transaction(self, batch: list[Write], abort: bool) -> None:
        def run(opc: OPC) -> None:
            with opc.transaction():
                for write in batch:
                    try:
                        write(opc)
                    except KnowledgeError:
                        pass  # a refused write changes nothing; the transaction goes on
                if abort:
                    raise _Abort

        self._apply(run)

    @rule(dt=st.sampled_from([0.1, 1.0, 3.0]))
    def tick(self, dt: float) -> None:
        self.clock.t += dt

    @rule(text=query_texts())
    def ask(self, text: str) -> None:
        check_query(self.store, text)
        check_query(self.twin, text)

    @precondition(lambda self: self.copies < 1)  # a new database file costs ~30 ms
    @rule()
    def snapshot_round_trip(self) -> None:
        snap = self.store.snapshot()
        plain = json.loads(json.dumps(snap, allow_nan=False))
        assert plain == snap
        self.copies += 1
        target = os.path.join(self.folder, f"copy{self.copies}.db")
        with OPC.from_snapshot(plain, path=target, clock=self.clock) as copy:
            assert copy.snapshot() == snap
        with OPC(target, clock=self.clock) as again:
            assert again.snapshot() == snap
            assert OPC.diff(snap, again.snapshot()) == {
                "added": [], "removed": [], "changed": [], "locks": {}
            }  # fmt: skip

    @invariant()
    def agree(self) -> None:
        assert self.store.snapshot() == self.twin.snapshot()
        backend = self.store._backend
        assert backend is not None and not backend._conn.in_transaction
