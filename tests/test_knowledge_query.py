"""The ask language: parser, error positions, and the indexed store against a reference filter."""

from __future__ import annotations

import keyword
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pps_bt.knowledge import OPC, Agent, Object, QuerySyntaxError, Relation, evaluate, parse
from pps_bt.knowledge.query import SELF, And, Compare, Has, Not, Or, RelationPattern


def test_precedence_and_spellings() -> None:
    node = parse("a == 1 or b == 2 and not c != x")
    assert node == Or(
        (
            Compare(("a",), "==", 1.0),
            And((Compare(("b",), "==", 2.0), Not(Compare(("c",), "!=", "x")))),
        )
    )
    assert parse("a == 1 || b == 2 && ! c != x") == node
    assert parse("(a == 1 or b == 2) and c < -1.5e-1") == And(
        (
            Or((Compare(("a",), "==", 1.0), Compare(("b",), "==", 2.0))),
            Compare(("c",), "<", -0.15),
        )
    )


@pytest.mark.parametrize("op", ["<", "<=", ">", ">=", "==", "!="])
def test_every_operator_parses(op: str) -> None:
    assert parse(f"valence {op} 0.5") == Compare(("valence",), op, 0.5)


def test_paths_literals_existence_and_relations() -> None:
    assert parse("body_parts.right_hand.position[2] > .25") == Compare(
        ("body_parts", "right_hand", "position", 2), ">", 0.25
    )
    assert parse("label == 'rubber duck'") == Compare(("label",), "==", "rubber duck")
    assert parse('label == "say \\"hi\\""') == Compare(("label",), "==", 'say "hi"')
    assert parse("present == true") == Compare(("present",), "==", True)
    assert parse("area == shared") == Compare(("area",), "==", "shared")
    assert parse("has label") == Has(("label",))
    assert parse("relation(partner, holds, self)") == RelationPattern("partner", "holds", SELF)
    assert parse("relation(?, 'on', table1)") == RelationPattern(None, "on", "table1")


@pytest.mark.parametrize(
    "query, position",
    [
        ("", 0),
        ("kind = object", 5),
        ("kind == object and", 18),
        ("(valence < 1", 12),
        ("valence <", 9),
        ("valence < 1 label", 12),
        ("label == 'duck", 9),
        ("position[x] > 1", 9),
        ("position. > 1", 10),
        ("valence & 1", 8),
        ("valence < 1 | a == 2", 12),
        ("== 3", 0),
        ("valence # 3", 8),
        ("relation(a, b)", 13),
        ("relation(a, b, c", 16),
        ("has", 3),
        ("valence < 1x", 11),
        ("kind == and", 8),
        ("not", 3),
        ("valence < 1)", 11),
    ],
)
def test_malformed_queries_report_the_position(query: str, position: int) -> None:
    with pytest.raises(QuerySyntaxError) as info:
        parse(query)
    assert info.value.position == position, str(info.value)
    assert info.value.query == query
    assert f"position {position}" in str(info.value)


def test_malformed_query_changes_nothing() -> None:
    opc = OPC(clock=lambda: 0.0)
    opc.add(Object(name="duck", valence=-0.5))
    before = opc.snapshot()
    with pytest.raises(QuerySyntaxError):
        opc.ask("valence <")
    assert opc.snapshot() == before


# -- property-based: the store's indexed ask against an independent reference filter ----

PATHS: list[tuple[Any, ...]] = [
    ("kind",),
    ("name",),
    ("valence",),
    ("label",),
    ("present",),
    ("area",),
    ("position", 0),
    ("position", 2),
    ("score",),
    ("tags", 0),
    ("tags", 1),
    ("emotions", "happy"),
    ("body_parts", "head", "confidence"),
    ("body_parts", "head", "position", 2),
    ("stamp", "time_s"),
    ("stamp", "source"),
    ("missing",),
    ("position",),
    ("subject",),
]
NUMBERS = [-1.0, -0.5, 0.0, 0.25, 0.5, 1.0, 2.0, 3.0]
WORDS = [
    "duck",
    "bottle",
    "object",
    "agent",
    "relation",
    "shared",
    "human",
    "a",
    "b",
    "zz",
    "perception",
]
NAMES = ["o0", "o1", "o2", "o3", "partner", "robot"]


def _ref_get(view: dict[str, Any], path: tuple[Any, ...]) -> tuple[bool, Any]:
    value: Any = view
    for part in path:
        if isinstance(part, int):
            if not (isinstance(value, list) and part < len(value)):
                return False, None
        elif not (isinstance(value, dict) and part in value):
            return False, None
        value = value[part]
    return value is not None, value


