"""The compiler of the per-cell physics: numba's ``njit`` with its disk cache.

:func:`jit` is ``numba.njit`` with the cache in numba's own places
(``NUMBA_CACHE_DIR``, the package's ``__pycache__``, the user's cache
directory); the numba names the package uses are imported here alone.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numba
from numba import config, get_num_threads, prange, set_num_threads

#: numba's own names the package uses, imported here alone.
__all__ = ["config", "get_num_threads", "jit", "prange", "set_num_threads", "source_file"]


def jit(depends: tuple[str, ...] = (), **flags: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**flags)``, cached on disk unless inlined (``depends``: the source files,
    besides the function's own, whose code it is compiled from)."""
    cache = flags.get("inline") != "always"
    return numba.njit(cache=cache, **flags)


def source_file(module: str) -> str:
    """The source file of the imported module ``module`` (for ``depends``)."""
    path = sys.modules[module].__file__
    assert path is not None
    return path
