"""The OPC verbs: add/get/set/delete/ask, lifetimes, locks, transactions, events, bad input."""

from __future__ import annotations

import math
from typing import Any

import pytest

from pps_bt.knowledge import (
    LIFETIME_SOURCE,
    OPC,
    Action,
    Agent,
    DanglingReferenceError,
    DuplicateNameError,
    EntityLockedError,
    EntityValidationError,
    Event,
    HistoryDisabledError,
    ImmutablePropertyError,
    KnowledgeError,
    Object,
    PropertyTypeError,
    Relation,
    UnknownEntityError,
)


class FakeClock:
    """Simulated time the tests move by hand [s]."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def opc(clock: FakeClock) -> OPC:
    return OPC(clock=clock)


def _scene(opc: OPC) -> dict[str, int]:
    ids = {
        "duck": opc.add(
            Object(
                name="duck",
                position=(-0.3, 0.1, 0.05),
                valence=0.5,
                label="duck",
                contactable=True,
                area="shared",
            ),
            source="perception",
        ),
        "knife": opc.add(
            Object(name="knife", position=(-0.4, -0.2, 0.02), valence=-1.0, area="robot"),
            source="perception",
        ),
        "partner": opc.add(
            Agent(
                name="partner",
                body_parts={"right_hand": ((-0.5, 0.2, 0.1), 0.9)},
                properties={"emotions": {"happy": 0.7}},
            ),
            source="perception",
        ),
        "table1": opc.add(Object(name="table1", dimensions=(1.0, 0.6, 0.02)), source="scene"),
        "give": opc.add(Action(name="give"), source="dialogue"),
    }
    ids["holds"] = opc.add(
        Relation(subject="partner", verb="holds", object="duck"), source="perception"
    )
    ids["on"] = opc.add(Relation(subject="knife", verb="on", object="table1"), source="perception")
    return ids


def test_add_get_by_id_and_name_with_stamp(opc: OPC, clock: FakeClock) -> None:
    clock.t = 2.5
    duck = opc.add(Object(name="duck", position=(0.1, 0.2, 0.3)), source="perception")
    stored = opc.get(duck)
    assert stored is opc.get("duck")
    assert stored.id == duck == opc.id_of("duck")
    assert stored.stamp is not None and (stored.stamp.time_s, stored.stamp.source) == (
        2.5,
        "perception",
    )
    assert len(opc) == 1 and duck in opc and "duck" in opc and "goose" not in opc
    assert opc.add(Object(name="octopus")) == duck + 1


def test_set_is_a_partial_update(opc: OPC, clock: FakeClock) -> None:
    ids = _scene(opc)
    clock.t = 1.0
    new = opc.set("duck", source="tracker", position=(0.0, 0.0, 0.1), mood="calm")
    assert new.position == (0.0, 0.0, 0.1) and new.valence == 0.5 and new.label == "duck"
    assert new.properties["mood"] == "calm"
    assert new.stamp is not None and new.stamp.source == "tracker" and new.stamp.time_s == 1.0
    assert opc.get(ids["duck"]) is new
    assert "mood" not in opc.set("duck", mood=None).properties
    assert [e.name for e in opc.ask("position[2] > 0.09")] == ["duck"]


def test_every_verb_on_a_scene(opc: OPC) -> None:
    ids = _scene(opc)
    assert [e.name for e in opc.objects()] == ["duck", "knife", "table1"]
    assert [e.name for e in opc.agents()] == ["partner"]
    assert [e.name for e in opc.actions()] == ["give"]
    assert [r.name for r in opc.relations(verb="holds")] == ["partner holds duck"]
    assert [e.name for e in opc.ask("kind == object and valence < 0")] == ["knife"]
    assert [e.name for e in opc.ask("kind == object and relation(partner, holds, self)")] == [
        "duck"
    ]
    assert [e.name for e in opc.ask("relation(self, holds, ?)")] == ["partner"]
    assert [e.name for e in opc.ask("relation(?, on, table1)")] == ["knife on table1"]
    assert [e.name for e in opc.ask("emotions.happy >= 0.7")] == ["partner"]
    assert [e.name for e in opc.ask("body_parts.right_hand.confidence > 0.8")] == ["partner"]
    assert [e.name for e in opc.ask("area == shared || area == robot")] == ["duck", "knife"]
    assert [e.name for e in opc.ask("has dimensions")] == ["table1"]
    removed = opc.delete("duck")
    assert removed.name == "duck"
    assert "partner holds duck" not in opc  # the relation naming it went with it
    assert ids["holds"] not in opc and ids["partner"] in opc
    with pytest.raises(UnknownEntityError, match="no entity named 'duck'"):
        opc.get("duck")
    with pytest.raises(UnknownEntityError, match="no entity with id 999"):
        opc.get(999)


def test_ids_are_never_reused(opc: OPC) -> None:
    first = opc.add(Object(name="a"))
    opc.delete(first)
    assert opc.add(Object(name="a")) != first


def test_lifetime_forgets_objects_that_stop_being_seen(opc: OPC, clock: FakeClock) -> None:
    events: list[Event] = []
    opc.subscribe(events.append)
    duck = opc.add(Object(name="duck", lifetime_s=1.0))
    opc.add(Agent(name="partner"))
    opc.add(Relation(subject="partner", verb="holds", object="duck"))
    clock.t = 0.9
    opc.set(duck)  # seen again: the lifetime restarts
    clock.t = 1.8
    assert duck in opc
    clock.t = 1.9
    assert duck not in opc  # expired on access at 0.9 + 1.0
    assert "partner holds duck" not in opc and "partner" in opc
    removed = [e for e in events if e.type == "removed"]
    assert [e.entity.name for e in removed] == ["partner holds duck", "duck"]
    assert all(
        e.stamp.source == LIFETIME_SOURCE and e.stamp.time_s == pytest.approx(1.9) for e in removed
    )


def test_expire_with_an_explicit_time(opc: OPC) -> None:
    a = opc.add(Object(name="a", lifetime_s=0.5))
    b = opc.add(Object(name="b", lifetime_s=2.0))
    c = opc.add(Object(name="c"))
    assert opc.expire(now=0.4) == []
    assert opc.expire(now=0.5) == [a]
    assert opc.expire(now=10.0) == [b]
    assert [e.id for e in opc.all()] == [c]
    opc.set(c, lifetime_s=1.0)  # a lifetime can be given later
    assert opc.expire(now=1.0) == [c]
    with pytest.raises(EntityValidationError):
        opc.expire(now=math.nan)


def test_locks_belong_to_a_writer(opc: OPC) -> None:
    duck = opc.add(Object(name="duck"))
    opc.lock(duck, "tree")
    assert opc.locked_by("duck") == "tree"
    before = opc.snapshot()
    with pytest.raises(EntityLockedError, match="locked by 'tree'"):
        opc.set(duck, source="perception", valence=0.1)
    with pytest.raises(EntityLockedError):
        opc.delete(duck, source="perception")
    with pytest.raises(EntityLockedError):
        opc.lock(duck, "perception")
    with pytest.raises(EntityLockedError):
        opc.unlock(duck, "perception")
    assert opc.snapshot() == before
    assert opc.set(duck, source="tree", valence=0.1).valence == 0.1
    opc.unlock(duck, "tree")
    assert opc.locked_by(duck) is None
    opc.set(duck, source="perception", valence=0.2)


def test_a_locked_relation_protects_its_entities_from_deletion(opc: OPC) -> None:
    ids = _scene(opc)
    opc.lock(ids["holds"], "tree")
    with pytest.raises(EntityLockedError):
        opc.delete("duck", source="perception")
    assert "duck" in opc and "partner holds duck" in opc


def test_transaction_applies_all_or_nothing(opc: OPC) -> None:
    ids = _scene(opc)
    events: list[Event] = []
    opc.subscribe(events.append)
    before = opc.snapshot()
    with pytest.raises(EntityValidationError):
        with opc.transaction():
            opc.set("duck", valence=-0.2)
            opc.delete("knife")
            opc.add(Object(name="cup"))
            opc.lock("partner", "tree")
            opc.set("partner", source="tree", present=False)
            opc.set("duck", valence=5.0)  # invalid: the whole block is undone
    assert opc.snapshot() == before
    assert events == []
    assert opc.get(ids["duck"]).valence == 0.5
    assert [e.name for e in opc.ask("kind == object and valence < 0")] == [
        "knife"
    ]  # index undone too
    with opc.transaction():
        opc.set("duck", valence=-0.2)
        opc.delete("knife")
        cup = opc.add(Object(name="cup"))
    assert [e.type for e in events] == ["changed", "removed", "removed", "added"]
    assert [e.name for e in opc.ask("kind == object and valence < 0")] == ["duck"]
    assert cup == max(ids.values()) + 1  # the aborted add did not use up an id


def test_events_carry_changed_properties_in_commit_order(opc: OPC, clock: FakeClock) -> None:
    events: list[Event] = []
    unsubscribe = opc.subscribe(events.append)
    duck = opc.add(Object(name="duck", valence=0.5), source="perception")
    clock.t = 0.1
    opc.set(duck, source="perception", valence=0.5, position=(0.0, 0.0, 0.0), score=3)
    opc.delete(duck, source="tree")
    assert [(e.type, e.id) for e in events] == [
        ("added", duck),
        ("changed", duck),
        ("removed", duck),
    ]
    assert events[1].changed == frozenset({"position", "score"})  # valence did not change
    assert events[1].entity.properties["score"] == 3
    assert events[2].stamp.source == "tree" and events[2].entity.name == "duck"
    assert [e.seq for e in events] == sorted({e.seq for e in events})
    unsubscribe()
    opc.add(Object(name="other"))
    assert len(events) == 3
    assert events[0].to_json()["entity"]["name"] == "duck"


def test_subscribers_may_write_and_a_failing_one_does_not_stop_others(opc: OPC) -> None:
    seen: list[tuple[str, str]] = []

    def reactor(event: Event) -> None:
        seen.append((event.type, event.entity.name))
        if event.type == "added" and event.entity.name == "duck":
            opc.add(Relation(subject="duck", verb="on", object="table1"), source="reactor")

    def broken(event: Event) -> None:
        raise RuntimeError("listener bug")

    opc.add(Object(name="table1"))
    opc.subscribe(broken)
    opc.subscribe(reactor)
    opc.add(Object(name="duck"))
    assert seen == [("added", "duck"), ("added", "duck on table1")]
    with pytest.raises(KnowledgeError, match="not callable"):
        opc.subscribe(3)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "action, error",
    [
        (lambda o: o.add(Object(name="duck")), DuplicateNameError),
        (
            lambda o: o.add(Relation(subject="partner", verb="holds", object="ghost")),
            DanglingReferenceError,
        ),
        (
            lambda o: o.add(
                Relation(subject="partner", verb="gives", object="duck", place="nobody")
            ),
            DanglingReferenceError,
        ),
        (lambda o: o.add({"name": "duck"}), PropertyTypeError),
        (lambda o: o.add(o.get("duck")), EntityValidationError),
        (lambda o: o.set("duck", position=(0.0, math.nan, 0.0)), EntityValidationError),
        (lambda o: o.set("duck", position=(math.inf, 0.0, 0.0)), EntityValidationError),
        (lambda o: o.set("duck", valence=1.01), EntityValidationError),
        (lambda o: o.set("duck", area="garden"), EntityValidationError),
        (lambda o: o.set("duck", blob=object()), PropertyTypeError),
        (lambda o: o.set("duck", blob={1, 2}), PropertyTypeError),
        (lambda o: o.set("duck", blob=math.nan), PropertyTypeError),
        (lambda o: o.set("duck", id=7), ImmutablePropertyError),
        (lambda o: o.set("duck", kind="agent"), ImmutablePropertyError),
        (lambda o: o.set("partner holds duck", object="knife"), ImmutablePropertyError),
        (lambda o: o.set("duck", name="knife"), DuplicateNameError),
        (lambda o: o.set("duck", name="goose"), DanglingReferenceError),  # a relation names it
        (lambda o: o.set("ghost", valence=0.0), UnknownEntityError),
        (lambda o: o.set(3.5, valence=0.0), UnknownEntityError),
        (lambda o: o.delete("ghost"), UnknownEntityError),
        (lambda o: o.set("duck", source=5, valence=0.0), EntityValidationError),
        (lambda o: o.lock("duck", ""), EntityValidationError),
        (lambda o: o.at(1.0), HistoryDisabledError),
    ],
)
def test_bad_input_raises_a_specific_error_and_changes_nothing(
    opc: OPC, action: Any, error: type
) -> None:
    _scene(opc)
    events: list[Event] = []
    opc.subscribe(events.append)
    before = opc.snapshot()
    asked = [e.id for e in opc.ask("valence > 0 or has body_parts")]
    with pytest.raises(error) as info:
        action(opc)
    assert str(info.value)  # names the value and the fix
    assert opc.snapshot() == before
    assert [e.id for e in opc.ask("valence > 0 or has body_parts")] == asked
    assert events == []


def test_a_bad_clock_is_refused(clock: FakeClock) -> None:
    opc = OPC(clock=lambda: math.nan)
    with pytest.raises(EntityValidationError, match="clock"):
        opc.add(Object(name="duck"))
    assert len(opc) == 0


def test_snapshot_diff_and_restore(opc: OPC, clock: FakeClock) -> None:
    _scene(opc)
    a = opc.snapshot()
    clock.t = 1.0
    opc.set("duck", valence=-0.5)
    opc.delete("give")
    opc.add(Object(name="cup"))
    opc.lock("knife", "tree")
    b = opc.snapshot()
    d = OPC.diff(a, b)
    assert [e["name"] for e in d["added"]] == ["cup"]
    assert [e["name"] for e in d["removed"]] == ["give"]
    assert d["changed"][0]["name"] == "duck"
    assert d["changed"][0]["fields"]["valence"] == [0.5, -0.5]
    assert "stamp" in d["changed"][0]["fields"]
    assert "stamp" not in OPC.diff(a, b, ignore=("stamp",))["changed"][0]["fields"]
    assert d["locks"] == {str(opc.id_of("knife")): [None, "tree"]}
    assert OPC.diff(b, b) == {"added": [], "removed": [], "changed": [], "locks": {}}
    copy = OPC.from_snapshot(b, clock=clock)
    assert copy.snapshot() == b
    assert [e.name for e in copy.ask("kind == object and valence < 0")] == ["duck", "knife"]
    assert copy.add(Object(name="new")) == max(e["id"] for e in b["entities"]) + 1


def test_rename_and_place_references(opc: OPC) -> None:
    duck = opc.add(Object(name="duck"))
    opc.add(Agent(name="robot"))
    opc.add(Agent(name="partner"))
    opc.ask("name == duck")  # build the name column before the rename
    opc.set(duck, name="rubber_duck")
    assert opc.id_of("rubber_duck") == duck and "duck" not in opc
    assert [e.id for e in opc.ask("name == rubber_duck")] == [duck] and opc.ask(
        "name == duck"
    ) == []
    opc.add(Relation(subject="robot", verb="gives", object="rubber_duck", place="partner"))
    opc.add(Relation(subject="robot", verb="likes", object="robot"))
    assert [e.name for e in opc.ask("relation(self, likes, self)")] == ["robot"]
    opc.delete("partner")  # the place of a relation: the relation goes with it
    assert [e.name for e in opc.all()] == ["rubber_duck", "robot", "robot likes robot"]
