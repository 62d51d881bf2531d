"""The layer's ``F`` and ``dF/du`` in numpy, from the reference physics (tests only).

The evaluation :class:`~shearband.model.layer.LayerModel` had besides its
compiled kernel: each cell's rheology and source at its own pressure
(``q = R q_loc(s/P, chi)``, ``S = R S_loc``, ``d/dchi`` times ``R``, ``d/ds``
times ``R/P``; ``docs/model.md``, "Overburden"), the face diffusivities
``ell^2 (|q_i| + |q_{i+1}|)/2`` (or a constant ``D``), their fluxes and
derivatives, and the stress row of the loading, with the model's forcing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shearband.model.bordered import BorderedMatrix
from shearband.model.layer import LayerModel

from . import physics as ref


def flow(model: LayerModel, s: float, chi: np.ndarray) -> ref.LocalState:
    """The local rheology of every cell in wall units."""
    ratio, root = model.pressure.ratio, model.pressure.root
    st = ref.local_state(np.asarray(s, dtype=float) / ratio, chi, model.params)
    return replace(
        st, q=root * st.q, dq_ds=root * st.dq_ds / ratio, dq_dchi=root * st.dq_dchi, dgamma_ds=st.dgamma_ds / ratio
    )


def source_terms(model: LayerModel, s: float, chi: np.ndarray) -> ref.SourceTerms:
    """The source per ``tau_w`` and its derivatives (zero when the model's source is off)."""
    ratio, root = model.pressure.ratio, model.pressure.root
    src = ref.chi_source(np.asarray(s, dtype=float) / ratio, chi, model.params)
    local = flow(model, s, chi)
    if not model.source_on:
        zero = np.zeros_like(chi)
        return ref.SourceTerms(zero, zero, zero, src.chihat, local)
    return ref.SourceTerms(
        value=root * src.value, d_chi=root * src.d_chi, d_s=root * src.d_s / ratio, chihat=src.chihat, local=local
    )


def _face_d(model: LayerModel, aq: np.ndarray) -> np.ndarray:
    if model.diffusivity is not None:
        return np.full(aq.size - 1, model.diffusivity)
    return 0.5 * model.ell**2 * (aq[:-1] + aq[1:])


def rate(model: LayerModel, u: np.ndarray, t: float) -> np.ndarray:
    """``F(u, t)``."""
    return rate_and_jacobian(model, u, t)[0]


def rate_and_jacobian(model: LayerModel, u: np.ndarray, t: float) -> tuple[np.ndarray, BorderedMatrix]:
    """``F(u, t)`` and ``dF/du`` (see :meth:`LayerModel.rate_and_jacobian` for the blocks)."""
    chi, s = u[:-1], float(u[-1])
    n = chi.size
    src = source_terms(model, s, chi)
    st = src.local
    d_face = _face_d(model, np.abs(st.q))
    grad = np.diff(chi)
    flux = d_face * grad
    div = np.zeros_like(chi)
    div[:-1] += flux
    div[1:] -= flux
    inv_dy2 = 1.0 / model.grid.dy**2
    out = np.empty(n + 1)
    out[:-1] = src.value + div * inv_dy2
    out[-1] = model.loading.stress_rate(float(np.mean(st.q)))
    if model.forcing is not None:
        f_chi, f_s = model.forcing(t)
        out[:-1] += f_chi
        out[-1] += f_s
    sign = np.sign(st.q) if model.diffusivity is None else np.zeros(n)
    a = model.ell**2 * sign * st.dq_dchi
    b = model.ell**2 * sign * st.dq_ds
    diag = src.d_chi.copy()
    upper = np.zeros(n)
    lower = np.zeros(n)
    upper[:-1] = (0.5 * a[1:] * grad + d_face) * inv_dy2
    lower[1:] = (d_face - 0.5 * a[:-1] * grad) * inv_dy2
    diag[:-1] += (0.5 * a[:-1] * grad - d_face) * inv_dy2
    diag[1:] += (-0.5 * a[1:] * grad - d_face) * inv_dy2
    face_b = 0.5 * (b[:-1] + b[1:]) * grad * inv_dy2
    column = src.d_s.copy()
    column[:-1] += face_b
    column[1:] -= face_b
    scale = model.loading.scale
    return out, BorderedMatrix(lower, diag, upper, column, -scale * st.dq_dchi / n, -scale * float(np.mean(st.dq_ds)))
