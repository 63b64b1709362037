"""Small array helpers shared by the packages."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["readonly"]


def readonly(a: Any, dtype: Any = float) -> np.ndarray:
    """A read-only copy of ``a`` as an array of ``dtype``.

    Values that cross module boundaries (frozen dataclasses) hold their arrays this way, so
    a caller cannot change them behind the owner's back.
    """
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out
