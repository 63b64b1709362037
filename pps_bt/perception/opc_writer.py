"""Tracked skeletons into the OPC: one :class:`~pps_bt.knowledge.Agent` per person.

Each track becomes an agent whose ``body_parts`` are exactly the parts seen in the latest
frame (a part no longer seen leaves the agent instead of staying where it was), written
with ``source="perception.skeleton"`` and a lifetime: a person no longer seen is forgotten
``lifetime_s`` after the last frame that showed them, instead of freezing in place. The
first person gets the name ``"partner"`` (what the trees and the PPS look for) while no
live agent holds it; others are ``"person_2"``, ``"person_3"``, ... Track ids come from
:class:`~pps_bt.perception.skeleton.SkeletonLifter` (or the oracle), so two people in view
are two agents whose parts never mix.

Every agent carries ``valence`` (a free property, θ of Eq. 3.1) so that
:func:`pps_bt.pps.opc_stimuli.stimuli_from_opc` turns its parts into PPS stimuli.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pps_bt.errors import ConfigurationError
from pps_bt.knowledge import OPC, Agent, BodyPart
from pps_bt.perception.skeleton import Skeleton3D

__all__ = ["SkeletonWriter", "SKELETON_SOURCE"]

SKELETON_SOURCE = "perception.skeleton"


class SkeletonWriter:
    """Writes :class:`Skeleton3D` tracks into an OPC as agents.

    Args:
        opc: the store.
        lifetime_s: how long an agent outlives its last sighting [s] (the store forgets
            it then; keep it a few vision periods).
        valence: θ written on an agent when it is first added (``valence`` property) for
            the PPS; later frames leave the agent's valence as it is, so what a task set
            (the PPS context switch of Eq. 4.2 makes one hand contactable, valence −1) is
            not undone by the next frame.
        first_name: the name of the first person (``"partner"``).
        source: the writer's name on every write.
    """

    def __init__(self, opc: OPC, lifetime_s: float = 0.5, valence: float = 0.0,
                 first_name: str = "partner", source: str = SKELETON_SOURCE) -> None:
        if not (lifetime_s > 0 and lifetime_s < float("inf")):
            raise ConfigurationError(f"lifetime_s = {lifetime_s} must be a finite time > 0 [s]")
        if not -1.0 <= valence <= 1.0:
            raise ConfigurationError(f"valence = {valence} must lie in [-1, 1]")
        self.opc = opc
        self.lifetime_s = float(lifetime_s)
        self.valence = float(valence)
        self.first_name = first_name
        self.source = source
        self._names: dict[str, str] = {}  # track id -> agent name
        self._next = 2
        self.writes = 0

    def agent_name(self, track: str) -> str | None:
        """The agent a track is written as (None before its first write)."""
        return self._names.get(track)

    def _live(self, name: str) -> bool:
        return name in self.opc

    def _name_for(self, track: str) -> str:
        name = self._names.get(track)
        if name is not None:
            return name
        taken = set(self._names.values())
        if self.first_name not in taken and not self._live(self.first_name):
            name = self.first_name
        else:
            while f"person_{self._next}" in taken or self._live(f"person_{self._next}"):
                self._next += 1
            name = f"person_{self._next}"
            self._next += 1
        self._names[track] = name
        return name

    def _valence_for_new_parts(self, name: str, parts: Mapping[str, BodyPart]
                               ) -> dict[str, Any]:
        """A per-part valence someone else wrote (the PPS context switch) extended with
        this writer's θ for parts it does not name yet (a part seen for the first time),
        so every part keeps a valence; nothing when the valence is one number."""
        valence = self.opc.get(name).properties.get("valence")
        if not isinstance(valence, Mapping):
            return {}
        missing = [p for p in parts if p not in valence]
        if not missing:
            return {}
        return {"valence": {**valence, **dict.fromkeys(missing, self.valence)}}

    def write(self, skeletons: Sequence[Skeleton3D]) -> list[str]:
        """Write one frame's skeletons (one transaction); returns the agents written."""
        self.opc.expire()
        written = []
        with self.opc.transaction():
            for sk in skeletons:
                if not sk.parts:
                    continue
                name = self._name_for(sk.person)
                parts = {n: BodyPart(position=tuple(p), confidence=c)
                         for n, (p, c) in sk.parts.items()}
                if self._live(name):
                    extra = self._valence_for_new_parts(name, parts)
                    self.opc.set(name, source=self.source, body_parts=parts, present=True,
                                 track=sk.person, **extra)
                else:
                    self.opc.add(Agent(name=name, body_parts=parts, present=True,
                                       lifetime_s=self.lifetime_s,
                                       properties={"valence": self.valence,
                                                   "track": sk.person}),
                                 source=self.source)
                written.append(name)
        self.writes += len(written)
        # Tracks whose agent has expired lose their name, so it can be given again.
        for tid in [t for t, n in self._names.items() if n not in written and not self._live(n)]:
            del self._names[tid]
        return written
