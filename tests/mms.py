"""Helpers for the method of manufactured solutions (MMS) of the layer model.

Two kinds of manufactured problem are built here.

* Continuous (for spatial convergence).  A smooth field with no-flux walls::

      chi*(y, t) = a + b cos(pi y / L) (1 + c sin(w t))
      s*(t)      = s_m + s_a sin(w t + phase)

  and the forcing that makes it an exact solution of the PDE,
  evaluated at the cell centres::

      f_chi(y, t) = c0 dchi*/dt - S(s*, chi*) - d/dy( ell^2 |q(s*, chi*)| dchi*/dy )
      f_s(t)      = ds*/dt - mu (q_b - <q>*)          (elastic)
      f_s(t)      =        - (q_b - <q>*)             (rigid)

  ``<q>*`` is the exact layer average of ``q(s*, chi*(y))`` (Gauss-Legendre
  with 64 nodes: the integrand is analytic, so that is exact to rounding),
  and the flux divergence is a 6th-order central difference (step
  ``L/1000``) of the smooth flux function ``G(y) = ell^2 |q| dchi*/dy``:
  its error (~1e-15) is far below any discretization error.  The numerical
  solution then differs from ``chi*(y_i)``, ``s*`` only by the spatial
  discretization (face averages of the diffusivity, the discrete flux, the
  midpoint rule for ``<q>``) plus whatever the time integration adds.

  With ``dt`` given, ``dchi*/dt`` and ``ds*/dt`` are replaced by backward
  differences ``(u*(t) - u*(t - dt)) / dt``: then a backward-Euler step of
  exactly ``dt`` reproduces ``u*`` up to the spatial error alone (the
  time-discrete MMS trick: no time error at all, so a handful of large steps
  suffice).

* Semi-discrete (for time convergence).  Any smooth ``u*(t)`` on the grid
  with the forcing ``M du*/dt - F_0(u*(t), t)`` (``F_0`` the unforced
  rate): the semi-discrete system's exact solution is ``u*(t)`` itself, so
  only the time-stepping error remains.

Under an overburden ``G`` (``model.overburden``) ``q`` and ``S`` above are
the wall-unit ones of :class:`~shearband.model.overburden.Overburden`,
evaluated at the heights where they are needed (the flux at ``y +- k h``,
the Gauss nodes of ``<q>*``): ``sqrt(P(y)) q_loc(s*/P(y), chi*)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import make_loading
from shearband.model.overburden import Overburden
from shearband.physics.params import Parameters
from shearband.solvers.base import Tolerances
from shearband.solvers.controller import Controller, StepControl
from shearband.solvers.registry import one_step_schemes

#: 6th-order central first derivative: offsets 1..3 and their weights.
_FD6 = ((1, 3.0 / 4.0), (2, -3.0 / 20.0), (3, 1.0 / 60.0))
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(64)


@dataclass(frozen=True)
class Field:
    """``chi*(y, t) = a + b cos(pi y/L)(1 + c sin(w t))``, ``s*(t) = s_m + s_a sin(w t + phase)``."""

    width: float = 4.0
    a: float = 0.25
    b: float = 0.04
    c: float = 0.5
    w: float = 1.0
    s_m: float = 0.55
    s_a: float = 0.03
    phase: float = 0.7

    def chi(self, y, t):
        return self.a + self.b * np.cos(np.pi * y / self.width) * (1.0 + self.c * np.sin(self.w * t))

    def chi_t(self, y, t):
        return self.b * np.cos(np.pi * y / self.width) * self.c * self.w * np.cos(self.w * t)

    def chi_y(self, y, t):
        k = np.pi / self.width
        return -self.b * k * np.sin(k * y) * (1.0 + self.c * np.sin(self.w * t))

    def s(self, t):
        return self.s_m + self.s_a * np.sin(self.w * t + self.phase)

    def s_t(self, t):
        return self.s_a * self.w * np.cos(self.w * t + self.phase)

    def state(self, grid: Grid, t: float) -> np.ndarray:
        """``u*`` on the grid: chi* at the cell centres and s*."""
        return np.append(self.chi(grid.centres, t), self.s(t))


def flux_divergence(model: LayerModel, f: Field, y: np.ndarray, t: float) -> np.ndarray:
    """``d/dy (ell^2 |q(s*, chi*)| dchi*/dy)`` at ``y``, by a 6th-order difference of the flux."""
    s = f.s(t)
    h = f.width * 1e-3

    def flux(z):
        q = Overburden.at_depths(z, f.width, model.overburden).flow(s, f.chi(z, t), model.params).q
        return model.ell**2 * np.abs(q) * f.chi_y(z, t)

    return sum(wk * (flux(y + k * h) - flux(y - k * h)) for k, wk in _FD6) / h


def exact_mean_rate(params: Parameters, f: Field, t: float, overburden: float = 0.0) -> float:
    """``<q(s*, chi*)>`` over ``0 <= y <= L`` by 64-point Gauss-Legendre."""
    y = 0.5 * f.width * (_GAUSS_X + 1.0)
    q = Overburden.at_depths(y, f.width, overburden).flow(f.s(t), f.chi(y, t), params).q
    return float(0.5 * np.sum(_GAUSS_W * q))


def pde_forcing(model: LayerModel, f: Field, dt: float | None = None):
    """The forcing that makes ``f`` an exact solution of the PDE (see the module doc).

    ``dt`` set: time derivatives are backward differences over ``dt`` (the
    time-discrete MMS for backward Euler with that fixed step).
    """
    y = model.grid.centres
    p = model.params

    cache: dict[float, tuple[np.ndarray, float]] = {}

    def forcing(t: float):
        if t in cache:
            return cache[t]
        cache.clear()
        if dt is None:
            chi_t, s_t = f.chi_t(y, t), f.s_t(t)
        else:
            chi_t = (f.chi(y, t) - f.chi(y, t - dt)) / dt
            s_t = (f.s(t) - f.s(t - dt)) / dt
        src = model.pressure.source(f.s(t), f.chi(y, t), p)
        source = src.value if model.source_on else 0.0
        f_chi = model.c0 * chi_t - source - flux_divergence(model, f, y, t)
        gap = model.q_b - exact_mean_rate(p, f, t, model.overburden)
        f_s = model.loading.mass * s_t - model.loading.scale * gap
        cache[t] = (f_chi, float(f_s))
        return cache[t]

    return forcing


def semidiscrete_forcing(model: LayerModel, f: Field):
    """``M du*/dt - F_0(u*(t), t)``: the grid values of ``f`` solve the semi-discrete system exactly."""
    bare = LayerModel(
        model.params,
        model.grid,
        model.loading,
        model.c0,
        model.ell,
        source=model.source_on,
        diffusivity=model.diffusivity,
        overburden=model.overburden,
    )
    y = model.grid.centres

    def forcing(t: float):
        u = f.state(model.grid, t)
        du = np.append(f.chi_t(y, t), f.s_t(t))
        g = model.mass * du - bare.rate(u, t)
        return g[:-1], float(g[-1])

    return forcing


def forced_model(
    params: Parameters,
    f: Field,
    cells: int,
    *,
    q_b: float = 0.02,
    mode: str = "elastic",
    mu: float = 300.0,
    ell: float = 2.0,
    c0: float = 1.0,
    kind: str = "pde",
    dt: float | None = None,
    overburden: float = 0.0,
) -> LayerModel:
    """A layer model on ``cells`` cells carrying the manufactured forcing of ``f``.

    ``kind`` is ``"pde"`` (continuous MMS, :func:`pde_forcing`) or
    ``"semidiscrete"`` (:func:`semidiscrete_forcing`); ``overburden`` is ``G``.
    """
    model = LayerModel(params, Grid(f.width, cells), make_loading(mode, q_b, mu), c0, ell, overburden=overburden)
    if kind == "pde":
        model.forcing = pde_forcing(model, f, dt)
    elif kind == "semidiscrete":
        model.forcing = semidiscrete_forcing(model, f)
    else:
        raise ValueError(kind)
    return model


def run_controller(
    stepper, u0: np.ndarray, t_end: float, *, dt: float | None = None, dt_initial: float = 1e-3, on_step=None
):
    """Advance ``u0`` from 0 to ``t_end`` with a stepper in a :class:`Controller`.

    ``dt`` set: fixed steps; otherwise adaptive from ``dt_initial``.
    """
    control = StepControl(dt_fixed=dt, dt_min=1e-14, max_retries=30)
    ctl = Controller(stepper, control)
    state = ctl.initial_state(0.0, u0, dt if dt is not None else dt_initial)
    ctl.advance_to(state, t_end, on_step)
    return state


def native(
    model: LayerModel,
    name: str,
    rtol: float = 1e-4,
    atol: float = 1e-12,
    newton_tol: float = 1e-13,
    max_newton: int = 20,
):
    """A registered native stepper with tight Newton settings."""
    return one_step_schemes()[name](
        model, Tolerances(rtol=rtol, atol=atol, newton_tol=newton_tol, max_newton=max_newton)
    )


def observed_order(h, err) -> float:
    """Slope of ``log(err)`` against ``log(h)`` (least squares)."""
    return float(np.polyfit(np.log(np.asarray(h, float)), np.log(np.asarray(err, float)), 1)[0])
