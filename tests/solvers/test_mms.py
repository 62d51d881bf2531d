"""Method of manufactured solutions: the 1D operator in space, every stepper in time.

The manufactured fields and their forcings are built in ``tests/mms.py``
(see its docstring).  Everywhere::

    chi*(y, t) = 0.25 + 0.04 cos(pi y / L) (1 + 0.5 sin(w t)),    L = 4
    s*(t)      = 0.55 + 0.03 sin(w t + 0.7)

with sand and tapping on (Table I): chi in [0.19, 0.31] and s in [0.52, 0.58]
keep q > 0 in every cell (the material flows everywhere, so |q| is smooth)
and chi* has no flux at the walls.  Errors are measured at the final time
against the exact field at the cell centres (and the exact stress), and
orders are the least-squares slope of log(error) against log(dy) or
log(dt).

The overburden (docs/model.md, "Overburden") is checked on the same fields
with ``G = 0.5`` (:data:`OVERBURDEN`): ``p`` rises by half from the moving wall
``y = L`` to ``y = 0``, so ``s/P`` runs from 0.58 down to 0.35 (tapping keeps
every cell flowing) and the rate ``sqrt(P) q_loc(s/P, chi)`` varies with ``y``
through both the field and the pressure.
"""

from __future__ import annotations

import numpy as np
import pytest
from mms import (
    Field,
    exact_mean_rate,
    flux_divergence,
    forced_model,
    native,
    observed_order,
    run_controller,
)
from scipy.integrate import quad

from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state
from shearband.solvers.base import Tolerances
from shearband.solvers.controller import StepControl
from shearband.solvers.registry import one_step_schemes
from shearband.solvers.scipy_bdf import ScipyBDF
from shearband.solvers.settings import Sweeps

STEPPERS = one_step_schemes()

PARAMS = make_parameters("sand", "on")
FIELD = Field()
SPACE_CELLS = (16, 32, 64, 128)
SPACE_T = 2.0
#: The overburden G of the MMS cases with a pressure growing with depth.
OVERBURDEN = 0.5


def fipy_stepper(model, tol: Tolerances, max_sweeps: int = 100, sweep_tol: float = 1e-11):
    """The FiPy backend's stepper, or skip the test when the backend is not there."""
    from shearband.solvers import fipy as backend

    return backend.FipyStepper(model, tol, sweeps=Sweeps(max_sweeps=max_sweeps, sweep_tol=sweep_tol).tight())


def errors(model, u: np.ndarray, f: Field, t: float) -> tuple[float, float, float]:
    """RMS and max error of chi over the cells, and the stress error."""
    e = u - f.state(model.grid, t)
    return float(np.sqrt(np.mean(e[:-1] ** 2))), float(np.max(np.abs(e[:-1]))), float(abs(e[-1]))


def assert_second_order(h, errs, label: str) -> list[float]:
    errs = np.asarray(errs)
    orders = [observed_order(h, errs[:, j]) for j in range(errs.shape[1])]
    for name, order in zip(("chi rms", "chi max", "s"), orders):
        assert abs(order - 2.0) < 0.15, f"{label}: {name} error order {order:.3f} (errors {errs[:, 0]})"
    print(
        f"{label}: orders chi rms/max, s = {orders[0]:.3f} {orders[1]:.3f} {orders[2]:.3f}; "
        f"errors at N = {SPACE_CELLS[-1]}: {errs[-1, 0]:.3g} {errs[-1, 1]:.3g} {errs[-1, 2]:.3g}"
    )
    return orders


