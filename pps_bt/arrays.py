"""Small array helpers shared by the packages."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["readonly"]

_DTYPES: dict[Any, np.dtype[Any]] = {float: np.dtype(float), bool: np.dtype(bool),
                                     int: np.dtype(int)}


def readonly(a: Any, dtype: Any = float) -> np.ndarray:
    """``a`` as a read-only array of ``dtype`` that nobody else can write.

    Values that cross module boundaries (frozen dataclasses) hold their arrays this way, so
    a caller cannot change them behind the owner's back. An array that is already
    read-only all the way down (a read-only array owning its memory, or a view of one:
    e.g. a view of a kernel's output frozen once) is taken as it is; anything else is
    copied.
    """
    wanted = _DTYPES.get(dtype)
    if wanted is None:
        wanted = _DTYPES[dtype] = np.dtype(dtype)
    if type(a) is np.ndarray and not a.flags.writeable and a.dtype is wanted:
        base = a.base
        if type(base) is not np.ndarray or (not base.flags.writeable
                                            and type(base.base) is not np.ndarray):
            return a
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out
