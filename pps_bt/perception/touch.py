"""Touch: skin pressures to tactile super-contacts and contact events, and into the OPC.

:class:`TouchDetector` runs at the skin's rate (every sample, 10 ms in the sim). Each call
merges the pressed taxels into super-contacts (thesis §4.2.2; the aggregation of
:meth:`pps_bt.pps.PeripersonalSpace.tactile_points`: adjacent pressed taxels become one
``(P_C, n_C, a)`` point with the highest pressure) and keeps one contact per body part
(``right hand``, ``left forearm``, ...): a ``start`` :class:`ContactEvent` when a part is
first touched, an ``end`` event once it has been free for ``release_s`` (short gaps in a
press do not end it).

In the OPC (:meth:`TouchDetector.write`) a touched part is an :class:`~pps_bt.knowledge.Action`
named ``touch <side> <part>`` (``touch right forearm``) with free properties
``verb = "touch"``, ``side``, ``part``, ``position`` and ``normal`` (3,) [m] root frame
(the strongest super-contact of the part), ``pressure`` in [0, 1] and ``since_s`` (when
the contact started) [s]. It is refreshed at every sample of the contact and deleted at
its end; it also carries a ``lifetime_s`` (``opc_lifetime_s``), so a writer that stops
leaves no stale touch behind. A tree reacts with ``opc.ask("kind == action and verb ==
touch")`` or by subscribing to the ``added`` / ``removed`` events.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from pps_bt.arrays import readonly
from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC, Action
from pps_bt.knowledge.properties import PropertyValue
from pps_bt.pps import PeripersonalSpace, PPSPoint

if TYPE_CHECKING:
    from pps_bt.perception.node import VisionInputs

__all__ = ["ContactEvent", "TouchDetector", "TouchFrame", "TouchStage"]


@dataclass(frozen=True)
class ContactEvent:
    """A body part starting or ending a contact.

    Attributes:
        kind: ``"start"`` or ``"end"``.
        side: ``"right"`` or ``"left"``; part: ``"hand"``, ``"forearm"``, ...
        p_root, n_root: (3,) where and along which outward normal [m], root frame (for an
            end: the last contact's).
        pressure: the highest pressure in [0, 1] (for an end: the largest of the contact).
        time: when [s]; duration_s: how long the contact lasted (0 for a start) [s].
    """

    kind: Literal["start", "end"]
    side: str
    part: str
    p_root: np.ndarray
    n_root: np.ndarray
    pressure: float
    time: float
    duration_s: float = 0.0

    @property
    def name(self) -> str:
        """The OPC name of the contact: ``touch <side> <part>``."""
        return f"touch {self.side} {self.part}"


@dataclass(frozen=True)
class TouchFrame:
    """One skin sample.

    Attributes:
        time: [s].
        contacts: the super-contacts (tactile :class:`~pps_bt.pps.PPSPoint`, the
            controller's input).
        events: the contacts that started or ended with this sample.
        touched: ``(side, part) -> pressure`` of the parts in contact now.
    """

    time: float
    contacts: tuple[PPSPoint, ...]
    events: tuple[ContactEvent, ...]
    touched: dict[tuple[str, str], float]


@dataclass
class _Contact:
    since: float
    last: float
    point: PPSPoint
    peak: float


class TouchDetector:
    """Contact events and super-contacts from skin pressures (module docstring).

    Args:
        pps: the peripersonal space whose tactile aggregation (and threshold) is used.
        release_s: a part free this long ends its contact [s].
        opc_lifetime_s: the lifetime of a contact's OPC entry [s] (refreshed per sample).
        source: the OPC writer's name.
    """

    def __init__(self, pps: PeripersonalSpace, release_s: float = 0.03,
                 opc_lifetime_s: float = 0.25, source: str = "perception.touch") -> None:
        if not isinstance(pps, PeripersonalSpace):
            raise ConfigurationError(
                f"TouchDetector needs a PeripersonalSpace, got {type(pps).__name__}")
        for what, v in (("release_s", release_s), ("opc_lifetime_s", opc_lifetime_s)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigurationError(f"{what} must be a finite number >= 0, got {v}")
        self.pps = pps
        self.release_s = float(release_s)
        self.opc_lifetime_s = float(opc_lifetime_s)
        self.source = source
        self._active: dict[tuple[str, str], _Contact] = {}
        self._ended: list[str] = []
        self._time = -math.inf

    @property
    def time(self) -> float:
        """The time of the last sample [s] (-inf before the first)."""
        return self._time

    @property
    def active(self) -> dict[tuple[str, str], float]:
        """``(side, part) -> since_s`` of the contacts in progress."""
        return {k: c.since for k, c in self._active.items()}

    def process(self, T_root_link: Mapping[str, np.ndarray], pressures: Mapping[str, float],
                time: float) -> TouchFrame:
        """One skin sample.

        Args:
            T_root_link: the link poses (``RobotBackend.link_poses()``).
            pressures: ``taxel -> pressure`` in [0, 1] (``RobotBackend.skin_pressures()``).
            time: the sample's time [s]; not before the previous one.
        """
        if not math.isfinite(time):
            raise ConfigurationError(f"time must be finite, got {time}")
        if time < self._time:
            raise ConfigurationError(f"time {time} s is before the last sample {self._time} s")
        self._time = float(time)
        for taxel, value in pressures.items():
            if not math.isfinite(value):
                raise ConfigurationError(f"pressure of {taxel!r} is {value}, not finite")
        contacts = self.pps.tactile_points(T_root_link, pressures)
        strongest: dict[tuple[str, str], PPSPoint] = {}
        for p in contacts:
            key: tuple[str, str] = (p.side, p.part)
            if key not in strongest or p.activation > strongest[key].activation:
                strongest[key] = p
        events = []
        for key, point in strongest.items():
            c = self._active.get(key)
            if c is None:
                self._active[key] = _Contact(time, time, point, point.activation)
                events.append(_event("start", point, time, 0.0))
            else:
                c.last, c.point, c.peak = time, point, max(c.peak, point.activation)
        for key in [k for k, c in self._active.items()
                    if k not in strongest and time - c.last >= self.release_s]:
            c = self._active.pop(key)
            event = _event("end", c.point, time, time - c.since, c.peak)
            self._ended.append(event.name)
            events.append(event)
        touched = {k: float(p.activation) for k, p in strongest.items()}
        return TouchFrame(float(time), tuple(contacts), tuple(events), touched)

    def write(self, opc: OPC) -> None:
        """Make the OPC hold one ``touch <side> <part>`` action per contact in progress
        (one transaction; ended contacts are deleted)."""
        if not isinstance(opc, OPC):
            raise ConfigurationError(f"write needs an OPC, got {type(opc).__name__}")
        with opc.transaction():
            for name in self._ended:
                if name in opc:
                    opc.delete(name, source=self.source)
            self._ended.clear()
            for (side, part), c in self._active.items():
                name = f"touch {side} {part}"
                props: dict[str, PropertyValue] = {"verb": "touch", "side": side, "part": part,
                         "position": tuple(float(v) for v in c.point.p_root),
                         "normal": tuple(float(v) for v in c.point.n_root),
                         "pressure": float(c.point.activation), "since_s": float(c.since)}
                if name in opc:
                    opc.set(name, source=self.source, **props)
                else:
                    opc.add(Action(name=name, properties=props,
                                   lifetime_s=self.opc_lifetime_s), source=self.source)


class TouchStage:
    """The :class:`~pps_bt.perception.node.PerceptionStage` around a
    :class:`TouchDetector`: add it to the node with the skin's period
    (``node.add_stage(TouchStage(detector), period_s=0.01)``); each call reads the
    robot's link poses and skin pressures, and writes the contacts to ``inputs.opc``.
    ``last`` holds the latest :class:`TouchFrame` (the controller's tactile points)."""

    def __init__(self, detector: TouchDetector) -> None:
        if not isinstance(detector, TouchDetector):
            raise ConfigurationError(
                f"TouchStage needs a TouchDetector, got {type(detector).__name__}")
        self.detector = detector
        self.last: TouchFrame | None = None

    def process(self, inputs: VisionInputs) -> None:
        """One skin sample at ``inputs.now``, written to ``inputs.opc``."""
        robot = inputs.robot
        self.last = self.detector.process(robot.link_poses(), robot.skin_pressures(),
                                          max(inputs.now, self.detector.time))
        self.detector.write(inputs.opc)


def _event(kind: Literal["start", "end"], p: PPSPoint, time: float, duration: float,
           pressure: float | None = None) -> ContactEvent:
    return ContactEvent(kind, p.side, p.part, readonly(p.p_root), readonly(p.n_root),
                        float(p.activation if pressure is None else pressure), float(time),
                        float(duration))