# --------------------------------------------------------------------------- the forcing itself
def test_manufactured_forcing_is_exact_to_rounding():
    """The forcing's own error is far below any discretization error measured below.

    The 6th-order difference of the flux ``G = ell^2 |q| dchi*/dy`` is compared
    with the chain rule ``ell^2 (q_chi chi_y^2 + q chi_yy)`` (q > 0 here), and
    the 64-point Gauss average ``<q>*`` with adaptive quadrature (scipy quad).
    Both agree to < 1e-9 relative; the smallest discretization error of the
    spatial study (N = 128) is ~1e-6 relative to the terms.  Also checks the
    premise: q > 0 in every cell at every time.
    """
    model = forced_model(PARAMS, FIELD, 64)
    y = np.linspace(0.0, FIELD.width, 201)
    k = np.pi / FIELD.width
    for t in (0.0, 0.8, 1.7, SPACE_T):
        st = local_state(FIELD.s(t), FIELD.chi(y, t), PARAMS)
        assert np.all(st.q > 0.0)
        chi_yy = -FIELD.b * k**2 * np.cos(k * y) * (1.0 + FIELD.c * np.sin(FIELD.w * t))
        chain = model.ell**2 * (st.dq_dchi * FIELD.chi_y(y, t) ** 2 + st.q * chi_yy)
        fd = flux_divergence(model, FIELD, y, t)
        scale = np.max(np.abs(chain))
        assert np.max(np.abs(fd - chain)) < 1e-9 * scale
        mean, _ = quad(
            lambda z, t=t: float(local_state(FIELD.s(t), FIELD.chi(z, t), PARAMS).q),
            0.0,
            FIELD.width,
            epsabs=0.0,
            epsrel=1e-13,
        )
        assert abs(exact_mean_rate(PARAMS, FIELD, t) - mean / FIELD.width) < 1e-12 * mean


# --------------------------------------------------------------------------- space
@pytest.mark.parametrize("overburden", [0.0, OVERBURDEN], ids=["uniform", "overburden"])
def test_spatial_order_native_bdf2(overburden):
    """Second order in dy of the native finite-volume operator (continuous MMS).

    Problem: the PDE with the manufactured forcing (module docstring), elastic
    loading (mu = 300, q_b = 0.02, ell = 2), from u*(0) to T = 2 on
    N = 16, 32, 64, 128 cells, integrated by bdf2 with rtol 1e-9 (its time
    error, ~1e-10, is far below the spatial error at N = 128: 9e-7 in chi,
    1e-8 in s).  The error measured is the full spatial one: flux,
    face-averaged diffusivity and the midpoint rule for <q> in the stress
    equation (the forcing uses the exact average).  Expected order 2 for the
    RMS and max error of chi and for s; measured 2.00, 2.00, 2.06 (with the
    overburden G = 0.5: 1.99, 1.99, 2.07).
    """
    h, errs = [], []
    for n in SPACE_CELLS:
        model = forced_model(PARAMS, FIELD, n, overburden=overburden)
        state = run_controller(
            native(model, "bdf2", rtol=1e-9, atol=1e-12), FIELD.state(model.grid, 0.0), SPACE_T, dt_initial=1e-5
        )
        h.append(model.grid.dy)
        errs.append(errors(model, state.u, FIELD, SPACE_T))
    assert_second_order(h, errs, f"native bdf2 (G = {overburden:g})")
    assert errs[-1][1] < 1e-5  # and the numbers are small, not just sloped


@pytest.mark.parametrize("overburden", [0.0, OVERBURDEN], ids=["uniform", "overburden"])
@pytest.mark.parametrize(
    "backend,mode",
    [("native", "elastic"), ("native", "rigid"), pytest.param("fipy", "elastic", marks=pytest.mark.system)],
)
def test_spatial_order_backward_euler_time_discrete(backend, mode, overburden):
    """Second order in dy with no time error at all (time-discrete MMS).

    Problem: as in :func:`test_spatial_order_native_bdf2`, but the forcing uses
    backward differences ``(u*(t) - u*(t - dt))/dt`` for the time derivatives,
    so backward Euler with exactly that step (dt = T/8, fixed) reproduces
    u*(t_n) up to the spatial error alone: eight steps suffice for any N.
    Run on the native backward_euler (elastic and rigid loading) and on the
    FiPy stepper (elastic; the FiPy backend does not take a forcing with rigid
    loading), through the Controller, N = 16..128.  Expected order 2 (chi RMS,
    chi max, s); measured native 2.00, 1.99, 2.03 (elastic), fipy the same
    to 1e-9; with the overburden G = 0.5: 1.99, 1.98, 2.00
    on all three.
    """
    nsteps = 8
    dt = SPACE_T / nsteps
    h, errs = [], []
    for n in SPACE_CELLS:
        model = forced_model(PARAMS, FIELD, n, mode=mode, dt=dt, overburden=overburden)
        tol = Tolerances(rtol=1e-4, atol=1e-12, newton_tol=1e-11, max_newton=20)
        if backend == "fipy":
            stepper = fipy_stepper(model, tol)
        else:
            stepper = native(model, "backward_euler", newton_tol=1e-11)
        u0 = FIELD.state(model.grid, 0.0)
        state = run_controller(stepper, u0, SPACE_T, dt=dt)
        assert state.steps == nsteps
        h.append(model.grid.dy)
        errs.append(errors(model, state.u, FIELD, SPACE_T))
    assert_second_order(h, errs, f"{backend} backward Euler ({mode}, G = {overburden:g})")


