"""The 1D layer: finite-volume semi-discretization of chi(y, t) and s(t).

Unknowns ``u = [chi_0, ..., chi_{N-1}, s]`` on N cells of width
``dy = L/N`` (cell centres ``y_i = (i + 1/2) dy``).  The system is written
as ``M du/dt = F(u, t)`` with a diagonal mass ``M``::

    c0 dchi_i/dt = S(s, chi_i)                                       (source, see shearband.source)
                   + [D_{i+1/2} (chi_{i+1} - chi_i) - D_{i-1/2} (chi_i - chi_{i-1})] / dy^2
    ds/dt        = mu (q_b - <q>)                                    (elastic loading)
    0            = q_b - <q>                                         (rigid loading, M_ss = 0)

with ``<q>`` the layer average of ``q(s, chi_i)``.  Face diffusivities are
the arithmetic mean of the neighbouring cells' ``ell^2 |q|``::

    D_{i+1/2} = ell^2 (|q_i| + |q_{i+1}|) / 2,      D_{-1/2} = D_{N-1/2} = 0 (no-flux walls).

Where nothing flows nothing diffuses, so a band edge stays sharp.  The
Jacobian ``dF/du`` is tridiagonal in chi plus a dense column (d/ds) and a
dense row (the stress equation): see :class:`BorderedMatrix`.

An optional ``forcing(t) -> (f_chi, f_s)`` is added to ``F``; it is how the
method of manufactured solutions makes a chosen field exact.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .bordered import BorderedMatrix
from ..errors import StepFailed
from ..physics.params import Parameters
from ..physics.rheology import local_state, max_plastic_rate
from ..physics.source import SourceTerms, chi_source
from ..physics.volume import misalignment_bias, volume

Forcing = Callable[[float], tuple[np.ndarray, float]]


@dataclass(frozen=True)
class Grid:
    """N equal cells on 0 <= y <= L."""

    width: float
    cells: int

    @property
    def dy(self) -> float:
        return self.width / self.cells

    @property
    def centres(self) -> np.ndarray:
        return (np.arange(self.cells) + 0.5) * self.dy

    @property
    def faces(self) -> np.ndarray:
        return np.linspace(0.0, self.width, self.cells + 1)


class LayerModel:
    """Rate ``F(u, t)``, Jacobian and mass of the layer (no time stepping here).

    Parameters
    ----------
    params : Parameters
    grid : Grid
    q_b : float
        Nominal imposed rate.
    mode : "elastic" or "rigid"
    mu : float
        Shear modulus over pressure (elastic loading).
    c0, ell : float
        Heat capacity of chi and the diffusion length (grain diameters).
    forcing : callable, optional
        Manufactured source added to ``F``.
    source : bool
        Include the noise-coupling source (off only to study transport alone).
    diffusivity : float, optional
        A constant ``D`` in place of ``ell^2 |q|`` (for checks against the
        analytic solutions of linear diffusion).
    """

    def __init__(
        self,
        params: Parameters,
        grid: Grid,
        q_b: float,
        mode: str = "elastic",
        mu: float = 300.0,
        c0: float = 1.0,
        ell: float = 1.0,
        forcing: Forcing | None = None,
        source: bool = True,
        diffusivity: float | None = None,
    ):
        if mode not in ("elastic", "rigid"):
            raise ValueError(f"unknown loading mode {mode!r}")
        self.params = params
        self.grid = grid
        self.q_b = float(q_b)
        self.mode = mode
        self.mu = float(mu)
        self.c0 = float(c0)
        self.ell = float(ell)
        self.forcing = forcing
        self.source_on = source
        self.diffusivity = diffusivity
        n = grid.cells
        self.mass = np.full(n + 1, self.c0)
        self.mass[n] = 1.0 if mode == "elastic" else 0.0
        #: rows with a time derivative (the rigid stress row is algebraic)
        self.differential = self.mass > 0.0
        self.rate_evaluations = 0
        self.jacobian_evaluations = 0

    @property
    def size(self) -> int:
        return self.grid.cells + 1

    def split(self, u: np.ndarray) -> tuple[np.ndarray, float]:
        return u[:-1], float(u[-1])

    def check(self, u: np.ndarray) -> None:
        """Raise :class:`StepFailed` if ``u`` is not a physical state."""
        if not np.all(np.isfinite(u)):
            raise StepFailed("non-finite values")
        if np.any(u[:-1] <= 0.0):
            raise StepFailed("compactivity left chi > 0")
        if self.mode == "rigid":
            self.rigid_capacity(u[:-1])

    def rigid_capacity(self, chi: np.ndarray, target: float | None = None) -> float:
        """The largest ``<q>`` any stress gives, ``2 eps0 C0 <Lambda>``; StepFailed if <= the target."""
        target = self.q_b if target is None else target
        q_cap = float(np.mean(max_plastic_rate(chi, self.params)))
        if target >= q_cap:
            raise StepFailed(
                f"rigid loading cannot carry q_b = {target:.4g}: the layer's rate saturates at {q_cap:.4g}"
            )
        return q_cap

    # -- the pieces of F ---------------------------------------------------
    def source_terms(self, s: float, chi: np.ndarray) -> SourceTerms:
        """The noise-coupling source and its derivatives (zero when ``source`` is off)."""
        src = chi_source(s, chi, self.params)
        if self.source_on:
            return src
        zero = np.zeros_like(chi)
        return SourceTerms(zero, zero, zero, src.chihat, src.local)

    def face_diffusivity(self, aq: np.ndarray) -> np.ndarray:
        """``D`` on the N-1 interior faces: the mean of the neighbours' ``ell^2 |q|``."""
        if self.diffusivity is not None:
            return np.full(aq.size - 1, self.diffusivity)
        return 0.5 * self.ell**2 * (aq[:-1] + aq[1:])

    def _diffusion(self, chi: np.ndarray, aq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Face diffusivities, face differences, and the divergence per cell."""
        inv_dy2 = 1.0 / self.grid.dy**2
        d_face = self.face_diffusivity(aq)
        grad = np.diff(chi)
        flux = d_face * grad
        div = np.zeros_like(chi)
        div[:-1] += flux
        div[1:] -= flux
        return d_face, grad, div * inv_dy2

    def rate(self, u: np.ndarray, t: float) -> np.ndarray:
        """``F(u, t)``: the right-hand side of ``M du/dt = F``."""
        self.rate_evaluations += 1
        chi, s = self.split(u)
        src = self.source_terms(s, chi)
        _, _, div = self._diffusion(chi, np.abs(src.local.q))
        out = np.empty(self.size)
        out[:-1] = src.value + div
        out[-1] = self._stress_rate(src.local.q)
        if self.forcing is not None:
            f_chi, f_s = self.forcing(t)
            out[:-1] += f_chi
            out[-1] += f_s
        return out

    def _stress_rate(self, q: np.ndarray) -> float:
        gap = self.q_b - float(np.mean(q))
        return self.mu * gap if self.mode == "elastic" else gap

    def rate_and_jacobian(self, u: np.ndarray, t: float) -> tuple[np.ndarray, BorderedMatrix]:
        """``F(u, t)`` and ``dF/du`` as a :class:`BorderedMatrix`.

        With ``a_i = ell^2 sign(q_i) dq_i/dchi_i``, ``b_i = ell^2 sign(q_i) dq_i/ds``
        and ``g_{i+1/2} = chi_{i+1} - chi_i``::

            dDiv_i/dchi_{i+1} = (a_{i+1} g_{i+1/2} / 2 + D_{i+1/2}) / dy^2
            dDiv_i/dchi_{i-1} = (D_{i-1/2} - a_{i-1} g_{i-1/2} / 2) / dy^2
            dDiv_i/dchi_i     = (a_i (g_{i+1/2} - g_{i-1/2}) / 2 - D_{i+1/2} - D_{i-1/2}) / dy^2
            dDiv_i/ds         = ((b_i + b_{i+1}) g_{i+1/2} - (b_{i-1} + b_i) g_{i-1/2}) / (2 dy^2)
        """
        self.rate_evaluations += 1
        self.jacobian_evaluations += 1
        chi, s = self.split(u)
        n = chi.size
        src = self.source_terms(s, chi)
        st = src.local
        aq = np.abs(st.q)
        d_face, grad, div = self._diffusion(chi, aq)
        sign = np.sign(st.q) if self.diffusivity is None else np.zeros(n)
        inv_dy2 = 1.0 / self.grid.dy**2
        a = self.ell**2 * sign * st.dq_dchi
        b = self.ell**2 * sign * st.dq_ds

        diag = src.d_chi.copy()
        upper = np.zeros(n)  # upper[i] = dF_i/dchi_{i+1}
        lower = np.zeros(n)  # lower[i] = dF_i/dchi_{i-1}
        upper[:-1] = (0.5 * a[1:] * grad + d_face) * inv_dy2
        lower[1:] = (d_face - 0.5 * a[:-1] * grad) * inv_dy2
        diag[:-1] += (0.5 * a[:-1] * grad - d_face) * inv_dy2
        diag[1:] += (-0.5 * a[1:] * grad - d_face) * inv_dy2
        face_b = 0.5 * (b[:-1] + b[1:]) * grad * inv_dy2
        column = src.d_s.copy()
        column[:-1] += face_b
        column[1:] -= face_b

        scale = self.mu if self.mode == "elastic" else 1.0
        row = -scale * st.dq_dchi / n
        corner = -scale * float(np.mean(st.dq_ds))

        out = np.empty(self.size)
        out[:-1] = src.value + div
        out[-1] = self._stress_rate(st.q)
        if self.forcing is not None:
            f_chi, f_s = self.forcing(t)
            out[:-1] += f_chi
            out[-1] += f_s
        return out, BorderedMatrix(lower, diag, upper, column, row, corner)

    # -- rigid loading: the stress that carries q_b -------------------------
    def carried_stress(self, chi: np.ndarray, s_guess: float, target: float | None = None) -> float:
        """Solve ``<q(s, chi)> = target`` (default q_b) for s (rigid loading).

        ``<q>`` rises monotonically with s; safeguarded Newton inside a
        bracket, to a few ulps.  Raises :class:`StepFailed` when no stress
        can carry the target: ``<q>`` saturates at ``2 eps0 C0 <Lambda>``.
        """
        p = self.params
        target = self.q_b if target is None else target
        self.rigid_capacity(chi, target)
        lo, hi = 0.0, max(4.0 * p.s0, 2.0 * abs(s_guess))
        while float(np.mean(local_state(hi, chi, p).q)) < target:
            lo, hi = hi, 2.0 * hi
        s = s_guess if lo < s_guess < hi else 0.5 * (lo + hi)
        for _ in range(200):
            st = local_state(s, chi, p)
            f = float(np.mean(st.q)) - target
            if f == 0.0:
                return s
            if f < 0.0:
                lo = s
            else:
                hi = s
            slope = float(np.mean(st.dq_ds))
            s_new = s - f / slope if slope > 0.0 else 0.5 * (lo + hi)
            if not lo < s_new < hi:
                s_new = 0.5 * (lo + hi)
            if abs(s_new - s) <= 2.0 * np.spacing(s):
                return s_new
            s = s_new
        return s

    # -- what a frame shows ------------------------------------------------
    def fields(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Cell arrays for output: chi, q, log10_q, v, eta, m, Lambda."""
        chi, s = self.split(u)
        st = local_state(s, chi, self.params)
        aq = np.abs(st.q)
        return {
            "chi": chi.copy(),
            "q": st.q,
            "log10_q": np.log10(np.maximum(aq, 1e-30)),
            "v": volume(chi, self.params),
            "eta": misalignment_bias(chi, self.params) if self.params.misalignment else np.zeros_like(chi),
            "m": st.m,
            "Lambda": st.lam,
        }
