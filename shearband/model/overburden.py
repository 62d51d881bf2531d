"""The overburden: the confining pressure grows with depth below the moving wall.

The moving wall at ``y = L`` carries the confining pressure ``p_w``; below
it the weight of the grains adds to it (``docs/model.md``, "Overburden")::

    p(y) = p_w [1 + G (L - y)/L],        G = layer.overburden >= 0

Every quantity of the layer stays in units of ``p_w`` and of the wall's
inertial time ``tau_w = a sqrt(rho_G / p_w)``.  A cell at depth is the
paper's material at its own pressure: its rheology sees ``s/P`` (``P =
p(y)/p_w``) and runs on its own inertial time ``tau(y) = tau_w / sqrt(P)``.
With ``R = sqrt(P)`` and the local ``q_loc``, ``S_loc`` (the scaling is
written once, in :func:`shearband.physics.cell.wall_cell`)::

    q(s, chi)   = R q_loc(s/P, chi)          the plastic rate in units of 1/tau_w
    S(s, chi)   = R S_loc(s/P, chi)          the source per tau_w (chihat of q_loc)
    D           = ell^2 |q|                  ell^2 |gamma_dot| in units of a^2/tau_w

and the chain rule gives every derivative: ``d/dchi`` takes the factor
``R``, ``d/ds`` the factor ``R/P``.  With ``G = 0``, ``P = R = 1`` exactly,
so every product and quotient is the uniform model's, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics import cell
from ..physics.arrays import evaluate
from ..physics.params import Parameters
from ..physics.rheology import LocalState
from ..physics.source import SourceTerms
from .grid import Grid

#: Largest overburden ``G`` a case may ask for: ``p`` then grows a thousandfold across the layer
#: (the bulk's yield stress ``s0 (1 + G)`` in units of ``p_w``, the rates by ``sqrt(1 + G) ~ 32``).
MAX_OVERBURDEN = 1e3


@dataclass(frozen=True, eq=False)
class Overburden:
    """``P_i = p(y_i)/p_w`` and ``R_i = sqrt(P_i)`` at the cell centres, and the rheology they scale."""

    gradient: float
    ratio: np.ndarray
    root: np.ndarray

    @classmethod
    def across(cls, grid: Grid, gradient: float = 0.0) -> Overburden:
        """The profile ``P = 1 + G (L - y)/L`` at the centres of ``grid`` (``G = gradient``)."""
        return cls.at_depths(grid.centres, grid.width, gradient)

    @classmethod
    def at_depths(cls, y: np.ndarray, width: float, gradient: float = 0.0) -> Overburden:
        """The profile at the heights ``y`` of a layer ``width`` thick."""
        g = float(gradient)
        if not (np.isfinite(g) and 0.0 <= g <= MAX_OVERBURDEN):
            raise ValueError(f"overburden G must be in [0, {MAX_OVERBURDEN:g}], got {gradient!r}")
        ratio = 1.0 + g * (width - np.asarray(y, dtype=float)) / width
        return cls(g, ratio, np.sqrt(ratio))

    @property
    def uniform(self) -> bool:
        return self.gradient == 0.0

    def local_stress(self, s: np.ndarray | float) -> np.ndarray:
        """``s/P``: the stress each cell's rheology sees, in units of its own pressure."""
        return np.asarray(s, dtype=float) / self.ratio

    def flow(self, s: np.ndarray | float, chi: np.ndarray, p: Parameters, threads: int = 1) -> LocalState:
        """The local rheology of every cell at the wall stress ``s``, in wall units: ``q -> R q``,
        ``dq/dchi -> R dq/dchi``, ``dq/ds -> (R/P) dq/ds``; ``Gamma`` and ``xi`` stay local rates
        (per ``tau(y)``), ``dGamma/ds -> dGamma/ds / P`` (on ``threads`` of numba's threads)."""
        return LocalState.of_rows(evaluate(cell.RHEOLOGY, p, s, chi, (self.ratio, self.root), threads=threads))

    def source(self, s: np.ndarray | float, chi: np.ndarray, p: Parameters, threads: int = 1) -> SourceTerms:
        """The source per ``tau_w``: ``R S_loc(s/P, chi)``, with ``dS/dchi = R S_loc,chi`` and
        ``dS/ds = (R/P) S_loc,s``; ``chihat`` is that of the local rate."""
        return SourceTerms.of_rows(evaluate(cell.SOURCE, p, s, chi, (self.ratio, self.root), threads=threads))

    def capacity(self, chi: np.ndarray, p: Parameters) -> np.ndarray:
        """The most each cell can flow, per ``tau_w``: ``R 2 eps0 C0 Lambda(chi)``."""
        return evaluate(cell.RHEOLOGY, p, 0.0, chi, (self.ratio, self.root))[cell.CAPACITY]