# --------------------------------------------------------------------------- time
TIME_FIELD = Field(w=2.0)
TIME_T = 2.0
TIME_CELLS = 8


def time_model(mode: str = "elastic", overburden: float = 0.0):
    """The mild semi-discrete MMS problem of the time studies.

    8 cells, mu = 10, ell = 1: the stiffest eigenvalue (~5) keeps the explicit
    schemes stable at dt = T/20 = 0.1.
    """
    return forced_model(
        PARAMS, TIME_FIELD, TIME_CELLS, kind="semidiscrete", mode=mode, mu=10.0, ell=1.0, overburden=overburden
    )


def final_error(model, u: np.ndarray) -> float:
    return float(np.max(np.abs(u - TIME_FIELD.state(model.grid, TIME_T))))


def scipy_bdf_errors(rtols) -> list[float]:
    out = []
    for rtol in rtols:
        model = time_model()
        integrator = ScipyBDF(model, Tolerances(rtol=rtol, atol=1e-3 * rtol), StepControl())
        state = integrator.initial_state(0.0, TIME_FIELD.state(model.grid, 0.0), 1e-4)
        integrator.advance_to(state, TIME_T)
        out.append(final_error(model, state.u))
    return out


@pytest.mark.parametrize("name", sorted(STEPPERS) + ["scipy_bdf", pytest.param("fipy", marks=pytest.mark.slow)])
def test_time_order(name):  # fipy: slow (> 20 s); test_fipy.py and the spatial study cover it
    """Each stepper converges at its order in dt (semi-discrete MMS: no spatial error).

    Problem: ``M du/dt = F(u, t) + g(t)`` on 8 cells with
    ``g = M du*/dt - F(u*(t), t)``, so the grid values u*(t) of the
    module's field (w = 2) are the exact solution of the semi-discrete
    system; elastic loading, mu = 10, q_b = 0.02.  Fixed steps dt = T/n,
    T = 2, n = 20, 40, 80, 160 (n = 10..80 for FiPy, whose sweeps are
    costly), max error of u at T.  Expected: the stepper's ``order``
    (backward_euler 1, bdf2 2, crank_nicolson 2, forward_euler 1, rk23 3,
    rodas4p 4, ros34pw2 3, fipy 1).  Measured: 1.00, 2.03, 2.00, 1.00, 2.99,
    4.01, 2.98, 0.99.

    scipy_bdf chooses its own steps and order (1..5), so no fixed step
    exists: instead the error must fall with rtol.  For a method controlling
    the local error per step at order k the global error scales like
    rtol^(k/(k+1)) (0.5 .. 0.83) and, with scipy's order selection and
    error accumulation over the steps, roughly like rtol: we require the
    slope of log(error) against log(rtol) over rtol = 1e-4 .. 1e-10 to lie
    in [0.6, 1.4] (measured 0.80) and the error to fall by > 1e4 over those
    six decades.
    """
    if name == "scipy_bdf":
        rtols = 10.0 ** -np.arange(4.0, 11.0)
        errs = scipy_bdf_errors(rtols)
        slope = observed_order(rtols, errs)
        print(f"scipy_bdf: error ~ rtol^{slope:.3f}")
        assert 0.6 <= slope <= 1.4, f"scipy_bdf: error ~ rtol^{slope:.3f} ({errs})"
        assert errs[-1] < 1e-4 * errs[0]
        return
    counts = (10, 20, 40, 80) if name == "fipy" else (20, 40, 80, 160)
    h, errs, order = [], [], None
    for n in counts:
        model = time_model()
        if name == "fipy":
            tol = Tolerances(rtol=1e-4, atol=1e-12, newton_tol=1e-12)
            stepper = fipy_stepper(model, tol, 100, 1e-12)
        else:
            stepper = native(model, name)
        order = stepper.order
        state = run_controller(stepper, TIME_FIELD.state(model.grid, 0.0), TIME_T, dt=TIME_T / n)
        assert state.steps == n
        h.append(TIME_T / n)
        errs.append(final_error(model, state.u))
    observed = observed_order(h, errs)
    print(f"{name}: time order {observed:.3f} (errors {errs[0]:.3g} .. {errs[-1]:.3g})")
    assert abs(observed - order) < 0.15, f"{name}: order {observed:.3f}, expected {order} ({errs})"


