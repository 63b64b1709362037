"""Values at the door: what the OPC accepts is canonical and reads back the same after a
reopen; what it refuses raises a KnowledgeError naming the field and the limit, and
changes nothing (the next valid write goes through)."""

from __future__ import annotations

import enum
import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pps_bt.knowledge import (
    OPC,
    Agent,
    EntityLockedError,
    EntityValidationError,
    KnowledgeError,
    Object,
    PropertyTypeError,
    Relation,
    SnapshotFormatError,
    entity_from_json,
)
from pps_bt.knowledge.properties import (
    MAX_DEPTH,
    MAX_ITEMS,
    MAX_PROPERTIES,
    MAX_SEQUENCE_LENGTH,
    MAX_TEXT_LENGTH,
)
from pps_bt.knowledge.sqlite_backend import dumps_entity


class Label(str, enum.Enum):
    DUCK = "duck"


def _nested(depth: int) -> Any:
    value: Any = 1
    for _ in range(depth):
        value = [value]
    return value


def _reopened(path: Path) -> OPC:
    return OPC(path, read_only=True)


def test_an_overflowing_quaternion_is_normalised_and_the_file_opens_again(tmp_path: Path) -> None:
    path = tmp_path / "q.db"
    with OPC(path, clock=lambda: 0.0) as opc:
        opc.add(Object(name="a"))
        assert opc.set("a", orientation=(1e200, 0, 0, 0)).orientation == (1.0, 0.0, 0.0, 0.0)
        assert opc.set("a", orientation=(1e308, 1e308, 1e308, 1e308)).orientation == (0.5,) * 4
        opc.set("a", orientation=(-1e308, 1e308, 0, 0))
        live = opc.snapshot()
    with _reopened(path) as again:
        assert again.snapshot()["entities"] == live["entities"]
    for bad in [(0, 0, 0, 0), (1e-300, 0, 0, 0), (5e-324, 0, 0, 0), (math.nan, 1, 0, 0)]:
        with pytest.raises(EntityValidationError, match="orientation"):
            Object(name="a", orientation=bad)


@settings(max_examples=200, derandomize=True, database=None, deadline=None)
@given(st.tuples(*[st.floats(allow_nan=False, allow_infinity=False)] * 4))
def test_a_stored_orientation_reads_back_bit_for_bit(q: tuple[float, ...]) -> None:
    try:
        stored = Object(name="a", orientation=q)
    except EntityValidationError:
        return  # (almost) zero
    norm = math.sqrt(sum(c * c for c in stored.orientation))
    assert abs(norm - 1.0) < 1e-12
    again = entity_from_json(json.loads(dumps_entity(stored)))
    assert struct.pack("4d", *again.orientation) == struct.pack("4d", *stored.orientation)  # type: ignore[attr-defined]


def test_deep_and_large_properties_are_refused_naming_the_limit(tmp_path: Path) -> None:
    path = tmp_path / "d.db"
    opc = OPC(path, clock=lambda: 0.0)
    opc.add(Object(name="a", properties={"x": _nested(MAX_DEPTH)}))  # the limit itself is fine
    before = opc.snapshot()
    cases: list[tuple[dict[str, Any], str]] = [
        ({"x": _nested(300)}, "MAX_DEPTH = 16"),
        ({"x": list(range(MAX_SEQUENCE_LENGTH + 1))}, "MAX_SEQUENCE_LENGTH = 64"),
        ({"x": {f"k{i}": i for i in range(MAX_SEQUENCE_LENGTH + 1)}}, "MAX_SEQUENCE_LENGTH"),
        ({"x": [[0.5] * 64] * 17}, f"MAX_ITEMS = {MAX_ITEMS}"),
        ({"x": np.zeros(10_000)}, "MAX_ITEMS"),
        ({"x": "y" * (MAX_TEXT_LENGTH + 1)}, "MAX_TEXT_LENGTH = 4096"),
        ({f"p{i}": i for i in range(MAX_PROPERTIES + 1)}, "MAX_PROPERTIES = 128"),
        ({"x": np.longdouble(1.0)}, "longdouble"),
        ({"x": 2**53 + 1}, "2\\*\\*53"),
        ({"x": [1.0, math.inf]}, r"x\[1\] = inf is not finite"),
    ]
    for props, words in cases:
        with pytest.raises(PropertyTypeError, match=words):
            opc.set("a", **props)
    with pytest.raises(EntityValidationError, match="key name .* MAX_TEXT_LENGTH = 4096"):
        opc.set("a", x={"k" * (MAX_TEXT_LENGTH + 1): 1})
    assert opc.snapshot() == before
    opc.close()
    with _reopened(path) as again:
        assert again.snapshot()["entities"] == before["entities"]


