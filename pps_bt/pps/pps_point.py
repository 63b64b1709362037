"""The value PPS hands to the controller: one (P_C, n_C, a) point per body part.

Thesis §3.2.4: the distributed activations of a body part are summarised as a control
point on the skin, the direction it is threatened from (the outward normal) and how much.
The controller turns each into joint-velocity bounds (Eq. 3.4); tactile super-contacts
come in the same form with ``tactile=True`` (their gain is larger, Eq. 4.4).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from pps_bt.kernels.point_rows import POINT_ROW, PointRows
from pps_bt.pps.errors import PPSError
from pps_bt.robot import BodyPart, Side
from pps_bt.robot.skin import BODY_PARTS

__all__ = ["PPSPoint", "PPSPointError", "PPSPoints"]

_UNIT_TOL = 1e-6


class PPSPointError(PPSError, ValueError):
    """A PPS point was built with a bad side, part, position, normal or activation."""


@dataclass(frozen=True, eq=False)
class PPSPoint:
    """A threatened point of one body part.

    Attributes:
        side: ``"right"`` or ``"left"`` arm.
        part: the body part (``"hand"``, ``"forearm"``, ``"fingertips"``, ``"hand_back"``).
        link: moving link that carries the taxels (``"r_hand"``, ``"r_forearm"``, ...);
            the controller's Jacobian is taken at ``p_root`` on this link.
        p_root: (3,) point on the skin in the robot root frame [m] (activation-weighted
            mean of the active taxels' positions).
        n_root: (3,) unit outward skin normal there, robot root frame: the direction the
            threat comes from; avoidance moves the point along ``-n_root``.
        activation: in [0, 1]: probability of contact (visual) or normalised pressure
            (tactile).
        tactile: True for a super-contact from skin pressure, False for visual PPS.
    """

    side: Side
    part: BodyPart
    link: str
    p_root: np.ndarray
    n_root: np.ndarray
    activation: float
    tactile: bool

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise PPSPointError(f"side must be 'right' or 'left', got {self.side!r}")
        if self.part not in BODY_PARTS:
            raise PPSPointError(f"part must be one of {list(BODY_PARTS)}, got {self.part!r}")
        if not isinstance(self.link, str) or not self.link:
            raise PPSPointError(f"link must name a moving link, got {self.link!r}")
        p = np.array(self.p_root, dtype=float)
        n = np.array(self.n_root, dtype=float)
        finite = bool(np.isfinite(p).all() and np.isfinite(n).all())
        if p.shape != (3,) or n.shape != (3,) or not finite:
            raise PPSPointError(f"p_root and n_root must be finite (3,) vectors, got {p} and {n}")
        norm = math.sqrt(float(n @ n))
        if abs(norm - 1.0) > _UNIT_TOL:
            raise PPSPointError(f"n_root must be a unit vector, its norm is {norm:.6f}")
        a = float(self.activation)
        if not 0.0 <= a <= 1.0:
            raise PPSPointError(f"activation must lie in [0, 1], got {self.activation}")
        p.setflags(write=False)
        n.setflags(write=False)
        object.__setattr__(self, "p_root", p)
        object.__setattr__(self, "n_root", n)
        object.__setattr__(self, "activation", a)
        object.__setattr__(self, "tactile", bool(self.tactile))

    def _key(self) -> tuple[object, ...]:
        return (self.side, self.part, self.link, tuple(self.p_root.tolist()),
                tuple(self.n_root.tolist()), self.activation, self.tactile)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PPSPoint):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


def trusted_point(side: Side, part: BodyPart, link: str, p_root: np.ndarray, n_root: np.ndarray,
                  activation: float, tactile: bool) -> PPSPoint:
    """A :class:`PPSPoint` from values the PPS package computed itself, unchecked.

    The evaluator builds up to four points every period from arrays it has just made
    finite, unit and in range; re-validating them would cost more than the aggregation.
    ``p_root`` and ``n_root`` must be read-only (3,) float arrays. Everyone else uses the
    validating constructor.
    """
    point = object.__new__(PPSPoint)
    point.__dict__.update(side=side, part=part, link=link, p_root=p_root, n_root=n_root,
                          activation=activation, tactile=tactile)
    return point


class PPSPoints(Sequence[PPSPoint]):
    """Points of one PPS evaluation, packed in one array (a read-only sequence of
    :class:`PPSPoint`).

    What :meth:`PeripersonalSpace.evaluate_frames_points` returns: the visual points and
    the tactile super-contacts of one evaluation as rows of one float array, so a control
    loop can hand them on without a Python object per point (the controller's
    :class:`~pps_bt.control.pps_limit.PPSLimit` reads :attr:`point_rows`). Indexing or
    iterating gives the :class:`PPSPoint` values (built on first use, then kept); they
    compare equal to the points
    :meth:`PeripersonalSpace.evaluate_frames` and
    :meth:`PeripersonalSpace.tactile_points_skin` give.

    Args:
        rows: (k, 9) read-only float64 rows ``[p_root (3) [m], n_root (3), activation,
            tactile (0/1), body-part index]``, root frame, values the PPS computed itself
            (finite, unit normals, activation in (0, 1]); not checked here.
        parts: the body parts ``(side, part)`` the last column indexes
            (:attr:`SkinLayout.parts`).
        part_links: the link of each body part (:attr:`SkinLayout.part_links`).
    """

    __slots__ = ("_rows", "_parts", "_part_links", "_points", "_packed")

    def __init__(self, rows: np.ndarray, parts: tuple[tuple[Side, BodyPart], ...],
                 part_links: tuple[str, ...]) -> None:
        self._rows = rows
        self._parts = parts
        self._part_links = part_links
        self._points: tuple[PPSPoint, ...] | None = None
        self._packed: PointRows | None = None

    @property
    def point_rows(self) -> PointRows:
        """The packed rows (:data:`~pps_bt.kernels.point_rows.POINT_ROW`); the link column
        indexes the body parts' links."""
        rows = self._packed
        if rows is None:
            rows = self._packed = PointRows(self._rows, self._part_links)
        return rows

    def as_tuple(self) -> tuple[PPSPoint, ...]:
        """The points as :class:`PPSPoint` values (built once)."""
        points = self._points
        if points is None:
            rows, out = self._rows, []
            values = rows.tolist()
            for i, r in enumerate(values):
                k = int(r[POINT_ROW.link])
                side, part = self._parts[k]
                out.append(trusted_point(side, part, self._part_links[k], rows[i, 0:3],
                                         rows[i, 3:6], r[6], r[7] != 0.0))
            points = self._points = tuple(out)
        return points

    def __len__(self) -> int:
        return int(self._rows.shape[0])

    def __bool__(self) -> bool:
        return bool(self._rows.shape[0] > 0)

    @overload
    def __getitem__(self, index: int) -> PPSPoint: ...
    @overload
    def __getitem__(self, index: slice) -> tuple[PPSPoint, ...]: ...

    def __getitem__(self, index: int | slice) -> PPSPoint | tuple[PPSPoint, ...]:
        return self.as_tuple()[index]

    def __iter__(self) -> Iterator[PPSPoint]:
        return iter(self.as_tuple())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, PPSPoints):
            return self.as_tuple() == other.as_tuple()
        if isinstance(other, tuple | list):
            return self.as_tuple() == tuple(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.as_tuple())

    def __repr__(self) -> str:
        return f"PPSPoints({list(self.as_tuple())!r})"
