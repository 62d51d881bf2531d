"""Analytic limits of the layer model and conservation laws of its solvers.

* pure diffusion with a constant diffusivity against the exact cosine-series
  and erf solutions;
* the linear growth rate of a zero-mean chi perturbation on a homogeneous
  flowing state (rigid loading): derived below, checked against the 1D solver
  and the eigenvalues of the bordered Jacobian, on a steady state (stable)
  and on a transient compact state (long waves grow);
* a uniform layer against the homogeneous steady state of the paper;
* rigid loading keeps ``<q> = q_b``; elastic loading adds up the plastic strain;
* native backward Euler and FiPy agree on the same mesh and steps.

Linear growth rate (rigid loading).  Write ``chi = chi_h(t) + delta(t) cos(k y)``
with ``k = j pi / L`` (no-flux walls) and ``s = s_h(t) + s_1(t)`` about a
homogeneous state.  The constraint ``<q(s, chi)> = q_b`` at first order is
``<q_chi delta cos(k y)> + <q_s> s_1 = 0``; the cosine has zero mean, so
``s_1 = 0``.  The chi equation at first order (``d chi_h/dy = 0`` removes the
term with ``dD/dchi``) gives::

    c0 d delta/dt = (dS/dchi|_s - ell^2 |q_h| k^2) delta  =:  c0 sigma(t) delta.

On the grid the cosine sampled at the cell centres is an exact eigenvector
of the discrete Laplacian (and its cell sum is 0, so the stress row of the
Jacobian does not see it), with ``k^2 -> lambda_k = 2 (1 - cos(k dy)) / dy^2``.
Modes grow iff ``dS/dchi > ell^2 |q| k^2``: the localization criterion.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import SCENES
from mms import native, observed_order, run_controller
from scipy.special import erf

from shearband.case.validation import case_from_dict
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state
from shearband.physics.source import chi_source
from shearband.run.simulation import Simulation
from shearband.solvers.base import Tolerances
from shearband.solvers.controller import StepControl
from shearband.solvers.registry import one_step_schemes
from shearband.solvers.scipy_bdf import ScipyBDF

# --------------------------------------------------------------------------- pure diffusion
DIFF_L, DIFF_D, DIFF_C0 = 10.0, 0.5, 2.0


def trapezoid(y, x) -> float:
    """The trapezoid rule of ``y`` over ``x`` (``np.trapezoid``, which numpy < 2 lacks)."""
    y, x = np.asarray(y, dtype=float), np.asarray(x, dtype=float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def cosine_series(y, t):
    """Two no-flux cosine modes, each decaying as exp(-D k^2 t / c0)."""
    k1, k3 = np.pi / DIFF_L, 3.0 * np.pi / DIFF_L
    return (
        0.25
        + 0.05 * np.cos(k1 * y) * np.exp(-DIFF_D * k1**2 * t / DIFF_C0)
        + 0.02 * np.cos(k3 * y) * np.exp(-DIFF_D * k3**2 * t / DIFF_C0)
    )


def erf_step(y, t):
    """A step of 0.1 at L/2: 0.2 + 0.05 (1 + erf((y - L/2) / sqrt(4 D t / c0))).

    At t = 2 the walls are 5 diffusion lengths sqrt(4 D t/c0) = 1 away: their
    effect, ~exp(-25), is far below the discretization error.
    """
    if t == 0.0:
        return np.where(y > 0.5 * DIFF_L, 0.3, 0.2)
    return 0.2 + 0.05 * (1.0 + erf((y - 0.5 * DIFF_L) / np.sqrt(4.0 * DIFF_D * t / DIFF_C0)))


@pytest.mark.parametrize("exact,t_end", [(cosine_series, 10.0), (erf_step, 2.0)], ids=["cosine", "erf"])
def test_pure_diffusion_is_second_order(exact, t_end):
    """Constant diffusivity, no source: the exact solutions of linear diffusion.

    Problem: ``c0 dchi/dt = D d2chi/dy2`` on [0, L] (L = 10, D = 0.5, c0 = 2,
    no-flux walls), ``LayerModel(source=False, diffusivity=D)``, initial data
    sampled at the cell centres: (a) ``0.25 + 0.05 cos(pi y/L) + 0.02 cos(3 pi y/L)``
    to t = 10, exact ``sum b_k cos(k y) exp(-D k^2 t/c0)``; (b) a step of 0.1
    at the face y = L/2 to t = 2, exact erf profile (walls negligible).
    Integrated with scipy_bdf at rtol 1e-12 (time error ~1e-11), N = 16..128.
    Expected order 2 (RMS and max error); measured (a) 2.01, 1.99;
    (b) 2.05, 2.01.  The stress (elastic, mu = 300) runs along but does not
    feed back on chi here.
    """
    p = make_parameters("sand", "on")
    h, errs = [], []
    for n in (16, 32, 64, 128):
        grid = Grid(DIFF_L, n)
        model = LayerModel(p, grid, ElasticLoading(0.02, 300.0), c0=DIFF_C0, source=False, diffusivity=DIFF_D)
        integrator = ScipyBDF(model, Tolerances(rtol=1e-12, atol=1e-14), StepControl())
        state = integrator.initial_state(0.0, np.append(exact(grid.centres, 0.0), 0.55), 1e-6)
        integrator.advance_to(state, t_end)
        e = state.u[:-1] - exact(grid.centres, t_end)
        h.append(grid.dy)
        errs.append((np.sqrt(np.mean(e**2)), np.max(np.abs(e))))
    errs = np.array(errs)
    orders = [observed_order(h, errs[:, 0]), observed_order(h, errs[:, 1])]
    print(f"pure diffusion {exact.__name__}: orders {orders[0]:.3f} {orders[1]:.3f}, max error {errs[-1, 1]:.3g}")
    for order in orders:
        assert abs(order - 2.0) < 0.15, f"order {order:.3f}, errors {errs}"


# --------------------------------------------------------------------------- linear growth
GROWTH_L, GROWTH_N, GROWTH_ELL = 10.0, 32, 5.0
SAND = make_parameters("sand", "off")


def growth_model(q_b: float) -> LayerModel:
    return LayerModel(SAND, Grid(GROWTH_L, GROWTH_N), RigidLoading(q_b), ell=GROWTH_ELL)


def mode_amplitude(model: LayerModel, u: np.ndarray, k: float) -> float:
    """Projection of ``chi - <chi>`` on ``cos(k y_i)``."""
    chi = u[:-1]
    return float(2.0 / chi.size * np.sum((chi - chi.mean()) * np.cos(k * model.grid.centres)))


def discrete_k2(model: LayerModel, k: float) -> float:
    dy = model.grid.dy
    return 2.0 * (1.0 - np.cos(k * dy)) / dy**2


def growth_rate(model: LayerModel, s: float, chi: float, k2: float) -> float:
    """``sigma = (dS/dchi|_s - ell^2 |q| k^2) / c0`` at a homogeneous state."""
    src = chi_source(s, np.array([chi]), model.params)
    return float((src.d_chi[0] - model.ell**2 * abs(src.local.q[0]) * k2) / model.c0)


@pytest.fixture(scope="module")
def steady_flow():
    """Sand without tapping at q_b = 1e-2: the homogeneous steady state and its model."""
    ss = steady_state(1e-2, SAND)
    model = growth_model(1e-2)
    u = np.append(np.full(GROWTH_N, ss.chi_ss), ss.s_over_p)
    return model, u, ss


def test_steady_homogeneous_flow_is_stable_and_matches_jacobian_eigenvalues(steady_flow):
    """Every discrete mode of the steady state has the predicted (negative) rate.

    Problem: sand, no tapping, q_b = 1e-2, rigid loading, ell = 5, L = 10,
    N = 32, at the homogeneous steady state (chi_ss = 0.2354, s = 0.4528).
    The generalized eigenvalues of ``J v = sigma M v`` (J the bordered
    Jacobian, M = diag(c0, ..., 0)) must contain
    ``sigma_j = (dS/dchi - ell^2 q lambda_j)/c0`` for every j = 1..N-1 (to
    1e-9 relative).  Sign found: dS/dchi|_s = -0.238 < 0 at the steady
    state (it is negative at every steady state of the four scenes for
    q = 1e-5..0.1), so every mode decays: the steady state is linearly
    stable, as rate strengthening implies (docs/model.md, "Why bands are transient").
    """
    model, u, ss = steady_flow
    f, jac = model.rate_and_jacobian(u, 0.0)
    assert np.max(np.abs(f)) < 1e-12  # it is a steady state of the discrete equations
    values = scipy.linalg.eig(jac.to_sparse().toarray(), np.diag(model.mass), right=False)
    values = np.sort(values[np.isfinite(values)].real)
    assert np.all(values < 0.0)
    d_chi = chi_source(ss.s_over_p, np.array([ss.chi_ss]), SAND).d_chi[0]
    assert d_chi < 0.0
    for j in range(1, GROWTH_N):
        k = j * np.pi / GROWTH_L
        sigma = growth_rate(model, ss.s_over_p, ss.chi_ss, discrete_k2(model, k))
        assert np.min(np.abs(values - sigma)) < 1e-9 * abs(sigma), f"mode {j}: {sigma} not an eigenvalue"


@pytest.mark.parametrize("j", [1, 2, 4])
def test_steady_growth_rate_from_the_solver(steady_flow, j):
    """The 1D solver's decay of a small cosine perturbation is the linear rate.

    Problem: the steady state of the previous test plus ``1e-6 cos(k y)``,
    ``k = j pi/L``.  (a) Backward Euler with a fixed step dt = 0.5 for 8 steps:
    for a linear mode one step multiplies the amplitude by exactly
    ``1/(1 - dt sigma)``, so ``sigma_BE = (1 - a_n/a_{n+1})/dt`` measures the
    spatial operator's rate with no time error; it must match the discrete
    ``sigma_j`` to 1e-4 relative (measured ~1e-6, the size of the
    nonlinearity).  For j = 4 the continuous rate (k^2 instead of lambda_k)
    differs by 0.8 %: the solver follows the discrete one.  (b) bdf2, adaptive
    at rtol 1e-12, over three e-folding times: the fitted rate of
    log|a(t)| matches sigma_j to 1e-4 (measured 1.4e-5).
    """
    model, u_h, ss = steady_flow
    k = j * np.pi / GROWTH_L
    sigma = growth_rate(model, ss.s_over_p, ss.chi_ss, discrete_k2(model, k))
    sigma_continuous = growth_rate(model, ss.s_over_p, ss.chi_ss, k * k)
    eps = 1e-6
    u0 = u_h.copy()
    u0[:-1] += eps * np.cos(k * model.grid.centres)
    amps = [mode_amplitude(model, u0, k)]
    dt = 0.5
    run_controller(
        native(model, "backward_euler"),
        u0,
        8 * dt,
        dt=dt,
        on_step=lambda st: amps.append(mode_amplitude(model, st.u, k)),
    )
    ratios = np.array(amps[1:]) / np.array(amps[:-1])
    sigma_be = (1.0 - 1.0 / ratios) / dt
    assert np.max(np.abs(sigma_be / sigma - 1.0)) < 1e-4
    if j == 4:
        assert abs(sigma_continuous / sigma - 1.0) > 100 * np.max(np.abs(sigma_be / sigma - 1.0))

    eps = 1e-5
    u0 = u_h.copy()
    u0[:-1] += eps * np.cos(k * model.grid.centres)
    times, amps = [0.0], [mode_amplitude(model, u0, k)]

    def record(st):
        times.append(st.t)
        amps.append(mode_amplitude(model, st.u, k))

    run_controller(native(model, "bdf2", rtol=1e-12, atol=1e-15), u0, 3.0 / abs(sigma), dt_initial=1e-3, on_step=record)
    fitted = np.polyfit(times, np.log(np.abs(amps)), 1)[0]
    print(
        f"mode {j}: sigma discrete {sigma:.8f}, continuous {sigma_continuous:.8f}, "
        f"BE-inverted {sigma_be.mean():.8f}, bdf2 fit {fitted:.8f}"
    )
    assert abs(fitted / sigma - 1.0) < 1e-4


@pytest.mark.parametrize("j", [1, 4, 8])
def test_transient_compact_state_localizes(j):
    """During loading a compact layer is unstable to long waves, and the solver shows it.

    Problem: sand without tapping, rigid loading at q_b = 1e-3, ell = 5,
    L = 10, N = 32; uniform chi = 0.15 (well below chi_ss = 0.285) plus
    ``1e-6 cos(k y)``.  The homogeneous state is not steady (chi_h rises to
    0.19 by t = 20), so the amplitude obeys ``d delta/dt = sigma(t) delta``
    with sigma evaluated along the homogeneous path:
    ``delta(T)/delta(0) = exp(int_0^T sigma dt)`` (trapezoid over the
    accepted steps of bdf2 at rtol 1e-8; the path is the layer mean, exact to
    O(eps^2)).  At the start dS/dchi|_s = +0.107 > 0: modes with
    ``ell^2 q k^2 < dS/dchi`` grow.  Expected and measured: j = 1 grows
    (factor 1.92, sigma(0) = 0.107), j = 4 first grows (sigma(0) = 0.070)
    then decays (0.93), j = 8 decays (0.10, sigma(0) = -0.041); the solver
    matches exp(int sigma) to < 1e-3 (measured 3e-7, 9e-6, 3e-5).
    """
    model = growth_model(1e-3)
    k = j * np.pi / GROWTH_L
    k2 = discrete_k2(model, k)
    u0 = np.append(np.full(GROWTH_N, 0.15) + 1e-6 * np.cos(k * model.grid.centres), 0.5)
    u0[-1] = model.loading.carried_stress(u0[:-1], model.params, 0.5)
    times, amps = [0.0], [mode_amplitude(model, u0, k)]
    rates = [growth_rate(model, u0[-1], float(u0[:-1].mean()), k2)]

    def record(st):
        times.append(st.t)
        amps.append(mode_amplitude(model, st.u, k))
        rates.append(growth_rate(model, st.u[-1], float(st.u[:-1].mean()), k2))

    run_controller(native(model, "bdf2", rtol=1e-8, atol=1e-14), u0, 20.0, dt_initial=1e-3, on_step=record)
    factor = amps[-1] / amps[0]
    predicted = np.exp(trapezoid(rates, times))
    print(f"mode {j}: sigma(0) = {rates[0]:.4f}, growth factor {factor:.6f}, predicted {predicted:.6f}")
    assert abs(factor / predicted - 1.0) < 1e-3
    if j == 1:
        assert rates[0] > 0.05 and factor > 1.5
    elif j == 4:
        assert rates[0] > 0.0 and rates[-1] < 0.0
    else:
        assert rates[0] < 0.0 and factor < 0.2


# --------------------------------------------------------------------------- uniform layer
def uniform_case(material: str, tapping: str, mode: str, resolve: bool, strain: float = 8.0):
    return case_from_dict(
        {
            "material": {"preset": material},
            "tapping": {"preset": tapping},
            "layer": {"width": 10.0, "cells": 8, "resolve": resolve},
            "loading": {"q": 1e-3, "mode": mode, "strain": strain},
            "initial": {"chi": 0.2},
            "numerics": {"rtol": 1e-6, "atol": 1e-12},
            "output": {"every": strain / 2},
        }
    )


@pytest.mark.parametrize("resolve", [False, True], ids=["0D", "resolved"])
@pytest.mark.parametrize("mode", ["elastic", "rigid"])
@pytest.mark.parametrize("material,tapping", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_uniform_layer_reaches_homogeneous_steady_state(material, tapping, mode, resolve):
    """A uniform layer flows into the paper's homogeneous steady state.

    Problem: chi(0) = 0.2 uniform, q_b = 1e-3, strain 8 (t = 8000), default
    stepper (bdf2, rtol 1e-6); 0D (one cell) or resolved on 8 cells
    (``layer.resolve``).  Expected: chi and s/p equal
    ``steady_state(q_b)`` to 1e-8 relative (measured <= 5e-11), and the
    resolved layer stays exactly uniform.  Also: the homogeneous steady state
    is a root of the discrete rate F to rounding.
    """
    sim = Simulation(uniform_case(material, tapping, mode, resolve))
    frames = sim.run_in_memory()
    ss = steady_state(1e-3, sim.case.params)
    last = frames[-1]
    chi = last.fields["chi"]
    assert sim.grid.cells == (8 if resolve else 1)
    if resolve:  # the 0D frames are one cell broadcast: uniform by construction
        assert np.ptp(chi) == 0.0
    assert abs(chi[0] / ss.chi_ss - 1.0) < 1e-8
    assert abs(last.stress / ss.s_over_p - 1.0) < 1e-8
    u_ss = np.append(np.full(sim.grid.cells, ss.chi_ss), ss.s_over_p)
    rate = sim.model.rate(u_ss, 0.0)
    assert np.max(np.abs(rate[:-1])) < 1e-14 and abs(rate[-1]) < 1e-14 * max(sim.model.loading.scale, 1.0)


# --------------------------------------------------------------------------- conservation
def band_case(mode: str, stepper: str, rtol: float = 1e-4, strain: float = 0.02, **numerics):
    """A compact sand layer with a weak spot (a band forms): 50 cells on L = 50."""
    return case_from_dict(
        {
            "material": {"preset": "sand"},
            "tapping": {"preset": "off"},
            "layer": {"width": 50.0, "cells": 50},
            "loading": {"q": 1e-3, "mode": mode, "strain": strain},
            "initial": {"chi": 0.1, "perturbation": 0.1, "center": 25.0, "width": 2.0},
            "numerics": {"stepper": stepper, "rtol": rtol, **numerics},
            "output": {"every": strain / 4},
        }
    )


def record_run(sim: Simulation) -> np.ndarray:
    """Run a case; rows (t, <q>, s) at t = 0 and after every accepted step."""
    p = sim.case.params
    u0 = sim.initial_u()
    rows = [(0.0, float(np.mean(local_state(u0[-1], u0[:-1], p).q)), float(u0[-1]))]

    def on_step(state):
        q = float(np.mean(local_state(state.u[-1], state.u[:-1], p).q))
        rows.append((state.t, q, float(state.u[-1])))

    sim.run_in_memory(on_step)
    return np.array(rows)


@pytest.mark.parametrize("stepper", sorted(one_step_schemes()))
def test_rigid_loading_imposes_the_rate_at_every_step(stepper):
    """Rigid loading: ``<q> = q_b`` after every accepted step, to rounding.

    Problem: the band case (sand, chi = 0.1 with a seed of 0.1, 50 cells,
    q_b = 1e-3, strain 0.02), run through Simulation with an on_step
    callback.  Implicit schemes solve the constraint within Newton
    (newton_tol 1e-10, quadratic convergence: the residual is at rounding),
    explicit ones re-solve the stress after each stage.  Expected
    ``|<q>/q_b - 1| < 1e-12``; measured <= 2.2e-15 for every stepper
    (the explicit ones were off by up to 5e-8 before their stress solve was
    polished, see LayerModel.carried_stress).
    """
    rows = record_run(Simulation(band_case("rigid", stepper)))
    worst = float(np.max(np.abs(rows[:, 1] / 1e-3 - 1.0)))
    print(f"{stepper}: max |<q>/q_b - 1| = {worst:.2e} over {len(rows)} states")
    assert len(rows) > 10
    assert worst < 1e-12


@pytest.mark.parametrize("stepper", ["backward_euler", "forward_euler", "crank_nicolson", "bdf2"])
def test_elastic_plastic_strain_adds_up_with_the_steppers_quadrature(stepper):
    """Elastic loading: ``int <q> dt = q_b t - (s(t) - s(0))/mu``, exactly, in each scheme's own quadrature.

    Problem: the band case with elastic loading (mu = 300), adaptive steps.
    The stress row ``ds/dt = mu (q_b - <q>)`` is linear in <q>, so each
    scheme integrates <q> with a quadrature of its own, and the identity
    holds to the solver tolerance (newton_tol 1e-10 relative on s ~ 0.5, so
    the bound is 1e-9 absolute on each step's balance and 1e-9 relative on
    the total): backward Euler the right-endpoint rule, forward Euler the
    left one, Crank-Nicolson the trapezoid; variable-step BDF2 the recursion
    ``ds_n - c1 ds_{n-1} = mu beta dt_n (q_b - <q>_{n+1})``,
    ``w = dt_n/dt_{n-1}``, ``c1 = w^2/(1 + 2w)``, ``beta = (1+w)/(1+2w)``
    (its first step is backward Euler).  Measured: totals to 3e-16 .. 1e-13.
    """
    sim = Simulation(band_case("elastic", stepper))
    rows = record_run(sim)
    t, q, s = rows.T
    mu, q_b = sim.case.loading.mu, sim.case.loading.q
    dt = np.diff(t)
    ds = np.diff(s)
    if stepper == "backward_euler":
        balance = ds - mu * dt * (q_b - q[1:])
    elif stepper == "forward_euler":
        balance = ds - mu * dt * (q_b - q[:-1])
    elif stepper == "crank_nicolson":
        balance = ds - mu * dt * (q_b - 0.5 * (q[1:] + q[:-1]))
    else:
        w = dt[1:] / dt[:-1]
        c1 = w * w / (1.0 + 2.0 * w)
        beta = (1.0 + w) / (1.0 + 2.0 * w)
        balance = np.concatenate(
            [
                [ds[0] - mu * dt[0] * (q_b - q[1])],
                ds[1:] - c1 * ds[:-1] - mu * beta * dt[1:] * (q_b - q[2:]),
            ]
        )
    assert np.max(np.abs(balance)) < 1e-9
    if stepper != "bdf2":
        rule = {"backward_euler": q[1:], "forward_euler": q[:-1], "crank_nicolson": 0.5 * (q[1:] + q[:-1])}[stepper]
        integral = float(np.sum(dt * rule))
        target = q_b * t[-1] - (s[-1] - s[0]) / mu
        print(f"{stepper}: int <q> dt / (q_b t - ds/mu) - 1 = {integral / target - 1.0:.2e}")
        assert abs(integral / target - 1.0) < 1e-9


@pytest.mark.parametrize("rtol", [1e-4, 1e-6])
def test_elastic_plastic_strain_trapezoid_bdf2(rtol):
    """The default scheme's plastic strain, integrated independently by the trapezoid rule.

    Problem: the band case, elastic, bdf2 at rtol.  ``int <q> dt`` by the
    trapezoid rule over the accepted steps against ``q_b t - ds/mu``.
    Tolerance: the trapezoid rule's error estimate
    ``E = sum dt_n^3 |<q>''_n| / 12`` (<q>'' by divided differences of the
    step values); BDF2's own quadrature of the stress row is second order
    too, so the two differ by a multiple of E of order one: we allow 2 E.
    Measured: relative discrepancy 1.7e-4 (E = 2.2e-4) at rtol 1e-4 and
    1.2e-5 (E = 1.1e-5) at rtol 1e-6.
    """
    sim = Simulation(band_case("elastic", "bdf2", rtol=rtol))
    t, q, s = record_run(sim).T
    mu, q_b = sim.case.loading.mu, sim.case.loading.q
    target = q_b * t[-1] - (s[-1] - s[0]) / mu
    integral = float(trapezoid(q, t))
    dt = np.diff(t)
    slope = np.diff(q) / dt
    curvature = np.diff(slope) / (0.5 * (dt[1:] + dt[:-1]))
    estimate = float(np.sum(dt[1:] ** 3 * np.abs(curvature)) / 12.0)
    print(f"rtol {rtol}: trapezoid discrepancy {abs(integral - target) / target:.2e}, estimate {estimate / target:.2e}")
    assert abs(integral - target) <= 2.0 * estimate
    assert estimate < 3e-3 * target


# --------------------------------------------------------------------------- rigid stress solve
def test_carried_stress_keeps_an_exact_root():
    """``carried_stress`` must return a stress that carries q_b, also when its guess already does.

    Problem: uniform chi = 0.2, q_b = <q(s*, chi)> computed at s* = 0.5 (so
    the guess s* is the root to the last bit).  An iterate landing exactly
    on the root must be returned, not replaced by a bracket midpoint.
    """
    chi = np.full(8, 0.2)
    loading = RigidLoading(float(np.mean(local_state(0.5, chi, SAND).q)))
    s = loading.carried_stress(chi, SAND, 0.5)
    assert abs(float(np.mean(local_state(s, chi, SAND).q)) / loading.q_b - 1.0) < 1e-14


def test_carried_stress_hits_the_target_to_rounding():
    """From guesses far from the root, ``<q(s, chi)>`` equals the target to 1e-13 for a banded profile."""
    y = Grid(20.0, 40).centres
    chi = 0.1 + 0.15 * np.exp(-((y - 10.0) ** 2) / 8.0)
    loading = RigidLoading(1e-3)
    for guess in (0.0, 0.3, 0.6, 5.0):
        for target in (1e-4, 1e-3, 5e-3):
            s = loading.carried_stress(chi, SAND, guess, target - loading.q_b)
            assert abs(float(np.mean(local_state(s, chi, SAND).q)) / target - 1.0) < 1e-13
