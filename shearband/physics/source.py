"""The noise-coupling source of the compactivity equation, over arrays.

The paper's entropy balance ``c_eff chi_dot = Gamma B - A (Gamma + xi + rho)(chi - theta)``
with ``A = B / (chihat - theta)`` and ``B = eps0 Lambda`` gives, written with
``w = 1/chihat`` (``docs/model.md``, "Past q0")::

    S = eps0 Lambda [Gamma (1 - chi w) - (xi + rho)(chi - theta) w] / (1 - theta w)

whose homogeneous fixed point is ``eq:X_ss2``.  It stays finite as ``q -> q0``
(``w -> 0``, ``S -> eps0 Lambda Gamma``); a cell at or past q0 has no steady
state (``w = 0``).  Written once, with its derivatives, in
:func:`shearband.physics.cell.source` (compiled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import cell
from .arrays import evaluate
from .params import Parameters
from .rheology import LocalState


@dataclass(frozen=True)
class SourceTerms:
    """The source, its derivatives, and the local state it came from.

    ``chihat`` is ``1/w``: ``inf`` in cells at or past q0.
    """

    value: np.ndarray
    d_chi: np.ndarray
    d_s: np.ndarray
    chihat: np.ndarray
    local: LocalState

    @classmethod
    def of_rows(cls, rows: np.ndarray) -> SourceTerms:
        """The terms from the rows of :data:`~shearband.physics.cell.SOURCE`."""
        with np.errstate(divide="ignore"):
            chihat = 1.0 / rows[cell.W]
        return cls(
            value=rows[cell.VALUE],
            d_chi=rows[cell.D_CHI],
            d_s=rows[cell.D_S],
            chihat=chihat,
            local=LocalState.of_rows(rows),
        )


def chi_source(s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> SourceTerms:
    """The source and its partial derivatives in chi and s at ``(s, chi)``, at any rate."""
    return SourceTerms.of_rows(evaluate(cell.SOURCE, p, s, chi))
