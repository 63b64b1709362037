"""The cost of a path (Eq. 5.3): total distance travelled by one control point."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["path_cost"]


def path_cost(points_m: npt.ArrayLike | Sequence[Sequence[float]]) -> float:
    """Eq. 5.3: :math:`\\sum_{i=0}^{N-2} \\lVert w_i - w_{i+1} \\rVert` over via points.

    Args:
        points_m: via points of one control point, shape (N, 3) [m] (any dimension works:
            a C-space path's joint vectors give its length in [rad]).

    Returns:
        The path length [m]; 0 for fewer than two points.
    """
    pts = np.asarray(points_m, dtype=float)
    if pts.ndim != 2 or len(pts) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
