"""Time travel: what the robot believed, and what its tree was doing, at a past instant.

:func:`opc_at` replays the recorded OPC events (``/opc/events``) up to time T and returns
the store's state then, in the form of :meth:`pps_bt.knowledge.OPC.at` (a snapshot without
locks), so the two compare equal. :func:`tree_at` returns the last tree status recorded at
or before T (``/tree/status``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from pps_bt.bags.errors import BagConfigError, BagFormatError
from pps_bt.bags.reader import BagReader
from pps_bt.knowledge.snapshot import make_snapshot

__all__ = ["NodeState", "TreeState", "opc_at", "tree_at"]


def _time(time_s: float) -> float:
    t = float(time_s)
    if not math.isfinite(t):
        raise BagConfigError(f"time {time_s!r} must be a finite sim time [s]")
    return t


def opc_at(bag: BagReader, time_s: float) -> dict[str, Any]:
    """The OPC as the robot believed it at ``time_s`` [s]: a snapshot (entities sorted by
    id, no locks) equal to what the live store's ``opc.at(time_s)`` gave.

    Events with the same stamp apply in the store's change order (their ``seq``); the
    ``present`` events at the start of the bag give the state recording began from.

    Raises:
        BagFormatError: the bag holds no ``/opc/events`` (it was recorded without
            ``watch_opc``).
    """
    t = _time(time_s)
    if "/opc/events" not in bag.topics:
        raise BagFormatError(f"{bag.path} holds no /opc/events: record with "
                             "recorder.watch_opc(opc) to rebuild the OPC")
    # the bag's stamps are rounded to ns: select on the store's own float time
    events = [(float(m.message.time_s), int(m.message.seq), i, m.message)
              for i, m in enumerate(bag.messages("/opc/events", end_s=t + 1e-6))
              if float(m.message.time_s) <= t]
    state: dict[int, dict[str, Any]] = {}
    for _time_s, _seq, _i, ev in sorted(events, key=lambda e: (e[0], e[1], e[2])):
        if ev.kind == "removed":
            state.pop(int(ev.id), None)
        else:
            state[int(ev.id)] = json.loads(ev.payload)
    return make_snapshot(t, state.values(), {})


@dataclass(frozen=True)
class NodeState:
    """One node of a recorded tick.

    Attributes:
        name: the node's name.
        status: ``SUCCESS``, ``FAILURE``, ``RUNNING`` or ``INVALID``.
        feedback: its feedback message.
        depth: 0 for the root, 1 for its children, ...
    """

    name: str
    status: str
    feedback: str
    depth: int


@dataclass(frozen=True)
class TreeState:
    """The tree as the last tick at or before a time left it.

    Attributes:
        time_s: the tick's sim time [s].
        tree: the root's name.
        tick: the tick's index in the bag's ``/tree/status``.
        nodes: every node, depth first (parents before children).
    """

    time_s: float
    tree: str
    tick: int
    nodes: tuple[NodeState, ...]

    def render(self) -> str:
        """The tree as indented text: ``status name - feedback`` per node."""
        lines = [f"t = {self.time_s:.3f} s, tick {self.tick} of {self.tree!r}"]
        for n in self.nodes:
            tail = f" - {n.feedback}" if n.feedback else ""
            lines.append(f"{'    ' * n.depth}[{n.status}] {n.name}{tail}")
        return "\n".join(lines)


def tree_at(bag: BagReader, time_s: float) -> TreeState | None:
    """The last tree status recorded at or before ``time_s`` [s] (None before the first).

    Raises:
        BagFormatError: the bag holds no ``/tree/status``.
    """
    t = _time(time_s)
    if "/tree/status" not in bag.topics:
        raise BagFormatError(f"{bag.path} holds no /tree/status: register "
                             "bt.add_post_tick_handler(recorder.on_tick) to record the tree")
    ticks = list(bag.messages("/tree/status", end_s=t))
    if not ticks:
        return None
    last = ticks[-1]
    msg = last.message
    depths: list[int] = []
    for parent in msg.parents:
        depths.append(0 if parent < 0 else depths[int(parent)] + 1)
    nodes = tuple(NodeState(str(n), str(s), str(f), d)
                  for n, s, f, d in zip(msg.names, msg.statuses, msg.feedback, depths, strict=True))
    return TreeState(last.time_s, str(msg.tree), int(msg.tick), nodes)
