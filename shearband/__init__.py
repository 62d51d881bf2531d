"""shearband: shear localization in granular fault gouge.

A 1D layer 0 <= y <= L evolves the compactivity chi(y, t) of the STZ theory
under a wall moving at an imposed velocity; the homogeneous (0D) steady state
of Lieou et al. (PRE 90, 032204, 2014) is its uniform limit.

The Python interface (``docs/api.md``): :func:`load_case`, :func:`run_case`
(in memory or into a run directory), :func:`load_sweep`, :func:`run_sweep`,
:func:`steady_state`.  The subpackages, bottom up: ``physics``, ``model``,
``solvers``, ``case`` (input), ``io`` (output), ``run``, ``sweep``.
"""

from __future__ import annotations

from typing import Any

from ._public import API
from ._version import __version__

__all__ = ["__version__", *API]


def __getattr__(name: str) -> Any:
    if name in API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'shearband' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(API))
