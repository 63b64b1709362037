"""One way to compile a kernel: ``numba.njit`` for fixed signatures, cached on disk.

Every compiled loop of pps-bt goes through :func:`compile_kernel`. Kernels are compiled
for fixed argument types when their module is imported, so no control period pays JIT
time and a call with other types raises ``TypeError`` instead of compiling again.
Compiled code is cached under ``$PPS_BT_CACHE/numba`` or ``~/.cache/pps-bt/numba``
(unless ``NUMBA_CACHE_DIR`` is set); when no cache directory is writable or the cache
cannot be read or written, the kernel is compiled without it (seconds at start-up,
nothing else changes). :func:`cache_dir` says where the cache is, if anywhere.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numba
from numba import types

__all__ = ["F1", "F2", "F3", "I1", "W1", "W2", "B2", "cache_dir", "compile_kernel", "helper",
           "project_cache_dir"]

F1 = types.Array(types.float64, 1, "C", readonly=True)
"""A 1-D float64 argument (read-only types accept writeable arrays too)."""
F2 = types.Array(types.float64, 2, "C", readonly=True)
F3 = types.Array(types.float64, 3, "C", readonly=True)
I1 = types.Array(types.int64, 1, "C", readonly=True)
W1 = types.Array(types.float64, 1, "C")
"""A 1-D float64 argument the kernel writes into."""
W2 = types.Array(types.float64, 2, "C")
B2 = types.Array(types.boolean, 2, "C")

_UNCACHED: list[str] = []
_CACHED_IN: list[str] = []


def project_cache_dir() -> Path | None:
    """Writable directory for compiled code, ``$PPS_BT_CACHE/numba`` or
    ``~/.cache/pps-bt/numba``; ``None`` if it cannot be created or written."""
    root = os.environ.get("PPS_BT_CACHE") or str(Path.home() / ".cache" / "pps-bt")
    path = Path(root) / "numba"
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return None
    return path


_CACHE_PATH = project_cache_dir()


@contextlib.contextmanager
def _numba_cache_dir(path: Path | None) -> Iterator[None]:
    """Point numba's cache at ``path`` while a kernel is decorated (numba fixes a
    function's cache location then), unless the user set ``NUMBA_CACHE_DIR``."""
    config: Any = numba.config
    if path is None or config.CACHE_DIR:
        yield
        return
    previous = config.CACHE_DIR
    config.CACHE_DIR = str(path)
    try:
        yield
    finally:
        config.CACHE_DIR = previous


def compile_kernel(py_func: Callable[..., Any], signatures: list[tuple[Any, ...]] | None = None
                   ) -> Any:
    """``numba.njit(py_func)`` for ``signatures`` (compiled now), cached on disk when it can.

    Args:
        py_func: the plain-Python loop (it stays callable as the readable reference).
        signatures: argument types to compile for now; None for a helper that is only
            called from other kernels (compiled lazily, inlined into its callers).

    Returns:
        The numba dispatcher.
    """
    try:
        with _numba_cache_dir(_CACHE_PATH):
            fn = (numba.njit(signatures, cache=True, fastmath=False)(py_func) if signatures
                  else numba.njit(cache=True, fastmath=False)(py_func))
        path = getattr(getattr(fn, "_cache", None), "_cache_path", None)
        if path:
            _CACHED_IN.append(str(path))
        return fn
    except Exception:  # noqa: BLE001 - any cache failure: the same compile, uncached
        _UNCACHED.append(py_func.__qualname__)
        return (numba.njit(signatures, cache=False, fastmath=False)(py_func) if signatures
                else numba.njit(cache=False, fastmath=False)(py_func))


def helper(py_func: Callable[..., Any]) -> Any:
    """Decorator for a loop only other kernels call (compiled into them); called from
    Python, e.g. by a test, it compiles once and is cached like the kernels."""
    return compile_kernel(py_func)


def cache_dir() -> str | None:
    """Directory the compiled kernels are cached in; ``None`` if one of them is not cached."""
    if _UNCACHED or not _CACHED_IN:
        return None
    return _CACHED_IN[-1]