def _kind_of(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "string"
    return "other"


def _ref_eval(node: Any, view: dict[str, Any], triples: list[tuple[str, str, str]]) -> bool:
    """A reference semantics written independently of the library's evaluator."""
    tag = node[0]
    if tag == "and":
        return all(_ref_eval(n, view, triples) for n in node[1])
    if tag == "or":
        return any(_ref_eval(n, view, triples) for n in node[1])
    if tag == "not":
        return not _ref_eval(node[1], view, triples)
    if tag == "has":
        return _ref_get(view, node[1])[0]
    if tag == "rel":
        terms = node[1]
        if "self" in terms:
            me = view["name"]
            return any(
                all(
                    t == "?" or (t == "self" and v == me) or t == v
                    for t, v in zip(terms, tr, strict=True)
                )
                for tr in triples
            )
        if view["kind"] != "relation":
            return False
        own = (view["subject"], view["verb"], view["object"])
        return all(t == "?" or t == v for t, v in zip(terms, own, strict=True))
    _, path, op, literal = node
    exists, value = _ref_get(view, path)
    if not exists:
        return False
    same = _kind_of(value) == _kind_of(literal)
    equal = same and value == literal
    if op == "==":
        return equal
    if op == "!=":
        return not equal
    if not same or _kind_of(literal) not in ("number", "string"):
        return False
    return {
        "<": value < literal,
        "<=": value <= literal,
        ">": value > literal,
        ">=": value >= literal,
    }[op]


def _render_path(path: tuple[Any, ...]) -> str:
    out = str(path[0])
    for part in path[1:]:
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
    return out


def _render_literal(value: Any, bare: bool) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if bare and value not in ("and", "or", "not", "has", "relation", "true", "false", "self"):
        return value
    return "'" + value + "'"


@st.composite
def queries(draw: Any, depth: int = 0) -> tuple[Any, str]:
    choice = draw(st.integers(0, 9 if depth < 3 else 5))
    if choice <= 3:
        path = draw(st.sampled_from(PATHS))
        op = draw(st.sampled_from(["<", "<=", ">", ">=", "==", "!="]))
        literal = draw(st.one_of(st.sampled_from(NUMBERS), st.sampled_from(WORDS), st.booleans()))
        text = f"{_render_path(path)} {op} {_render_literal(literal, draw(st.booleans()))}"
        return ("cmp", path, op, literal), text
    if choice == 4:
        path = draw(st.sampled_from(PATHS))
        return ("has", path), f"has {_render_path(path)}"
    if choice == 5:
        terms = tuple(draw(st.sampled_from([*NAMES, "holds", "on", "?", "self"])) for _ in range(3))
        return ("rel", terms), "relation(" + ", ".join(terms) + ")"
    if choice == 6:
        inner, text = draw(queries(depth + 1))
        return ("not", inner), draw(st.sampled_from(["not ", "!"])) + f"({text})"
    items = draw(st.lists(queries(depth + 1), min_size=2, max_size=3))
    tag = "and" if choice in (7, 8) else "or"
    joiner = draw(st.sampled_from([" and ", " && "] if tag == "and" else [" or ", " || "]))
    return (tag, tuple(i[0] for i in items)), "(" + joiner.join(f"({t})" for _, t in items) + ")"


entity_specs = st.lists(
    st.fixed_dictionaries(
        {
            "kind": st.sampled_from(["object", "object", "agent"]),
            "valence": st.sampled_from(NUMBERS[:6]),
            "label": st.sampled_from([None, "duck", "bottle", "a"]),
            "present": st.booleans(),
            "area": st.sampled_from([None, "shared", "human"]),
            "position": st.one_of(
                st.none(), st.tuples(*[st.sampled_from([-1.0, 0.0, 0.5, 1.0])] * 3)
            ),
            "score": st.one_of(
                st.none(),
                st.sampled_from(NUMBERS),
                st.integers(-2, 3),
                st.sampled_from(WORDS),
                st.booleans(),
            ),
            "tags": st.one_of(st.none(), st.lists(st.sampled_from(WORDS), max_size=2)),
            "happy": st.one_of(st.none(), st.sampled_from(NUMBERS)),
            "confidence": st.sampled_from([0.0, 0.5, 1.0]),
            "time": st.sampled_from([0.0, 0.5, 1.0, 2.0]),
        }
    ),
    min_size=0,
    max_size=4,
)
relation_specs = st.lists(
    st.tuples(st.sampled_from(NAMES), st.sampled_from(["holds", "on"]), st.sampled_from(NAMES)),
    max_size=4,
)


def _build(specs: list[dict[str, Any]], rels: list[tuple[str, str, str]]) -> OPC:
    clock = [0.0]
    opc = OPC(clock=lambda: clock[0])
    for i, spec in enumerate(specs):
        props: dict[str, Any] = {}
        if spec["score"] is not None:
            props["score"] = spec["score"]
        if spec["tags"] is not None:
            props["tags"] = spec["tags"]
        if spec["happy"] is not None:
            props["emotions"] = {"happy": spec["happy"]}
        clock[0] = spec["time"]
        name = NAMES[i]
        if spec["kind"] == "object":
            opc.add(
                Object(
                    name=name,
                    valence=spec["valence"],
                    label=spec["label"],
                    present=spec["present"],
                    area=spec["area"],
                    position=spec["position"],
                    properties=props,
                ),
                source="perception",
            )
        else:
            opc.add(
                Agent(
                    name=name,
                    present=spec["present"],
                    properties=props,
                    body_parts={"head": ((0.0, 0.5, spec["valence"]), spec["confidence"])},
                ),
                source="a",
            )
    for subject, verb, obj in rels:
        if subject in opc and obj in opc and f"{subject} {verb} {obj}" not in opc:
            opc.add(Relation(subject=subject, verb=verb, object=obj))
    return opc


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(entity_specs, relation_specs, queries(), st.data())
def test_ask_matches_the_reference_filter(specs: list, rels: list, query: tuple, data: Any) -> None:
    opc = _build(specs, rels)
    node, text = query
    # a few writes after the first ask so the index has to catch up
    opc.ask("kind == object")
    for entity in opc.all()[:2]:
        if entity.kind == "object":
            opc.set(
                entity.id,
                valence=data.draw(st.sampled_from(NUMBERS[:6])),
                score=data.draw(
                    st.one_of(st.none(), st.sampled_from(NUMBERS), st.sampled_from(WORDS))
                ),
            )
    if data.draw(st.booleans()) and len(opc) > 0:
        opc.delete(opc.all()[0].id)
    entities = opc.all()
    views = [e.query_view() for e in entities]
    triples = [(e.subject, e.verb, e.object) for e in entities if isinstance(e, Relation)]
    expected = [e.id for e, v in zip(entities, views, strict=True) if _ref_eval(node, v, triples)]
    assert [e.id for e in opc.ask(text)] == expected, text
    parsed = parse(text)
    assert [
        e.id for e, v in zip(entities, views, strict=True) if evaluate(parsed, v, triples)
    ] == expected


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet="ab<=>!&|()[].,?'\"0123456789 -_", max_size=20))
def test_garbage_either_parses_or_raises_a_positioned_error(text: str) -> None:
    try:
        parse(text)
    except QuerySyntaxError as exc:
        assert 0 <= exc.position <= len(text)