def test_str_subclasses_are_stored_as_plain_str_and_answer_the_same_after_a_reopen(
    tmp_path: Path,
) -> None:
    path = tmp_path / "s.db"
    opc = OPC(path, clock=lambda: 0.0)
    opc.add(Object(name=np.str_("a"), label=np.str_("duck"), area=np.str_("shared")))
    opc.add(Object(name="b", label=Label.DUCK, properties={np.str_("tag"): np.str_("toy")}))
    opc.add(Agent(name="c", body_parts={np.str_("head"): ((0, 0, 1), 1.0)}), source=np.str_("p"))
    opc.add(Relation(subject=np.str_("a"), verb=Label.DUCK, object="b"))
    opc.set("c", source=np.str_("p"), label_=np.array(["duck", "cup"]))
    for entity in opc.all():
        for value in (entity.name, *entity.properties, entity.stamp.source):  # type: ignore[union-attr]
            assert type(value) is str
    assert type(opc.get("a").label) is str and type(opc.get("a").area) is str  # type: ignore[attr-defined]
    assert type(opc.get("c").properties["label_"][0]) is str
    queries = ["label == duck", "area == shared", "tag == toy", "stamp.source == p",
               "relation(a, duck, b)", "label_[1] == cup", "has body_parts.head"]  # fmt: skip
    live = {q: [e.name for e in opc.ask(q)] for q in queries}
    assert live["label == duck"] == ["a", "b"]
    assert all(live.values()), live
    opc.close()
    with _reopened(path) as again:
        assert {q: [e.name for e in again.ask(q)] for q in queries} == live


@pytest.mark.parametrize(
    "write",
    [
        lambda o: o.add(Object(name="b"), source="perception\udcff"),
        lambda o: o.set("a", source="x\udcff", valence=0.1),
        lambda o: o.delete("a", source="\ud800"),
        lambda o: o.lock("a", "tree\udcff"),
        lambda o: o.add(Object(name="b\udcff")),
        lambda o: o.set("a", label="du\udcffck"),
        lambda o: o.set("a", note="du\udcffck"),
        lambda o: o.set("a", tags={"k": ["ok", "\udcff"]}),
        lambda o: o.add(Relation(subject="a", verb="is\udcff", object="a")),
    ],
)
def test_a_string_utf8_cannot_encode_is_refused_and_the_next_write_succeeds(
    tmp_path: Path, write: Any
) -> None:
    path = tmp_path / "u.db"
    opc = OPC(path, history=True, clock=lambda: 0.0)
    opc.add(Object(name="a"))
    before = opc.snapshot()
    with pytest.raises(EntityValidationError, match="UTF-8 cannot encode"):
        write(opc)
    assert opc.snapshot() == before
    assert opc._backend is not None and not opc._backend._conn.in_transaction
    opc.set("a", source="perception", valence=0.5)  # the next valid write is kept
    opc.close()
    with _reopened(path) as again:
        assert again.get("a").valence == 0.5  # type: ignore[attr-defined]
        assert [r.op for r in again.history()] == ["added", "changed"]


@pytest.mark.parametrize(
    "write, words",
    [
        (lambda o: o.set("a", valence=10**400), "valence"),
        (lambda o: o.set("a", position=(10**400, 0, 0)), "position"),
        (lambda o: o.set("a", lifetime_s=10**400), "lifetime_s"),
        (lambda o: o.set("a", label_confidence=np.float64("nan")), "label_confidence"),
        (lambda o: o.expire(10**400), "expire"),
        (lambda o: o.at(10**400), "at"),
        (lambda o: o.add(Relation(subject="a", verb="on", object="a", time_s=10**400)), "time_s"),
        (lambda o: o.lock("a", ""), "lock owner"),
        (lambda o: o.set("a", source=b"tree"), "source"),
    ],
)
def test_numbers_and_names_out_of_range_raise_knowledge_errors(write: Any, words: str) -> None:
    opc = OPC(history=True, clock=lambda: 0.0)
    opc.add(Object(name="a"))
    before = opc.snapshot()
    with pytest.raises(KnowledgeError, match=words):
        write(opc)
    assert opc.snapshot() == before


