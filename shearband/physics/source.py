"""The noise-coupling source of the compactivity equation.

The paper's entropy balance ``c_eff chi_dot = Gamma B - A (Gamma + xi + rho)(chi - theta)``
with ``A = B / (chihat - theta)`` and ``B = eps0 Lambda`` (so that the plastic
work ``s q / s0`` sets the rate) gives::

    c0 dchi/dt |_source = eps0 Lambda [Gamma (chihat - chi) - (xi + rho)(chi - theta)] / (chihat - theta)

Its homogeneous fixed point is ``eq:X_ss2``:
``chi_ss = (Gamma chihat + (xi + rho) theta) / (Gamma + xi + rho)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Parameters
from .rheology import LocalState, local_state
from .vft import chihat_flow


@dataclass(frozen=True)
class SourceTerms:
    """The source, its derivatives, and the local state it came from."""

    value: np.ndarray
    d_chi: np.ndarray
    d_s: np.ndarray
    chihat: np.ndarray
    local: LocalState


def steady_balance(gamma, chihat_value, xi, chi, p: Parameters):
    """The bracket ``Gamma (chihat - chi) - (xi + rho)(chi - theta)`` of the source."""
    return gamma * (chihat_value - chi) - (xi + p.rho) * (chi - p.theta)


def chi_source(s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> SourceTerms:
    """Evaluate the source and its partial derivatives in chi and s.

    With ``N = Gamma (chihat - chi) - (xi + rho)(chi - theta)`` and
    ``D = chihat - theta``::

        S      = eps0 Lambda N / D
        dS/dx  = eps0 [Lambda_x N / D + Lambda (N_x D - N chihat_x) / D^2]
        N_x    = Gamma_x (chihat - chi) + Gamma chihat_x - xi' Gamma_x (chi - theta)
                 - [x == chi] (Gamma + xi + rho)
        chihat_x = (d chihat / d ln q) q_x / q
    """
    chi = np.asarray(chi, dtype=float)
    st = local_state(s, chi, p)
    ch, dch_dlnq = chihat_flow(st.q, p)
    aq = np.abs(st.q)
    safe_q = np.where(aq > 0.0, st.q, 1.0)
    dch_dq = np.where(aq > 0.0, dch_dlnq / safe_q, 0.0)
    dch_dchi = dch_dq * st.dq_dchi
    dch_ds = dch_dq * st.dq_ds
    num = steady_balance(st.gamma, ch, st.xi, chi, p)
    den = ch - p.theta
    rate = p.eps0 * st.lam
    value = rate * num / den
    dnum_dchi = (
        st.dgamma_dchi * (ch - chi)
        + st.gamma * dch_dchi
        - st.dxi_dgamma * st.dgamma_dchi * (chi - p.theta)
        - (st.gamma + st.xi + p.rho)
    )
    dnum_ds = (
        st.dgamma_ds * (ch - chi)
        + st.gamma * dch_ds
        - st.dxi_dgamma * st.dgamma_ds * (chi - p.theta)
    )
    d_chi = p.eps0 * st.lam / chi**2 * num / den + rate * (dnum_dchi * den - num * dch_dchi) / den**2
    d_s = rate * (dnum_ds * den - num * dch_ds) / den**2
    return SourceTerms(value=value, d_chi=d_chi, d_s=d_s, chihat=ch, local=st)
