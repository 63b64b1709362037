"""Signals: named time series read from a bag, on the bag's own clock (sim time [s]).

A :class:`Series` is what a property of :mod:`pps_bt.bags.temporal` talks about: its
samples are the stamps of the messages it comes from, and between two samples it holds
the earlier value (a state signal), or it is true only at its stamps (an event signal).
Before its first sample a state signal is *unknown*, and so is a distance to a partner
part while the OPC has no partner (it left the view and expired).

:class:`BagSignals` builds them from one bag, reading each topic once:

=====================================  ====================  ==============================
signal                                 value                 from
=====================================  ====================  ==============================
``distance(A, B)``                     number [m]            ``/tf`` (robot links) and
                                                             ``/opc/events`` (partner parts,
                                                             objects), robot root frame
``position(A, x|y|z)``                 number [m]            the same, one coordinate
``activation(right_hand)``             number in [0, 1]      ``/pps/activations`` (the most
                                                             active point of the part; 0 in
                                                             a control period without one)
``status("Release")``                  SUCCESS, FAILURE,     ``/tree/status`` (INVALID while
                                       RUNNING or INVALID    the node is not in the tree)
``opc("kind == object and ...")``      bool                  ``/opc/events``: some entity
                                                             answers the ask query
``said(robot, "regex")``               event                 ``/dialogue`` (case-insensitive
                                                             search, at each line's stamp)
``rate(S)``                            number [unit/s]       finite difference of a number
                                                             signal between its samples
=====================================  ====================  ==============================

A point ``A`` or ``B`` is a robot frame on ``/tf`` (``r_hand``, ``l_forearm``, ``head``,
...), a body part of an OPC agent (``partner.head``, ``partner.right_hand``: what the
robot perceived), an OPC object with a position (``octopus``), or a ground-truth body
part from ``/truth/partner`` (``truth.partner.head``: where the partner really was).
The OPC is rebuilt once per bag, event by event (not
:func:`~pps_bt.bags.time_travel.opc_at` per sample). Any unknown name raises an
:class:`UnknownSignalError` that lists what the bag holds.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np

from pps_bt.bags.errors import BagError
from pps_bt.bags.reader import BagReader
from pps_bt.errors import ConfigurationError
from pps_bt.knowledge.errors import QuerySyntaxError
from pps_bt.knowledge.query import evaluate as evaluate_query
from pps_bt.knowledge.query import parse as parse_query

__all__ = ["Kind", "Series", "SignalCall", "BagSignals", "SignalError", "UnknownSignalError",
           "STATUSES", "SIGNAL_FUNCTIONS", "SIGNAL_KINDS"]

Kind = Literal["number", "bool", "string", "event"]
"""What a series holds: floats (NaN unknown), booleans as 1.0 / 0.0 (NaN unknown), strings
(None unknown), or events (true at their stamps, false between)."""

STATUSES = ("SUCCESS", "FAILURE", "RUNNING", "INVALID")
"""The values of a ``status(...)`` signal (py_trees' status names)."""

SIGNAL_FUNCTIONS: dict[str, str] = {
    "distance": "distance(A, B): metres between two points (robot frame, agent.part, object)",
    "position": "position(A, x|y|z): one coordinate of a point [m], robot root frame",
    "activation": "activation(SIDE_PART): PPS activation of right_hand, left_forearm, ... "
                  "or any, in [0, 1]",
    "status": "status(\"Node\") or status(\"Parent/Node\"): a tree node's status",
    "opc": "opc(\"ask query\"): some OPC entity answers the query",
    "said": "said(robot|partner|anyone, \"regex\"): a dialogue line (event)",
    "rate": "rate(S): time derivative of a number signal [unit/s]",
}
"""Every signal function, with its form (the help text of an unknown-signal error)."""

SIGNAL_KINDS: dict[str, Kind] = {
    "distance": "number", "position": "number", "activation": "number", "status": "string",
    "opc": "bool", "said": "event", "rate": "number"}
"""What each signal function gives (a property's kinds are checked when it is parsed)."""


class SignalError(BagError, ConfigurationError):
    """A signal cannot be built from this bag: a topic it needs is missing, or it has no
    sample (a property over an empty signal is an error, never a pass)."""


class UnknownSignalError(SignalError, KeyError):
    """A signal name (function, frame, body part, node) the bag does not hold."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class SignalCall:
    """A signal as a property names it: ``distance(r_hand, partner.head)``.

    Attributes:
        function: one of :data:`SIGNAL_FUNCTIONS`.
        args: its arguments: names and strings (str), numbers (float), or nested calls
            (``rate(distance(a, b))``).
    """

    function: str
    args: tuple[str | float | SignalCall, ...] = ()

    def __str__(self) -> str:
        def show(a: str | float | SignalCall) -> str:
            if isinstance(a, SignalCall):
                return str(a)
            if isinstance(a, str):
                quote = self.function in ("status", "opc") or \
                    (self.function == "said" and a is self.args[-1])
                return json.dumps(a) if quote else a
            return f"{a:g}"
        return f"{self.function}({', '.join(show(a) for a in self.args)})"


@dataclass(frozen=True, eq=False)
class Series:
    """One signal's samples.

    Attributes:
        name: the signal as written (``distance(r_hand, partner.head)``).
        kind: see :data:`Kind`.
        times_s: (n,) increasing sample stamps [s, sim time].
        values: (n,) float64 for number / bool / event, object (str or None) for string.
        unit: ``m``, ``1``, ``m/s``, ... (empty for strings and booleans).
        topics: the bag topics it was read from.
    """

    name: str
    kind: Kind
    times_s: np.ndarray
    values: np.ndarray
    unit: str = ""
    topics: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        t = np.asarray(self.times_s, dtype=np.float64)
        v = np.asarray(self.values, dtype=object if self.kind == "string" else np.float64)
        if t.shape != v.shape or t.ndim != 1:
            raise SignalError(f"signal {self.name}: {t.shape} stamps for {v.shape} values")
        if t.size and not (np.isfinite(t).all() and (np.diff(t) >= 0).all()):
            raise SignalError(f"signal {self.name}: stamps must be finite and increasing [s]")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return int(self.times_s.size)

    def known(self) -> int:
        """Samples with a known value."""
        if self.kind == "string":
            return sum(v is not None for v in self.values)
        return int(np.isfinite(self.values).sum())

    def sample(self, times_s: np.ndarray) -> np.ndarray:
        """The values at ``times_s`` [s]: the last sample at or before each time (unknown
        before the first); for an event, 1.0 at its stamps and 0.0 elsewhere."""
        t = np.asarray(times_s, dtype=np.float64)
        if self.kind == "event":
            idx = np.searchsorted(self.times_s, t - 1e-9, side="left")
            idx_c = np.minimum(idx, max(len(self) - 1, 0))
            hit = (idx < len(self)) & (np.abs(self.times_s[idx_c] - t) <= 1e-9) if len(self) \
                else np.zeros(t.shape, dtype=bool)
            return np.where(hit, self.values[idx_c] if len(self) else 0.0, 0.0)
        idx = np.searchsorted(self.times_s, t + 1e-9, side="right") - 1
        if self.kind == "string":
            out = np.empty(t.shape, dtype=object)
            for k, i in enumerate(idx):
                out[k] = self.values[i] if i >= 0 else None
            return out
        vals = self.values[np.maximum(idx, 0)] if len(self) else np.full(t.shape, np.nan)
        return np.where(idx >= 0, vals, np.nan)


# ---------------------------------------------------------------------------- helpers
def _points(times: list[float], xyz: list[tuple[float, float, float]]
            ) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(times, dtype=np.float64), np.asarray(xyz, dtype=np.float64).reshape(-1, 3)


def _merge_hold(series: Sequence[tuple[np.ndarray, np.ndarray]]
                ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Union of the stamps of several sampled series, each held onto it (NaN before)."""
    t = np.unique(np.concatenate([s[0] for s in series])) if series else np.zeros(0)
    out = []
    for times, vals in series:
        idx = np.searchsorted(times, t + 1e-9, side="right") - 1
        v = vals[np.maximum(idx, 0)] if len(times) else np.full((t.size,) + vals.shape[1:],
                                                                np.nan)
        mask = (idx >= 0).reshape((-1,) + (1,) * (vals.ndim - 1))
        out.append(np.where(mask, v, np.nan))
    return t, out


def _closest(name: str, options: Sequence[str], n: int = 40) -> str:
    shown = sorted(options)
    tail = "" if len(shown) <= n else f", ... ({len(shown) - n} more)"
    return ", ".join(shown[:n]) + tail if shown else "(none)"


@dataclass
class _OpcEvent:
    time_s: float
    seq: int
    order: int
    kind: str
    id: int
    payload: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------- the bag
class BagSignals:
    """The signals of one bag (see the module docstring for the functions).

    Args:
        bag: a :class:`~pps_bt.bags.reader.BagReader`, or the path of a bag.

    Every topic is read at most once, when a signal first needs it; :meth:`signal`
    results are cached by call.
    """

    def __init__(self, bag: BagReader | str | Any) -> None:
        self.bag = bag if isinstance(bag, BagReader) else BagReader(bag)
        self._cache: dict[SignalCall, Series] = {}

    # -- what exists ------------------------------------------------------------
    @property
    def start_s(self) -> float:
        """The bag's first stamp [s]."""
        return float(self.bag.start_s)

    @property
    def end_s(self) -> float:
        """The bag's last stamp [s]."""
        return float(self.bag.end_s)

    def _need(self, topic: str, what: str) -> None:
        if topic not in self.bag.topics:
            raise SignalError(
                f"{what} needs the topic {topic}, which {self.bag.path} does not hold (it "
                f"holds {sorted(self.bag.topics)}): record it (see docs/bags.md) or drop the "
                "property")

    def frames(self) -> list[str]:
        """The robot frames on ``/tf`` (empty if the bag has none)."""
        return sorted(self._tf)

    def opc_points(self) -> list[str]:
        """The OPC points of the bag: ``agent.part`` and objects with a position, and the
        ground truth ``truth.<agent>.<part>`` when the bag has it."""
        return sorted(self._opc_points) + sorted(self._truth)

    def nodes(self) -> list[str]:
        """Every node name of the recorded trees."""
        return sorted({n for names, _ in self._tree_shapes for n in names})

    def pps_parts(self) -> list[str]:
        """The ``side_part`` names on ``/pps/activations`` (``right_hand``, ...)."""
        return sorted({f"{s}_{p}" for _, s, p, _ in self._pps})

    def describe(self) -> str:
        """What the bag offers, for error messages and ``--help``-like listings."""
        lines = ["signal functions: " + "; ".join(SIGNAL_FUNCTIONS.values())]
        if "/tf" in self.bag.topics:
            lines.append("robot frames: " + _closest("", self.frames()))
        if "/opc/events" in self.bag.topics:
            lines.append("OPC points: " + _closest("", self.opc_points()))
        if "/tree/status" in self.bag.topics:
            lines.append("tree nodes: " + _closest("", self.nodes(), 60))
        if "/pps/activations" in self.bag.topics:
            lines.append("PPS parts: " + _closest("", self.pps_parts()))
        return "\n".join(lines)

    # -- building ---------------------------------------------------------------
    def signal(self, function: str | SignalCall, *args: str | float | SignalCall) -> Series:
        """The series of ``function(*args)`` (or of a :class:`SignalCall`).

        Raises:
            UnknownSignalError: an unknown function, frame, part, node or speaker (the
                message lists what the bag holds).
            SignalError: a topic the signal needs is missing, or a bad argument.
        """
        call = function if isinstance(function, SignalCall) else SignalCall(function, args)
        cached = self._cache.get(call)
        if cached is not None:
            return cached
        builders: dict[str, Callable[[SignalCall], Series]] = {
            "distance": self._distance, "position": self._position,
            "activation": self._activation, "status": self._status, "opc": self._opc,
            "said": self._said, "rate": self._rate}
        builder = builders.get(call.function)
        if builder is None:
            raise UnknownSignalError(
                f"no signal function {call.function!r}; the signals are: "
                + "; ".join(SIGNAL_FUNCTIONS.values()))
        series = builder(call)
        self._cache[call] = series
        return series

    @staticmethod
    def _args(call: SignalCall, n: int, kinds: str = "name") -> list[Any]:
        if len(call.args) != n:
            raise SignalError(f"{call} takes {n} argument(s): "
                              f"{SIGNAL_FUNCTIONS[call.function]}")
        for a in call.args:
            if kinds == "name" and not isinstance(a, str):
                raise SignalError(f"{call}: {a} is not a name: "
                                  f"{SIGNAL_FUNCTIONS[call.function]}")
        return list(call.args)

    # -- points -------------------------------------------------------------------
    @cached_property
    def _tf(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        if "/tf" not in self.bag.topics:
            return {}
        acc: dict[str, tuple[list[float], list[tuple[float, float, float]]]] = {}
        for m in self.bag.messages("/tf"):
            for tr in m.message.transforms:
                times, xyz = acc.setdefault(str(tr.child_frame_id), ([], []))
                v = tr.transform.translation
                times.append(m.time_s)
                xyz.append((float(v.x), float(v.y), float(v.z)))
        return {name: _points(*pair) for name, pair in acc.items()}

    @cached_property
    def _opc_events(self) -> list[_OpcEvent]:
        if "/opc/events" not in self.bag.topics:
            return []
        events = [_OpcEvent(float(m.message.time_s), int(m.message.seq), i, str(m.message.kind),
                            int(m.message.id), json.loads(m.message.payload))
                  for i, m in enumerate(self.bag.messages("/opc/events"))]
        events.sort(key=lambda e: (e.time_s, e.seq, e.order))
        return events

    def _opc_instants(self) -> Iterator[tuple[float, dict[int, dict[str, Any]], list[int]]]:
        """The OPC after each instant with events: (time [s], state id -> entity JSON, ids
        changed then), applying the events of one instant in the store's order."""
        state: dict[int, dict[str, Any]] = {}
        events = self._opc_events
        k = 0
        while k < len(events):
            t = events[k].time_s
            changed = []
            while k < len(events) and events[k].time_s == t:
                ev = events[k]
                if ev.kind == "removed":
                    state.pop(ev.id, None)
                else:
                    state[ev.id] = ev.payload
                changed.append(ev.id)
                k += 1
            yield t, state, changed

    @cached_property
    def _opc_points(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        nan3 = (math.nan, math.nan, math.nan)
        acc: dict[str, tuple[list[float], list[tuple[float, float, float]]]] = {}
        held: dict[int, set[str]] = {}  # entity id -> the point names it gives now

        def put(name: str, t: float, p: tuple[float, float, float]) -> None:
            times, xyz = acc.setdefault(name, ([], []))
            if times and times[-1] == t:
                xyz[-1] = p
            else:
                times.append(t)
                xyz.append(p)

        for t, state, changed in self._opc_instants():
            for id_ in changed:
                now: dict[str, tuple[float, float, float]] = {}
                entity = state.get(id_)
                if entity is not None:
                    name = str(entity.get("name", ""))
                    for part, bp in (entity.get("body_parts") or {}).items():
                        now[f"{name}.{part}"] = tuple(bp["position"])
                    pos = entity.get("position")
                    if entity.get("kind") == "object" and pos is not None:
                        now[name] = tuple(pos)
                for gone in held.get(id_, set()) - set(now):
                    put(gone, t, nan3)
                for point, p in now.items():
                    put(point, t, p)
                held[id_] = set(now)
        return {name: _points(*pair) for name, pair in acc.items()}

    @cached_property
    def _truth(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``truth.<agent>.<part>`` from ``/truth/partner`` (the simulator's ground truth)."""
        if "/truth/partner" not in self.bag.topics:
            return {}
        acc: dict[str, tuple[list[float], list[tuple[float, float, float]]]] = {}
        for m in self.bag.messages("/truth/partner"):
            msg = m.message
            for part, p in zip(msg.parts, msg.positions, strict=True):
                times, xyz = acc.setdefault(f"truth.{msg.agent}.{part}", ([], []))
                times.append(m.time_s)
                xyz.append((float(p.x), float(p.y), float(p.z)))
        return {name: _points(*pair) for name, pair in acc.items()}

    def point(self, name: str) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """The samples of a point: (n,) stamps [s], (n, 3) positions [m] in the robot root
        frame (NaN while unknown), and the topic they come from."""
        if name in self._tf:
            times, xyz = self._tf[name]
            return times, xyz, ("/tf",)
        if name.startswith("truth."):
            if "/truth/partner" not in self.bag.topics:
                raise SignalError(f"point {name!r} needs the ground truth /truth/partner, "
                                  f"which {self.bag.path} does not hold (a bag from a run "
                                  "in the simulator has it); use partner.<part>, what the "
                                  "robot perceived")
            if name in self._truth:
                times, xyz = self._truth[name]
                return times, xyz, ("/truth/partner",)
            raise UnknownSignalError(f"no ground-truth point {name!r}; the bag has "
                                     f"{_closest(name, list(self._truth))}")
        if name in self._opc_points:
            times, xyz = self._opc_points[name]
            return times, xyz, ("/opc/events",)
        if "/tf" not in self.bag.topics and "/opc/events" not in self.bag.topics:
            raise SignalError(f"point {name!r} needs /tf or /opc/events; {self.bag.path} holds "
                              f"neither ({sorted(self.bag.topics)})")
        frames = f"a robot frame on /tf ({_closest(name, self.frames())})" \
            if "/tf" in self.bag.topics else "a robot frame (this bag holds no /tf)"
        points = f"({_closest(name, self.opc_points())})" \
            if "/opc/events" in self.bag.topics else "(this bag holds no /opc/events)"
        raise UnknownSignalError(
            f"no point {name!r} in {self.bag.path}: a point is {frames} or an OPC point, "
            f"agent.part or object {points}")

    def _distance(self, call: SignalCall) -> Series:
        a, b = self._args(call, 2)
        ta, pa, topa = self.point(a)
        tb, pb, topb = self.point(b)
        t, (qa, qb) = _merge_hold([(ta, pa), (tb, pb)])
        d = np.linalg.norm(qa - qb, axis=1) if t.size else np.zeros(0)
        return Series(str(call), "number", t, d, "m", tuple(dict.fromkeys(topa + topb)))

    def _position(self, call: SignalCall) -> Series:
        a, axis = self._args(call, 2)
        axes = {"x": 0, "y": 1, "z": 2}
        if axis not in axes:
            raise SignalError(f"{call}: the axis is x, y or z, not {axis!r}")
        t, p, topics = self.point(a)
        return Series(str(call), "number", t, p[:, axes[axis]], "m", topics)

    # -- PPS ----------------------------------------------------------------------
    @cached_property
    def _pps(self) -> list[tuple[float, str, str, float]]:
        return [(m.time_s, str(m.message.side), str(m.message.body_part),
                 float(m.message.activation)) for m in self.bag.messages("/pps/activations")]

    def _activation(self, call: SignalCall) -> Series:
        (part,) = self._args(call, 1)
        self._need("/pps/activations", str(call))
        parts = self.pps_parts()
        if part != "any" and part not in parts and part not in (
                f"{s}_{p}" for s in ("right", "left") for p in ("hand", "forearm")):
            raise UnknownSignalError(f"{call}: no PPS part {part!r}; the bag has "
                                     f"{_closest(part, parts)} (or any)")
        best: dict[float, float] = {}
        for t, side, body, a in self._pps:
            if part in ("any", f"{side}_{body}"):
                best[t] = max(best.get(t, 0.0), a)
        # the control periods: an activation is 0 in a period without a point of the part
        clock = next((c for c in ("/control/command", "/joint_states", "/pps/activations")
                      if c in self.bag.topics), "/pps/activations")
        periods = {m.time_s for m in self.bag.messages(clock)} | {t for t, *_ in self._pps}
        stamps = np.asarray(sorted(periods), dtype=np.float64)
        v = np.asarray([best.get(float(x), 0.0) for x in stamps])
        return Series(str(call), "number", stamps, v, "1",
                      tuple(dict.fromkeys(("/pps/activations", clock))))

    # -- tree -----------------------------------------------------------------------
    @cached_property
    def _ticks(self) -> list[tuple[float, list[str], list[str], list[int]]]:
        return [(m.time_s, [str(n) for n in m.message.names],
                 [str(s) for s in m.message.statuses], [int(p) for p in m.message.parents])
                for m in self.bag.messages("/tree/status")]

    @cached_property
    def _tree_shapes(self) -> list[tuple[tuple[str, ...], tuple[int, ...]]]:
        return list(dict.fromkeys((tuple(n), tuple(p)) for _, n, _, p in self._ticks))

    @staticmethod
    def paths(names: Sequence[str], parents: Sequence[int]) -> list[str]:
        """Each node's path from the root, names joined by ``/``."""
        out: list[str] = []
        for name, parent in zip(names, parents, strict=True):
            out.append(name if parent < 0 else f"{out[parent]}/{name}")
        return out

    def node_index(self, node: str) -> dict[tuple[tuple[str, ...], tuple[int, ...]], int]:
        """For each recorded tree shape, the index of ``node`` (a name, or the end of a
        ``Parent/Node`` path); shapes without it are left out.

        Raises:
            UnknownSignalError: no recorded tree has the node (the names are listed), or
                a name that several nodes share (their paths are listed).
        """
        self._need("/tree/status", f'status("{node}")')
        found: dict[tuple[tuple[str, ...], tuple[int, ...]], int] = {}
        for shape in self._tree_shapes:
            paths = self.paths(*shape)
            hits = [i for i, p in enumerate(paths) if p == node or p.endswith("/" + node)]
            if len(hits) > 1:
                raise UnknownSignalError(
                    f"{node!r} names {len(hits)} nodes of the tree {shape[0][0]!r}: "
                    + "; ".join(paths[i] for i in hits) + " (write the end of a path, "
                    "Parent/Node, to pick one)")
            if hits:
                found[shape] = hits[0]
        if not found:
            raise UnknownSignalError(f"no tree node {node!r} in {self.bag.path}; the nodes "
                                     f"are: {_closest(node, self.nodes(), 80)}")
        return found

    def _status(self, call: SignalCall) -> Series:
        (node,) = self._args(call, 1)
        index = self.node_index(str(node))
        t, v = [], []
        for time_s, names, statuses, parents in self._ticks:
            i = index.get((tuple(names), tuple(parents)))
            t.append(time_s)
            v.append(statuses[i] if i is not None else "INVALID")
        return Series(str(call), "string", np.asarray(t), np.asarray(v, dtype=object), "",
                      ("/tree/status",))

    # -- OPC queries ------------------------------------------------------------------
    def _opc(self, call: SignalCall) -> Series:
        (query,) = self._args(call, 1)
        self._need("/opc/events", str(call))
        try:
            node = parse_query(str(query))
        except QuerySyntaxError as exc:
            raise SignalError(f"{call}: {exc} (the ask language: pps_bt.knowledge.query)") \
                from None
        t: list[float] = []
        v: list[float] = []
        for time_s, state, _ in self._opc_instants():
            triples = [(e["subject"], e["verb"], e["object"]) for e in state.values()
                       if e.get("kind") == "relation"]
            hit = False
            for entity in state.values():
                view = dict(entity)
                view.update(view.pop("properties", None) or {})
                if evaluate_query(node, view, triples):
                    hit = True
                    break
            if not v or v[-1] != float(hit):
                t.append(time_s)
                v.append(float(hit))
        return Series(str(call), "bool", np.asarray(t), np.asarray(v), "", ("/opc/events",))

    # -- dialogue -------------------------------------------------------------------
    def _said(self, call: SignalCall) -> Series:
        speaker, pattern = self._args(call, 2)
        self._need("/dialogue", str(call))
        lines = [(m.time_s, str(m.message.speaker), str(m.message.text))
                 for m in self.bag.messages("/dialogue")]
        speakers = sorted({s for _, s, _ in lines} | {"robot", "partner"})
        if speaker not in (*speakers, "anyone"):
            raise UnknownSignalError(f"{call}: no speaker {speaker!r}; the speakers are "
                                     f"{', '.join(speakers)} (or anyone)")
        try:
            rx = re.compile(str(pattern), re.IGNORECASE)
        except re.error as exc:
            raise SignalError(f"{call}: the pattern does not compile ({exc})") from None
        t = sorted({time_s for time_s, s, text in lines
                    if speaker in ("anyone", s) and rx.search(text)})
        return Series(str(call), "event", np.asarray(t, dtype=np.float64),
                      np.ones(len(t)), "", ("/dialogue",))

    # -- derived -----------------------------------------------------------------------
    def _rate(self, call: SignalCall) -> Series:
        (inner,) = call.args if len(call.args) == 1 else (None,)
        if not isinstance(inner, SignalCall):
            raise SignalError(f"{call} takes one number signal: {SIGNAL_FUNCTIONS['rate']}")
        s = self.signal(inner)
        if s.kind != "number":
            raise SignalError(f"{call}: {inner} is a {s.kind} signal, not a number")
        dt = np.diff(s.times_s)
        dv = np.diff(s.values)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.where(dt > 0, dv / np.where(dt > 0, dt, 1.0), np.nan)
        values = np.concatenate([[np.nan], r]) if len(s) else np.zeros(0)
        unit = f"{s.unit}/s" if s.unit and s.unit != "1" else "1/s"
        return Series(str(call), "number", s.times_s, values, unit, s.topics)

    # -- sub-tasks and coverage ----------------------------------------------------------
    def outcomes(self, nodes: Sequence[str]) -> dict[str, tuple[str, float, float]]:
        """Each node's sub-task outcome over the bag, followed tick by tick as the run's
        report does: its last SUCCESS or FAILURE, ``INTERRUPTED`` if it started and never
        ended, ``not run`` if it never started; with its start and end times [s] (NaN
        when unknown).

        Raises:
            UnknownSignalError: a node the recorded trees do not have.
        """
        out: dict[str, tuple[str, float, float]] = {}
        for node in nodes:
            index = self.node_index(node)
            last, start, end, outcome = "", math.nan, math.nan, ""
            for time_s, names, statuses, parents in self._ticks:
                i = index.get((tuple(names), tuple(parents)))
                status = statuses[i] if i is not None else "INVALID"
                if status == last:
                    continue
                last = status
                if status != "INVALID" and math.isnan(start):
                    start = time_s
                if status in ("SUCCESS", "FAILURE"):
                    end, outcome = time_s, status
            if outcome:
                out[node] = (outcome, start, end)
            elif not math.isnan(start):
                out[node] = ("INTERRUPTED", start, math.nan)
            else:
                out[node] = ("not run", math.nan, math.nan)
        return out

    def coverage(self) -> dict[str, set[str]]:
        """Every node path of the recorded trees -> the statuses it showed (a node that
        never left INVALID never ran)."""
        if "/tree/status" not in self.bag.topics:
            return {}
        seen: dict[str, set[str]] = {}
        for _, names, statuses, parents in self._ticks:
            for path, status in zip(self.paths(names, parents), statuses, strict=True):
                seen.setdefault(path, set()).add(status)
        return seen
