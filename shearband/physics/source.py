"""The noise-coupling source of the compactivity equation.

The paper's entropy balance ``c_eff chi_dot = Gamma B - A (Gamma + xi + rho)(chi - theta)``
with ``A = B / (chihat - theta)`` and ``B = eps0 Lambda`` (so that the plastic
work ``s q / s0`` sets the rate) gives::

    c0 dchi/dt |_source = eps0 Lambda [Gamma (chihat - chi) - (xi + rho)(chi - theta)] / (chihat - theta)

Its homogeneous fixed point is ``eq:X_ss2``:
``chi_ss = (Gamma chihat + (xi + rho) theta) / (Gamma + xi + rho)``.

Written with ``w = 1/chihat`` (``docs/model.md``, "Past q0")::

    S = eps0 Lambda [Gamma (1 - chi w) - (xi + rho)(chi - theta) w] / (1 - theta w)

which is the same where chihat is finite and stays finite as ``q -> q0``,
where ``w -> 0`` and ``S -> eps0 Lambda Gamma`` (pure disordering).  A cell
at or past q0 has no steady state: ``w = 0`` there, so ``S`` is continuous
at q0.  Its derivatives have a finite jump there: ``dw/dln q`` tends to
``-1/A`` from below and is 0 above (see
:func:`~shearband.physics.vft.reciprocal_chihat_flow`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Parameters
from .rheology import LocalRate, LocalState, local_rate, local_state
from .vft import reciprocal_chihat_flow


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


def steady_balance(gamma, chihat_value, xi, chi, p: Parameters):
    """The bracket ``Gamma (chihat - chi) - (xi + rho)(chi - theta)`` of the source."""
    return gamma * (chihat_value - chi) - (xi + p.rho) * (chi - p.theta)


def _fraction(
    gamma: np.ndarray, xi: np.ndarray, chi: np.ndarray, w: np.ndarray, p: Parameters
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``xi + rho``, ``N = Gamma (1 - chi w) - (xi + rho)(chi - theta) w`` and ``D = 1 - theta w``."""
    noise = xi + p.rho
    num = gamma * (1.0 - chi * w) - noise * (chi - p.theta) * w
    return noise, num, 1.0 - p.theta * w


def source_value(s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> tuple[np.ndarray, LocalRate]:
    """The source ``S = eps0 Lambda N / D`` alone (the numbers of :func:`chi_source`, without
    its derivatives) and the local values it came from."""
    chi = np.asarray(chi, dtype=float)
    st = local_rate(s, chi, p)
    w, _ = reciprocal_chihat_flow(st.q, p)
    _, num, den = _fraction(st.gamma, st.xi, chi, w, p)
    return p.eps0 * st.lam * num / den, st


def chi_source(s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> SourceTerms:
    """Evaluate the source and its partial derivatives in chi and s, at any rate.

    With ``N = Gamma (1 - chi w) - (xi + rho)(chi - theta) w`` and
    ``D = 1 - theta w``::

        S      = eps0 Lambda N / D
        dS/dx  = eps0 [Lambda_x N / D + Lambda (N_x D - N D_x) / D^2],     D_x = -theta w_x
        N_x    = Gamma_x [1 - chi w - xi' (chi - theta) w]
                 - [Gamma chi + (xi + rho)(chi - theta)] w_x
                 - [x == chi] (Gamma + xi + rho) w
        w_x    = (dw / d ln q) q_x / q
    """
    chi = np.asarray(chi, dtype=float)
    st = local_state(s, chi, p)
    w, dw_dlnq = reciprocal_chihat_flow(st.q, p)
    safe_q = np.where(st.q != 0.0, st.q, 1.0)
    dw_dq = np.where(st.q != 0.0, dw_dlnq / safe_q, 0.0)
    dw_dchi = dw_dq * st.dq_dchi
    dw_ds = dw_dq * st.dq_ds
    noise, num, den = _fraction(st.gamma, st.xi, chi, w, p)
    rate = p.eps0 * st.lam
    value = rate * num / den
    dgamma_factor = 1.0 - chi * w - st.dxi_dgamma * (chi - p.theta) * w
    dw_factor = st.gamma * chi + noise * (chi - p.theta)
    dnum_dchi = st.dgamma_dchi * dgamma_factor - dw_factor * dw_dchi - (st.gamma + noise) * w
    dnum_ds = st.dgamma_ds * dgamma_factor - dw_factor * dw_ds
    d_chi = p.eps0 * st.lam / chi**2 * num / den + rate * (dnum_dchi * den + num * p.theta * dw_dchi) / den**2
    d_s = rate * (dnum_ds * den + num * p.theta * dw_ds) / den**2
    with np.errstate(divide="ignore"):
        ch = 1.0 / w
    return SourceTerms(value=value, d_chi=d_chi, d_s=d_s, chihat=ch, local=st)