@pytest.mark.parametrize("name", sorted(STEPPERS))
def test_time_order_rigid(name):
    """The same study with rigid loading: the stress row is algebraic (``M_ss = 0``).

    Problem: as in :func:`test_time_order`, rigid loading, where the
    semi-discrete forcing's stress component ``<q(u*)> - q_b`` makes u*
    satisfy the constraint.  Implicit schemes solve the constraint with the
    step; explicit ones re-solve it after every stage (its forcing included).
    Expected the stepper's order; measured backward_euler 0.99, bdf2 1.89
    (pre-asymptotic: local slopes 1.80, 1.91, 1.96), crank_nicolson 2.00,
    forward_euler 1.01, rk23 3.01, rodas4p 3.97, ros34pw2 3.03.  (rk23 measured 1.0 before the explicit
    steppers honoured the forcing and polished carried_stress's root.)
    """
    h, errs = [], []
    stepper = None
    for n in (20, 40, 80, 160):
        model = time_model("rigid")
        stepper = native(model, name)
        state = run_controller(stepper, TIME_FIELD.state(model.grid, 0.0), TIME_T, dt=TIME_T / n)
        h.append(TIME_T / n)
        errs.append(final_error(model, state.u))
    observed = observed_order(h, errs)
    print(f"{name} (rigid): time order {observed:.3f} (errors {errs[0]:.3g} .. {errs[-1]:.3g})")
    assert abs(observed - stepper.order) < 0.15, f"{name}: order {observed:.3f} ({errs})"


#: Expected slope of log(global error) against log(rtol) under adaptive control.
PROPORTIONALITY = {
    "backward_euler": 0.5,
    "forward_euler": 0.5,
    "bdf2": 2.0 / 3.0,
    "crank_nicolson": 2.0 / 3.0,
    "rk23": 1.0,
    "rodas4p": 1.0,
    "ros34pw2": 1.0,
}
#: rtol ladders other than 1e-3 .. 1e-6: an order-4 scheme takes ~10 steps at 1e-3 on
#: this mild problem, most of them the start-up from dt = 1e-4 (pre-asymptotic).
RTOLS = {"rodas4p": [1e-6, 1e-7, 1e-8, 1e-9]}


