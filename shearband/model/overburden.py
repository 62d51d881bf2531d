"""The overburden: the confining pressure grows with depth below the moving wall.

The moving wall at ``y = L`` carries the confining pressure ``p_w``; below
it the weight of the grains adds to it (``docs/model.md``, "Overburden")::

    p(y) = p_w [1 + G (L - y)/L],        G = layer.overburden >= 0

Every quantity of the layer stays in units of ``p_w`` and of the wall's
inertial time ``tau_w = a sqrt(rho_G / p_w)``.  A cell at depth is the
paper's material at its own pressure: its rheology sees ``s/P`` (``P =
p(y)/p_w``) and runs on its own inertial time ``tau(y) = tau_w / sqrt(P)``.
With ``R = sqrt(P)`` and the local functions ``q_loc``, ``S_loc`` of
:mod:`shearband.physics.rheology` and :mod:`shearband.physics.source`::

    q(s, chi)   = R q_loc(s/P, chi)          the plastic rate in units of 1/tau_w
    S(s, chi)   = R S_loc(s/P, chi)          the source per tau_w (chihat of q_loc)
    D           = ell^2 |q|                  ell^2 |gamma_dot| in units of a^2/tau_w

and the chain rule gives every derivative: ``d/dchi`` takes the factor
``R``, ``d/ds`` the factor ``R/P``.  With ``G = 0``, ``P = R = 1`` exactly,
so every product and quotient is the uniform model's, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..physics.params import Parameters
from ..physics.rheology import LocalState, local_state, max_plastic_rate
from ..physics.source import SourceTerms, chi_source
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

    def to_wall(self, st: LocalState) -> LocalState:
        """A local state in wall units: ``q`` and its derivatives per ``tau_w`` and per ``s/p_w``.

        ``q -> R q``, ``dq/dchi -> R dq/dchi``, ``dq/ds -> (R/P) dq/ds``; ``Gamma`` and ``xi``
        stay local rates (per ``tau(y)``), ``dGamma/ds -> dGamma/ds / P``.
        """
        r, p = self.root, self.ratio
        return replace(st, q=r * st.q, dq_ds=r * st.dq_ds / p, dq_dchi=r * st.dq_dchi, dgamma_ds=st.dgamma_ds / p)

    def flow(self, s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> LocalState:
        """The local rheology of every cell at the wall stress ``s``, in wall units (:meth:`to_wall`)."""
        return self.to_wall(local_state(self.local_stress(s), chi, p))

    def source(self, s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> SourceTerms:
        """The source per ``tau_w``: ``R S_loc(s/P, chi)``, with ``dS/dchi = R S_loc,chi`` and
        ``dS/ds = (R/P) S_loc,s``; ``chihat`` is that of the local rate."""
        src = chi_source(self.local_stress(s), chi, p)
        r = self.root
        return SourceTerms(
            value=r * src.value,
            d_chi=r * src.d_chi,
            d_s=r * src.d_s / self.ratio,
            chihat=src.chihat,
            local=self.to_wall(src.local),
        )

    def capacity(self, chi: np.ndarray, p: Parameters) -> np.ndarray:
        """The most each cell can flow, per ``tau_w``: ``R 2 eps0 C0 Lambda(chi)``."""
        return self.root * max_plastic_rate(chi, p)
