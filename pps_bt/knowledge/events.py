"""Change events: what subscribers of the OPC receive, in commit order.

The store puts the events of a commit on the bus while it still holds its lock, so the
queue order is the commit order. Delivery happens after the lock is released, by one
thread at a time (whichever writer gets there first delivers everything queued, its own
events and those of writers that committed meanwhile), so callbacks never run under the
store lock and may themselves read or write the store: their events are delivered after
the current one, never nested inside it.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal

from pps_bt.knowledge.entities import Entity, Stamp
from pps_bt.knowledge.errors import KnowledgeError

__all__ = ["EventType", "Event", "EventBus", "Subscriber"]

_LOG = logging.getLogger(__name__)

EventType = Literal["added", "changed", "removed"]


@dataclass(frozen=True)
class Event:
    """One change of the store.

    Attributes:
        seq: position in the store's change order (1, 2, ...; gaps where nobody listened).
        type: ``added``, ``changed`` or ``removed``.
        id: id of the entity.
        entity: the entity after the change (for ``removed``: as it was when removed).
        changed: top-level names whose value changed (for ``added``/``removed``: empty).
        stamp: time [s] on the store clock and source of the change (``"lifetime"`` for
            an expiry; a removal's time is the instant the lifetime ran out).
    """

    seq: int
    type: EventType
    id: int
    entity: Entity
    changed: frozenset[str]
    stamp: Stamp

    def to_json(self) -> dict[str, Any]:
        """Plain JSON form of the event."""
        return {
            "seq": self.seq,
            "type": self.type,
            "id": self.id,
            "entity": self.entity.to_json(),
            "changed": sorted(self.changed),
            "stamp": {"time_s": self.stamp.time_s, "source": self.stamp.source},
        }


Subscriber = Callable[[Event], None]


class EventBus:
    """Ordered fan-out of events to subscribers (see the module docstring)."""

    def __init__(self) -> None:
        self._subscribers: tuple[Subscriber, ...] = ()
        self._queue: deque[Event] = deque()
        self._delivering = threading.Lock()
        self._edit = threading.Lock()

    @property
    def active(self) -> bool:
        """Whether anybody listens (the store skips building events otherwise)."""
        return bool(self._subscribers)

    @property
    def pending(self) -> bool:
        """Whether events wait for delivery."""
        return bool(self._queue)

    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Register ``callback``; returns a function that unregisters it."""
        if not callable(callback):
            raise KnowledgeError(f"subscriber {callback!r} is not callable; pass f(event) -> None")
        with self._edit:
            self._subscribers = (*self._subscribers, callback)

        def unsubscribe() -> None:
            with self._edit:
                self._subscribers = tuple(s for s in self._subscribers if s is not callback)

        return unsubscribe

    def publish(self, events: Iterable[Event]) -> None:
        """Queue events; the caller holds the store lock, so this is commit order."""
        self._queue.extend(events)

    def drain(self) -> None:
        """Deliver every queued event, unless another thread is delivering already."""
        while self._queue:
            if not self._delivering.acquire(blocking=False):
                return  # the delivering thread will also deliver ours, in order
            try:
                while True:
                    try:
                        event = self._queue.popleft()
                    except IndexError:
                        break
                    for callback in self._subscribers:
                        try:
                            callback(event)
                        except Exception:  # a faulty listener must not stop the others
                            _LOG.exception(
                                "OPC subscriber %r failed on event %d", callback, event.seq
                            )
            finally:
                self._delivering.release()