@pytest.mark.parametrize("name", sorted(STEPPERS))
def test_error_estimate_order(name):
    """Adaptive stepping: the global error scales with rtol as the error estimator's order says.

    Problem: the semi-discrete MMS of :func:`test_time_order`, adaptive steps
    from dt = 1e-4 with rtol = 1e-3 .. 1e-6 (atol = 1e-3 rtol).  A scheme of
    order p whose estimator is O(dt^(p+1)) takes dt ~ rtol^(1/(p+1)), so the
    global error ~ dt^p ~ rtol^(p/(p+1)): 1/2 for backward and forward Euler,
    2/3 for bdf2 and crank_nicolson.  rk23 advances the 3rd-order solution
    with a 2nd-order estimate (local extrapolation): dt ~ rtol^(1/3), error
    ~ rtol.  A wrong estimator constant shifts the curve; a wrong order
    changes this slope.  Measured 0.49, 0.50, 0.66, 0.66, 0.97.
    rodas4p advances the order-4 solution with an order-3 estimate (like
    rk23: error ~ rtol), over rtol = 1e-6 .. 1e-9 (:data:`RTOLS`): measured
    0.95 (0.65 over 1e-3 .. 1e-6, where it takes 10 .. 21 steps).  ros34pw2
    advances its order-3 solution with an order-2 estimate: error ~ rtol,
    measured 0.885 over 1e-3 .. 1e-6.
    """
    rtols = RTOLS.get(name, [1e-3, 1e-4, 1e-5, 1e-6])
    errs = []
    for rtol in rtols:
        model = time_model()
        state = run_controller(
            native(model, name, rtol=rtol, atol=1e-3 * rtol), TIME_FIELD.state(model.grid, 0.0), TIME_T, dt_initial=1e-4
        )
        errs.append(final_error(model, state.u))
    slope = observed_order(rtols, errs)
    print(f"{name}: adaptive error ~ rtol^{slope:.3f}")
    assert abs(slope - PROPORTIONALITY[name]) < 0.15, f"{name}: error ~ rtol^{slope:.3f} ({errs})"
    assert errs[-1] < 10.0 * rtols[-1] ** PROPORTIONALITY[name]


@pytest.mark.parametrize("mode", ["elastic", "rigid"])
@pytest.mark.parametrize(
    "name", ["backward_euler", "bdf2", "rodas4p", "ros34pw2", pytest.param("fipy", marks=pytest.mark.slow)]
)  # fipy: > 20 s
def test_time_order_with_overburden(name, mode):
    """The time study of :func:`test_time_order` under the overburden G = 0.5.

    The stiffness and the rates vary with depth (``sqrt(P) q_loc(s/P)``), and
    every implicit solve uses the chain-rule Jacobian.  Expected the stepper's
    order (fipy: 1, elastic only, n = 10..80); measured backward_euler 0.99
    (rigid 0.99), bdf2 1.98 (rigid 1.89, pre-asymptotic as without it),
    rodas4p 3.99 (rigid 4.00), ros34pw2 3.03 (rigid 3.05), fipy 0.98.
    """
    if name == "fipy" and mode == "rigid":
        pytest.skip("the FiPy backend does not take a forcing with rigid loading")
    counts = (10, 20, 40, 80) if name == "fipy" else (20, 40, 80, 160)
    h, errs, order = [], [], None
    for n in counts:
        model = time_model(mode, overburden=OVERBURDEN)
        if name == "fipy":
            stepper = fipy_stepper(model, Tolerances(rtol=1e-4, atol=1e-12, newton_tol=1e-12), 100, 1e-12)
        else:
            stepper = native(model, name)
        order = stepper.order
        state = run_controller(stepper, TIME_FIELD.state(model.grid, 0.0), TIME_T, dt=TIME_T / n)
        h.append(TIME_T / n)
        errs.append(final_error(model, state.u))
    observed = observed_order(h, errs)
    print(f"{name} ({mode}, G = {OVERBURDEN:g}): time order {observed:.3f}")
    assert abs(observed - order) < 0.15, f"{name}: order {observed:.3f}, expected {order} ({errs})"


def test_overburden_changes_the_manufactured_problem():
    """The G > 0 cases test something: the forcing differs from the uniform one by O(1) of its size,
    and q > 0 in every cell at every time (the premise of the smooth |q|)."""
    uniform, loaded = forced_model(PARAMS, FIELD, 32), forced_model(PARAMS, FIELD, 32, overburden=OVERBURDEN)
    for t in (0.0, 1.0, SPACE_T):
        f0, f1 = uniform.forcing(t)[0], loaded.forcing(t)[0]
        assert np.max(np.abs(f1 - f0)) > 0.1 * np.max(np.abs(f0))
        chi, s = loaded.split(FIELD.state(loaded.grid, t))
        assert np.all(loaded.flow(s, chi).q > 0.0)
