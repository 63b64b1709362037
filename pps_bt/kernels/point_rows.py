"""The packed form of PPS points, shared by the PPS (which writes it) and control (which reads it).

One row per point, float64, robot root frame::

    [p_root (3) [m], n_root (3) (unit), activation (0, 1], tactile (0/1), link index]

The link index points into a tuple of link names that travels with the rows
(:class:`PointRows`). A control loop hands these rows from the PPS evaluation to the
velocity limit without a Python object per point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["POINT_ROW", "PointRowLayout", "PointRows"]


@dataclass(frozen=True)
class PointRowLayout:
    """Column indices of a packed point row (see the module docstring).

    Attributes:
        p: the first of the three columns of ``p_root`` [m].
        n: the first of the three columns of ``n_root``.
        activation: the column of the activation.
        tactile: the column of the tactile flag (1.0 for a skin super-contact).
        link: the column of the link index.
        width: the number of columns.
    """

    p: int = 0
    n: int = 3
    activation: int = 6
    tactile: int = 7
    link: int = 8
    width: int = 9


POINT_ROW = PointRowLayout()

_F64 = np.dtype(np.float64)
"""The one point-row layout."""


@dataclass(frozen=True)
class PointRows:
    """Points as packed rows (:data:`POINT_ROW`) and the links their last column indexes.

    Attributes:
        rows: (k, 9) float64 rows, read-only.
        links: the link (MuJoCo body / URDF link) names the link column indexes.
    """

    rows: np.ndarray = field(repr=False)
    links: tuple[str, ...]

    def __post_init__(self) -> None:
        rows = self.rows
        if type(self.links) is not tuple:
            object.__setattr__(self, "links", tuple(self.links))
        if (type(rows) is np.ndarray and rows.dtype is _F64 and rows.ndim == 2
                and rows.shape[1] == POINT_ROW.width and not rows.flags.writeable):
            return  # read-only rows of the right form: the PPS's own output
        if not (isinstance(rows, np.ndarray) and rows.dtype == np.float64 and rows.ndim == 2
                and rows.shape[1] == POINT_ROW.width):
            rows = np.asarray(rows, dtype=float)
            if rows.ndim != 2 or rows.shape[1] != POINT_ROW.width:
                raise ValueError(
                    f"point rows must be (k, {POINT_ROW.width}) [p_root (3), n_root (3), "
                    f"activation, tactile, link index], got shape {rows.shape}")
            rows = np.ascontiguousarray(rows)
        if rows.flags.writeable:
            rows = rows.copy()
            rows.setflags(write=False)
        object.__setattr__(self, "rows", rows)

    def __len__(self) -> int:
        return int(self.rows.shape[0])