def test_numpy_numbers_are_accepted_as_plain_floats() -> None:
    duck = Object(
        name="a",
        valence=np.float32(0.5),
        label_confidence=np.int64(1),
        lifetime_s=np.float32(2.0),
        position=np.array([1, 2, 3], dtype=np.int32),
    )
    assert type(duck.valence) is float and type(duck.label_confidence) is float
    assert type(duck.lifetime_s) is float and duck.position == (1.0, 2.0, 3.0)


def test_a_clock_beyond_the_float_range_is_refused() -> None:
    opc = OPC(clock=lambda: 10**400)
    with pytest.raises(EntityValidationError, match="clock"):
        opc.add(Object(name="a"))
    assert len(opc) == 0


def test_a_subclass_of_an_entity_kind_is_refused_at_the_door() -> None:
    class Duck(Object):
        pass

    opc = OPC()
    with pytest.raises(PropertyTypeError, match="subclass"):
        opc.add(Duck(name="duck"))
    assert len(opc) == 0


def test_a_refused_write_inside_a_transaction_changes_nothing_of_it() -> None:
    opc = OPC(clock=lambda: 0.0)
    with opc.transaction():
        opc.add(Object(name="a"))
        with pytest.raises(EntityValidationError):
            opc.set("a", valence=3.0)
        with pytest.raises(EntityValidationError):
            opc.add(Object(name="b"), source="\udcff")
        opc.add(Object(name="c"))
    assert [(e.id, e.name) for e in opc.all()] == [(1, "a"), (2, "c")]
    assert opc.get("a").valence == 0.0  # type: ignore[attr-defined]


def test_a_long_chain_of_relations_goes_with_its_root_checking_every_lock() -> None:
    opc = OPC(clock=lambda: 0.0)
    with opc.transaction():
        opc.add(Object(name="r0"))
        opc.add(Object(name="x"))
        for i in range(1, 3000):  # each relation names the previous one
            opc.add(Relation(name=f"r{i}", subject=f"r{i - 1}", verb="on", object="x"))
    opc.lock("r2999", "tree")
    with pytest.raises(EntityLockedError, match="r2999"):
        opc.delete("r0", source="perception")
    assert len(opc) == 3001
    removed = opc.delete("r0", source="tree")
    assert removed.name == "r0" and len(opc) == 1


def _snapshot(opc: OPC) -> dict[str, Any]:
    return json.loads(json.dumps(opc.snapshot()))


def test_a_snapshot_with_a_repeated_name_or_a_dangling_relation_is_refused() -> None:
    opc = OPC(clock=lambda: 0.0)
    opc.add(Object(name="duck"))
    opc.add(Object(name="cup"))
    opc.add(Relation(subject="duck", verb="on", object="cup"))
    snap = _snapshot(opc)
    repeated = dict(snap, entities=[*snap["entities"], dict(snap["entities"][0], id=9)])
    with pytest.raises(SnapshotFormatError, match="share the name 'duck'"):
        OPC.from_snapshot(repeated)
    dangling = dict(snap, entities=snap["entities"][1:])
    with pytest.raises(SnapshotFormatError, match="does not hold"):
        OPC.from_snapshot(dangling)
    for locks, words in [({"7": "tree"}, "does not hold"), ({"x": "tree"}, "lock key"),
                         ({"1": ""}, "non-empty"), ({"1": "t\udcff"}, "UTF-8")]:  # fmt: skip
        with pytest.raises(SnapshotFormatError, match=words):
            OPC.from_snapshot(dict(snap, locks=locks))
    unstamped = dict(snap, entities=[dict(e, stamp=None) for e in snap["entities"]])
    with pytest.raises(SnapshotFormatError, match="no stamp"):
        OPC.from_snapshot(unstamped)
    copy = OPC.from_snapshot(snap)
    copy.delete("duck")  # used to fail an assertion when a name was stored twice
    assert [e.name for e in copy.all()] == ["cup"]


def test_a_restore_into_a_database_that_holds_entities_is_refused_and_closed(
    tmp_path: Path,
) -> None:
    path = tmp_path / "full.db"
    with OPC(path, clock=lambda: 0.0) as opc:
        opc.add(Object(name="duck"))
        snap = _snapshot(opc)
    with pytest.raises(KnowledgeError, match="holds entities"):
        OPC.from_snapshot(snap, path=path)
    OPC(path).close()  # not left held by the refused restore
