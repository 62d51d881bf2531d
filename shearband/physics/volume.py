"""Volume of the packing as a function of compactivity (``eq:V4``), over arrays.

::

    V/V0   = 1 - eta_eq(chi)^2 eps_a + eps1 (chi - chihat0)        eq:V4
    eta_eq = tanh(2 eta_eq eps_a / (epsZ chi))                     eq:eta_eq

``eta_eq`` is the misalignment bias of angular grains: nonzero below
``chi_c = 2 eps_a / epsZ``, zero above.  Glass beads have no misalignment
term (``Parameters.misalignment`` is False).  Written once, in
:func:`shearband.physics.cell.misalignment` and :func:`~shearband.physics.cell.volume`.
"""

from __future__ import annotations

import numpy as np

from . import cell
from .arrays import evaluate
from .params import Parameters


def misalignment_bias(chi: np.ndarray | float, p: Parameters) -> np.ndarray:
    """The non-negative root of ``eta = tanh(k eta)``, ``k = chi_c / chi`` (``eq:eta_eq``): Newton
    from eta = 1, decreasing monotonically to the root; 0 for k <= 1 (chi >= chi_c)."""
    return evaluate(cell.VOLUME, p, b=chi)[cell.VOLUME_ETA]


def volume(chi: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``V/V0`` of ``eq:V4`` (without the eta term when ``p.misalignment`` is False)."""
    return evaluate(cell.VOLUME, p, b=chi)[cell.VOLUME_V]


def scalar_volume(chi: float, p: Parameters) -> float:
    """:func:`volume` of one compactivity, as a float."""
    return float(volume(chi, p))
