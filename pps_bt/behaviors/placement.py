"""Whether a placed object is where it was put, judged from what the robot sees.

A place skill knows its hand let go over the target; only perception tells where the
object went. :class:`PlacedIn` watches the OPC after the hand opened (the robot's
``holding`` already cleared, so perception no longer keeps the object at the palm):

* the object **seen inside** the target region on ``confirm_ticks`` ticks in a row:
  SUCCESS;
* the object **seen outside** it on ``confirm_ticks`` ticks in a row: FAILURE, the robot
  says so and records an :class:`~pps_bt.behaviors.grip.ObjectLoss` (the tree's retry
  picks it up again when it is in reach);
* **not seen** for ``watch_s``: SUCCESS only for a region that hides its contents
  (:attr:`Region.hides_contents`: the basket, whose walls and volume the object stage
  keeps out of the objects, so an object in it is never seen) while the hand let go over
  it and nothing was seen outside; FAILURE otherwise.

"Seen" is the object's ``visibility`` free property as the object tracker writes it
(``seen`` in the latest frame); an object without the property (ground truth written by
the oracle) counts as seen. The verdict starts ``settle_s`` after the behaviour starts
(the object falling, bouncing).

Frames and units: robot root frame (x backwards, y to the robot's right, z up) [m];
simulated seconds [s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pps_bt.behaviors.base import ContextBehaviour, Status
from pps_bt.behaviors.conditions import find_object
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.behaviors.grip import ObjectLoss, is_seen
from pps_bt.behaviors.params import fill

__all__ = ["HandedOver", "PlacedIn", "Region"]


@dataclass(frozen=True)
class Region:
    """A box where a placed object should end, robot root frame.

    Attributes:
        name: what the robot calls it (``"basket"``).
        center_root: (3,) the box centre [m].
        half_m: (3,) its half sizes [m] (include the height the object rests at).
        hides_contents: perception never sees an object inside it (see the module
            docstring).
    """

    name: str
    center_root: tuple[float, float, float]
    half_m: tuple[float, float, float]
    hides_contents: bool = False

    def __post_init__(self) -> None:
        for what in ("center_root", "half_m"):
            v = np.asarray(getattr(self, what), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise BehaviorConfigError(f"Region.{what} must be 3 finite numbers [m], "
                                          f"got {getattr(self, what)!r}")
            object.__setattr__(self, what, (float(v[0]), float(v[1]), float(v[2])))
        if min(self.half_m) <= 0:
            raise BehaviorConfigError(f"Region.half_m must be > 0 [m], got {self.half_m}")

    def contains(self, p_root: tuple[float, float, float] | np.ndarray) -> bool:
        """Whether ``p_root`` (3,) [m] lies in the box."""
        d = np.abs(np.asarray(p_root, dtype=float) - np.asarray(self.center_root))
        return bool((d <= np.asarray(self.half_m)).all())


class PlacedIn(ContextBehaviour):
    """The verdict of a placement from perception (see the module docstring).

    Args:
        region: where the object should be.
        loss: the tree's loss record (written when the object is seen outside).
        watch_s: how long to watch before judging an unseen object [s].
        settle_s: how long after the start nothing is judged [s].
        confirm_ticks: consecutive ticks a sighting must hold.
        say: what the robot says when the object landed outside (a template; ``{where}``
            is the region's name).
        look: point the gaze at the region on start (to see what lands around it).
        obj: the object (template).
    """

    def __init__(self, region: Region, loss: ObjectLoss, watch_s: float = 2.0,
                 settle_s: float = 0.3, confirm_ticks: int = 3,
                 say: str | None = "The {OBJECT} did not land in the {where}.",
                 look: bool = True, obj: str = "{object}", name: str | None = None) -> None:
        if not (watch_s > 0 and settle_s >= 0 and watch_s > settle_s):
            raise BehaviorConfigError(f"need watch_s > settle_s >= 0 [s], got watch_s = "
                                      f"{watch_s}, settle_s = {settle_s}")
        if confirm_ticks < 1:
            raise BehaviorConfigError(f"confirm_ticks = {confirm_ticks} must be >= 1")
        super().__init__(name or f"In the {region.name}?")
        self.region, self.loss, self.watch_s, self.settle_s = region, loss, watch_s, settle_s
        self.confirm_ticks, self.say, self.look, self.obj = confirm_ticks, say, look, obj
        self._start = 0.0
        self._inside = 0
        self._outside = 0

    def initialise(self) -> None:
        """Start watching (and look at the region)."""
        self._start, self._inside, self._outside = self.context.now, 0, 0
        if self.look and self.context.gaze is not None:
            self.context.gaze.set_gaze(self.region.center_root)

    def _sighting(self, name: str) -> tuple[float, float, float] | None:
        found = find_object(self.context.opc, name)
        return found.position if found is not None and is_seen(found) else None

    def update(self) -> Status:
        """SUCCESS, RUNNING while watching, or FAILURE (see the class docstring)."""
        name, region = fill(self.obj), self.region
        elapsed = self.context.now - self._start
        p = self._sighting(name)
        if elapsed < self.settle_s - 1e-9:
            self.feedback_message = f"waiting {self.settle_s:g} s for the {name} to settle"
            return Status.RUNNING
        if p is not None and region.contains(p):
            self._inside, self._outside = self._inside + 1, 0
        elif p is not None:
            self._inside, self._outside = 0, self._outside + 1
        else:
            self._inside = self._outside = 0
        where = tuple(round(float(v), 3) for v in p) if p is not None else None
        if self._inside >= self.confirm_ticks:
            self.feedback_message = f"the {name} is seen in the {region.name} at {where} m"
            return Status.SUCCESS
        if self._outside >= self.confirm_ticks:
            why = f"the {name} is seen at {where} m, outside the {region.name}"
            self.feedback_message = why
            if self.say is not None:
                self.context.say(fill(self.say.replace("{where}", region.name)))
            self.loss.record(self.context.now, why, p)
            return Status.FAILURE
        if elapsed < self.watch_s - 1e-9:
            self.feedback_message = f"watching the {region.name}"
            return Status.RUNNING
        if region.hides_contents:
            self.feedback_message = (f"the {name} is not seen outside the {region.name} "
                                     f"{self.watch_s:g} s after letting go over it: it is "
                                     f"inside (the {region.name} hides what it holds)")
            return Status.SUCCESS
        self.feedback_message = f"the {name} is not seen {self.watch_s:g} s after the place"
        return Status.FAILURE


class HandedOver(ContextBehaviour):
    """After the release of a give: did the partner get it, or did it fall?

    The object **seen** (``visibility`` ``seen``, or no such property) with no partner
    holding it (its ``holder`` property, a ``partner holds object`` relation) on
    ``confirm_ticks`` ticks in a row, ``settle_s`` after the start: it lies on a table
    (the object stage finds free objects only there), so it fell: FAILURE, the robot
    says so and records an :class:`~pps_bt.behaviors.grip.ObjectLoss` (seen where it
    lies). Seen in the
    partner's hand, or not seen (in the partner's hand, withdrawn), for ``watch_s``:
    SUCCESS.

    Args:
        loss: the tree's loss record.
        watch_s: how long to watch [s].
        settle_s: how long after the start nothing is judged [s].
        confirm_ticks: consecutive ticks a sighting must hold.
        say: what the robot says when the object fell (a template).
        obj: the object (template).
    """

    def __init__(self, loss: ObjectLoss, watch_s: float = 1.5, settle_s: float = 0.3,
                 confirm_ticks: int = 3, say: str | None = "Oops, the {OBJECT} fell.",
                 obj: str = "{object}", name: str = "Handed over?") -> None:
        if not (watch_s > 0 and settle_s >= 0 and watch_s > settle_s):
            raise BehaviorConfigError(f"need watch_s > settle_s >= 0 [s], got watch_s = "
                                      f"{watch_s}, settle_s = {settle_s}")
        super().__init__(name)
        self.loss, self.watch_s, self.settle_s, self.confirm_ticks = (
            loss, watch_s, settle_s, confirm_ticks)
        self.say, self.obj = say, obj
        self._start, self._free = 0.0, 0

    def initialise(self) -> None:
        """Start watching."""
        self._start, self._free = self.context.now, 0

    def update(self) -> Status:
        """SUCCESS, RUNNING while watching, or FAILURE (see the class docstring)."""
        context = self.context
        name = fill(self.obj)
        elapsed = context.now - self._start
        found = find_object(context.opc, name)
        spotted = is_seen(found)
        holder = found.properties.get("holder") if found is not None else None
        held = (isinstance(holder, str) and holder.startswith(context.partner_name + "/")) or (
            found is not None and bool(context.opc.relations(context.partner_name, "holds",
                                                             found.name)))
        if elapsed >= self.settle_s - 1e-9:
            self._free = self._free + 1 if spotted and not held else 0
        if self._free >= self.confirm_ticks and found is not None and found.position:
            p = found.position
            where = tuple(round(float(v), 3) for v in p)
            why = f"the {name} is seen free at {where} m after the release, not in a hand"
            self.feedback_message = why
            if self.say is not None:
                context.say(fill(self.say))
            self.loss.record(context.now, why, (float(p[0]), float(p[1]), float(p[2])))
            return Status.FAILURE
        if elapsed < self.watch_s - 1e-9:
            self.feedback_message = f"watching the {name} after the release"
            return Status.RUNNING
        self.feedback_message = (f"the {name} is in the partner's hand" if held else
                                 f"the {name} is not seen fallen")
        return Status.SUCCESS