def test_string_order_and_mixed_types() -> None:
    opc = OPC(clock=lambda: 0.0)
    opc.add(Object(name="a1", label="apple", properties={"score": 3}))
    opc.add(Object(name="b1", label="banana", properties={"score": "3"}))
    opc.add(Object(name="c1", properties={"score": True}))
    assert [e.name for e in opc.ask("label < banana")] == ["a1"]
    assert [e.name for e in opc.ask("label >= 'b'")] == ["b1"]
    assert [e.name for e in opc.ask("score == 3")] == ["a1"]
    assert [e.name for e in opc.ask("score == '3'")] == ["b1"]
    assert [e.name for e in opc.ask("score == true")] == ["c1"]
    assert [e.name for e in opc.ask("score != 3")] == ["b1", "c1"]
    assert opc.ask("score < true") == []
    assert [e.name for e in opc.ask("not has label")] == ["c1"]
    assert not keyword.iskeyword("label")


@pytest.mark.parametrize(
    "query, position, words",
    [
        ("(" * 65 + "a == 1" + ")" * 65, 64, "MAX_QUERY_DEPTH = 64"),
        ("not " * 65 + "has a", 256, "MAX_QUERY_DEPTH"),
        ("!(" * 40 + "a == 1" + ")" * 40, 64, "MAX_QUERY_DEPTH"),
        ("a == 1" + " or a == 1" * 2000, 16384, "MAX_QUERY_LENGTH = 16384"),
        ("position[" + "9" * 5000 + "] > 0", 9, "out of range"),
        ("position[" + "9" * 30 + "] > 0", 9, "out of range"),
        ("position[64] > 0", 9, "MAX_SEQUENCE_LENGTH = 64"),
        ("valence < 1e999", 10, "out of range"),
        ("valence < -" + "9" * 400, 10, "out of range"),
        ("position[٣] > 0", 9, "integer index"),
    ],
)
def test_limits_are_syntax_errors_with_the_position(query: str, position: int, words: str) -> None:
    with pytest.raises(QuerySyntaxError, match=words) as info:
        OPC().ask(query)
    assert info.value.position == position
    assert len(str(info.value)) < 400  # a long query is shown around the error only


def test_queries_at_the_limits_parse() -> None:
    assert parse("(" * 64 + "a == 1" + ")" * 64) == Compare(("a",), "==", 1.0)
    assert parse("position[63] > 5e-324") == Compare(("position", 63), ">", 5e-324)
    assert parse("a == 1e308 or a == -1e308").items[1].value == -1e308  # type: ignore[union-attr]
    long_or = parse("a == 1" + " or a == 1" * 1600)
    assert isinstance(long_or, Or) and len(long_or.items) == 1601
