"""Concurrent writers and readers: no lost update, no torn read, events in commit order."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from pps_bt.knowledge import OPC, Event, Object

WRITERS = 4
INCREMENTS = 150


@pytest.fixture(autouse=True)
def _switch_threads_often() -> Iterator[None]:
    """Make the interpreter switch threads every few microseconds, so races show up."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(old)


def _run(workers: list[Callable[[], None]]) -> None:
    errors: list[BaseException] = []

    def wrap(fn: Callable[[], None]) -> Callable[[], None]:
        def go() -> None:
            try:
                fn()
            except BaseException as exc:  # reported in the main thread
                errors.append(exc)

        return go

    threads = [threading.Thread(target=wrap(fn)) for fn in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads), "a worker hung"
    assert not errors, errors


@pytest.mark.parametrize("path", [None, "file"])
def test_no_lost_update_under_concurrent_read_modify_write(
    path: str | None, tmp_path: Path
) -> None:
    opc = OPC(None if path is None else tmp_path / "c.db")
    counter = opc.add(Object(name="counter", properties={"n": 0}))

    def writer() -> None:
        for _ in range(INCREMENTS):
            with opc.transaction():
                n = opc.get(counter).properties["n"]
                opc.set(counter, source="writer", n=n + 1)

    _run([writer] * WRITERS)
    assert opc.get(counter).properties["n"] == WRITERS * INCREMENTS
    if path is not None:
        opc.close()
        assert OPC(tmp_path / "c.db").get(counter).properties["n"] == WRITERS * INCREMENTS


def test_readers_never_see_half_an_update() -> None:
    opc = OPC()
    a = opc.add(Object(name="a", position=(0.0, 0.0, 0.0), properties={"k": 0}))
    b = opc.add(Object(name="b", properties={"k": 0}))
    stop = threading.Event()
    torn: list[str] = []
    reads = [0]

    def writer() -> None:
        for k in range(1, 400):
            with opc.transaction():
                opc.set(a, position=(k, k, k), k=k)
                opc.set(b, k=k)
        stop.set()

    def reader() -> None:
        while not stop.is_set():
            pos = opc.get(a).position
            if pos is not None and not pos[0] == pos[1] == pos[2]:
                torn.append(f"position {pos}")
            snap = opc.snapshot()
            ks = [e["properties"]["k"] for e in snap["entities"]]
            if ks[0] != ks[1]:
                torn.append(f"pair {ks}")
            with opc.transaction():  # a consistent multi-read
                if opc.get(a).properties["k"] != opc.get(b).properties["k"]:
                    torn.append("transaction read")
            found = opc.ask("k >= 0")
            if len(found) == 2 and found[0].properties["k"] != found[1].properties["k"]:
                torn.append("ask")
            reads[0] += 1

    _run([writer, reader, reader])
    assert torn == []
    assert reads[0] > 0
    assert opc.get(b).properties["k"] == 399


def test_subscribers_see_every_event_once_in_commit_order() -> None:
    opc = OPC()
    ids = [opc.add(Object(name=f"o{i}", properties={"n": 0})) for i in range(WRITERS)]
    events: list[Event] = []
    threads_seen: set[int] = set()

    def listener(event: Event) -> None:
        events.append(event)
        threads_seen.add(threading.get_ident())

    opc.subscribe(listener)

    def writer_for(entity_id: int) -> Callable[[], None]:
        def write() -> None:
            for n in range(1, INCREMENTS + 1):
                opc.set(entity_id, source="writer", n=n)

        return write

    _run([writer_for(i) for i in ids])
    assert len(events) == WRITERS * INCREMENTS
    seqs = [e.seq for e in events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    for entity_id in ids:  # per entity, values arrive in the order they were written
        values = [e.entity.properties["n"] for e in events if e.id == entity_id]
        assert values == list(range(1, INCREMENTS + 1))
