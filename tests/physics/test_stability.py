"""The linear growth rate of perturbations of a uniform layer against the discrete Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import RigidLoading
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters
from shearband.physics.stability import (
    critical_wavenumber,
    growth_rate,
    linear_perturbation,
    longest_mode_k2,
    path_growth,
)

SAND = make_parameters("sand", "off")
L, N, ELL = 10.0, 32, 5.0


def discrete_k2(j: int) -> float:
    dy = L / N
    return 2.0 * (1.0 - np.cos(j * np.pi / L * dy)) / dy**2


@pytest.mark.parametrize("chi", [None, 0.15], ids=["steady", "compact"])
def test_growth_rate_is_an_eigenvalue_of_the_layer_jacobian(chi):
    """Rigid loading, q_b = 1e-2 (steady state) or a compact uniform chi = 0.15 at q_b = 1e-3.

    The generalized eigenvalues of ``J v = sigma M v`` of the discrete layer
    must contain ``growth_rate`` with the discrete ``k^2`` of every cosine
    mode j = 1 .. N-1 (to 1e-8 relative).  On the steady state all are
    negative; on the compact state the longest modes grow (k_c > pi/L).
    """
    q_b = 1e-2 if chi is None else 1e-3
    model = LayerModel(SAND, Grid(L, N), RigidLoading(q_b), ell=ELL)
    if chi is None:
        ss = steady_state(q_b, SAND)
        chi, s = ss.chi_ss, ss.s_over_p
    else:
        s = model.loading.carried_stress(np.full(N, chi), SAND, 0.5)
    u = np.append(np.full(N, chi), s)
    _, jac = model.rate_and_jacobian(u, 0.0)
    values = scipy.linalg.eig(jac.to_sparse().toarray(), np.diag(model.mass), right=False)
    values = values[np.isfinite(values)].real
    sigmas = [float(growth_rate(s, chi, SAND, ELL, model.c0, discrete_k2(j))) for j in range(1, N)]
    for sigma in sigmas:
        assert np.min(np.abs(values - sigma)) < 1e-8 * abs(sigma)
    k_c = float(critical_wavenumber(s, chi, SAND, ELL))
    if q_b == 1e-2:
        assert max(sigmas) < 0.0 and k_c == 0.0
    else:
        assert sigmas[0] > 0.0 and k_c > np.pi / L
        # the modes below k_c grow, those above decay
        k = np.arange(1, N) * np.pi / L
        grows = np.array(sigmas) > 0.0
        assert np.all(grows[k < 0.9 * k_c]) and not np.any(grows[k > 1.1 * k_c])


def test_path_growth_integrates_the_rate():
    """On a constant state the integrated growth is sigma t."""
    ss = steady_state(1e-2, SAND)
    t = np.linspace(0.0, 5.0, 11)
    k2 = longest_mode_k2(L)
    g = path_growth(t, np.full(11, ss.s_over_p), np.full(11, ss.chi_ss), SAND, ELL, 1.0, k2)
    assert g == pytest.approx(growth_rate(ss.s_over_p, ss.chi_ss, SAND, ELL, 1.0, k2) * t, rel=1e-12)


def test_linear_perturbation_follows_the_layer_solver():
    """Two modes on a compact transient state, carried by the 1D solver and by the linear rates.

    Rigid loading at q_b = 1e-3, L = 10, N = 32, ell = 5, uniform chi = 0.15
    plus ``1e-6 (cos(pi y/L) + cos(8 pi y/L))`` (mode 1 grows, mode 8
    decays), bdf2 at rtol 1e-8 to t = 20.  The homogeneous path is the layer
    mean (exact to O(eps^2)); ``linear_perturbation`` along it must give the
    solver's ``chi - <chi>`` at t = 20 to 1e-3 of its size (measured 1.8e-5).
    """
    from shearband.solvers.base import Tolerances
    from shearband.solvers.controller import Controller, StepControl
    from shearband.solvers.registry import one_step_schemes

    model = LayerModel(SAND, Grid(L, N), RigidLoading(1e-3), ell=ELL)
    y = model.grid.centres
    delta0 = 1e-6 * (np.cos(np.pi * y / L) + np.cos(8 * np.pi * y / L))
    u0 = np.append(np.full(N, 0.15) + delta0, 0.5)
    u0[-1] = model.loading.carried_stress(u0[:-1], SAND, 0.5)
    path = [(0.0, u0[-1], u0[:-1].mean())]
    stepper = one_step_schemes()["bdf2"](model, Tolerances(rtol=1e-8, atol=1e-14, newton_tol=1e-13))
    ctl = Controller(stepper, StepControl(dt_min=1e-14, max_retries=30))
    state = ctl.initial_state(0.0, u0, 1e-3)
    ctl.advance_to(state, 20.0, lambda st: path.append((st.t, st.u[-1], st.u[:-1].mean())))
    t, s, chi = map(np.array, zip(*path))
    delta = linear_perturbation(t, s, chi, delta0, y, model.grid.dy, SAND, ELL, model.c0)
    solver = state.u[:-1] - state.u[:-1].mean()
    error = np.max(np.abs(delta[-1] - solver)) / np.max(np.abs(solver))
    print(f"linear perturbation against the solver: relative error {error:.2e}")
    assert error < 1e-3
    assert np.max(np.abs(delta[0] - delta0)) < 1e-20
