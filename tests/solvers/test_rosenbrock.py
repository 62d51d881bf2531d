"""The Rosenbrock schemes rodas4p and ros34pw2: tableaux, one step, L-stability, rigid loading, exact resume.

Both run on the one loop of :class:`~shearband.solvers.rosenbrock.Rosenbrock`,
each with its tableau: the tableaux meet the order conditions, and one step
of the loop equals a step written out in the original (untransformed)
variables.  Their orders (rodas4p 4, ros34pw2 3 in dt, elastic and rigid,
and error ~ rtol under adaptive control) are checked with every other
one-step scheme in ``tests/solvers/test_mms.py``; the bordered LU of the
stage matrix in ``tests/model/test_bordered.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from mms import Field, forced_model, native, run_controller
from run_helpers import resume_between_frames

from shearband.case.validation import case_from_dict
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state
from shearband.run.simulation import Simulation
from shearband.solvers.registry import entry
from shearband.solvers.rosenbrock import (
    RODAS4P,
    ROS34PW2,
    ROS34PW2_ALPHA,
    ROS34PW2_B,
    ROS34PW2_B_HAT,
    ROS34PW2_GAMMA,
    Rodas4P,
    Ros34PW2,
    Tableau,
)

SAND = make_parameters("sand", "off")


def scene(cells: int, strain: float, mode: str = "elastic", chi: float = 0.08, seed: float = 0.02, **numerics) -> dict:
    """The localizing benchmark scene (L = 50, seed at mid-layer), small."""
    return {
        "material": {"preset": "sand"},
        "tapping": {"preset": "off"},
        "layer": {"width": 50.0, "cells": cells},
        "loading": {"q": 1e-3, "mode": mode, "mu": 100.0, "strain": strain},
        "initial": {"chi": chi, "perturbation": seed, "center": 25.0, "width": 2.0},
        "numerics": {"stepper": "rodas4p", **numerics},
        "output": {"every": strain / 4},
    }


def diffusion_model() -> LayerModel:
    """Constant diffusivity D = 1, no source, 16 cells on L = 4 (checkerboard eigenvalue -4D/dy^2 = -64)."""
    return LayerModel(SAND, Grid(4.0, 16), ElasticLoading(1e-3, 100.0), source=False, diffusivity=1.0)


def checkerboard(u: np.ndarray) -> float:
    chi = u[:-1]
    return float(abs(np.mean(chi * (-1.0) ** np.arange(chi.size))))


def damping(dt: float, stepper: str = "rodas4p") -> float:
    """The checkerboard's amplitude after one step of ``dt``, relative to before."""
    model = diffusion_model()
    u0 = np.append(0.2 + 0.01 * (-1.0) ** np.arange(16), 0.3)
    state = run_controller(native(model, stepper), u0, dt, dt=dt)
    assert abs(np.mean(state.u[:-1]) - np.mean(u0[:-1])) < 1e-12  # no flux through the walls
    return checkerboard(state.u) / checkerboard(u0)


@pytest.mark.parametrize("stepper", ["rodas4p", "ros34pw2"])
def test_huge_steps_damp_the_stiffest_mode_like_one_over_h_lambda(stepper):
    """L-stability: the stability function vanishes at infinity, like ``1/(h lambda)``.

    Pure diffusion (constant D = 1, source off) on 16 cells,
    chi = 0.2 + 0.01 (-1)^i: the checkerboard is an eigenvector of the
    chi block (eigenvalue -64) and one fixed step multiplies it by
    ``R(h lambda)``.  For a stiffly accurate (L-stable) scheme
    ``R(z) = O(1/z)`` as ``z -> -inf``: at ``h lambda = -6400`` the mode
    is below 1e-2, and ten times the step damps it about ten times more
    (factor between 5 and 20).  An A-stable scheme that is not L-stable
    tends to ``|R(inf)| > 0`` (Crank-Nicolson: 1) and gives a factor near 1.
    """
    r100, r1000 = damping(100.0, stepper), damping(1000.0, stepper)
    assert r100 < 1e-2
    assert 5.0 < r100 / r1000 < 20.0


@pytest.mark.parametrize("stepper", ["rodas4p", "ros34pw2"])
def test_rigid_loading_is_supported_and_holds_the_constraint(stepper):
    """Rigid loading (the algebraic stress row) runs, and every frame carries q_b.

    The registry lists rigid loading for rodas4p; the localizing scene with
    rigid loading (chi = 0.1 with a seed 0.1, which can carry q_b) on 100
    cells to strain 0.2: the layer average of q must
    equal q_b at every frame to 1e-10 relative (the stages meet it only to
    the local error, 1.4e-7 here, before the stress is put back on the
    constraint), and the run agrees with
    bdf2 at a tight tolerance in the final stress to 1e-5 relative.
    """
    assert "rigid" in entry("native", stepper).loadings
    sim = Simulation(case_from_dict(scene(100, 0.2, mode="rigid", chi=0.1, seed=0.1, stepper=stepper, rtol=1e-4)))
    frames = sim.run_in_memory()
    for f in frames[1:]:
        q = local_state(f.stress, f.fields["chi"], SAND).q
        assert abs(np.mean(q) / 1e-3 - 1.0) < 1e-10
    ref = Simulation(
        case_from_dict(scene(100, 0.2, mode="rigid", chi=0.1, seed=0.1, stepper="bdf2", rtol=1e-8, atol=1e-12))
    ).run_in_memory()
    assert abs(frames[-1].stress / ref[-1].stress - 1.0) < 1e-5


def test_resume_from_a_checkpoint_between_frames_is_exact(tmp_path):
    """A run continued from a checkpoint written mid-segment ends bit for bit where the uninterrupted one does.

    The localizing scene on 60 cells to strain 0.05.  The uninterrupted run
    records its state after step 25 (between frames, the predictive
    controller's memory in its history); that state goes through
    ``save_checkpoint``/``read_checkpoint`` and a new Simulation (a fresh
    stepper, no cached Jacobian) continues it to the end.  u, dt and the
    step counts must be identical.
    """
    state, mid, resumed = resume_between_frames(case_from_dict(scene(60, 0.05)), 25, tmp_path)
    assert mid.history.control.accepted_dt is not None
    assert np.array_equal(resumed.u, state.u)
    assert resumed.dt == state.dt
    assert (resumed.steps, resumed.rejected) == (state.steps, state.rejected)


@pytest.mark.parametrize("stepper", ["rodas4p", "ros34pw2"])
def test_resume_with_the_regrowth_cap_active_is_exact(tmp_path, stepper):
    """The same resume, taken after step 6 of a loose run (rtol 0.1, to strain 0.5) where a failed
    stage (chi <= 0) has just set the controller's regrowth cap: the cap goes through the checkpoint
    in the history and the resumed run ends bit for bit where the uninterrupted one does."""
    case = case_from_dict(scene(60, 0.5, stepper=stepper, rtol=0.1, atol=1e-5))
    state, mid, resumed = resume_between_frames(case, 6, tmp_path)
    assert mid.history.control.regrowth_cap is not None and state.rejected > 0
    assert np.array_equal(resumed.u, state.u)
    assert resumed.dt == state.dt
    assert (resumed.steps, resumed.rejected) == (state.steps, state.rejected)


def original(tab: Tableau) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(alpha_ij, Gamma, b, b_hat)`` of a transformed tableau: ``Gamma = (I/gamma - C)^-1``,
    ``alpha = a Gamma``, ``b = m Gamma``, ``b_hat = (m - e) Gamma`` (Hairer & Wanner IV.7)."""
    big_gamma = np.linalg.inv(np.eye(tab.m.size) / tab.gamma - tab.c)
    return tab.a @ big_gamma, big_gamma, tab.m @ big_gamma, (tab.m - tab.e) @ big_gamma


def order_conditions(alpha: np.ndarray, big_gamma: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The residuals of the eight Rosenbrock order conditions up to order 4 for the weights ``w``.

    With ``beta = alpha + Gamma`` off the diagonal, ``beta'_i = sum_j beta_ij``,
    ``alpha_i = sum_j alpha_ij`` (Hairer & Wanner IV.7, Table 7.1): order 1
    ``sum w = 1``; 2 ``w.beta' = 1/2 - g``; 3 ``w.alpha^2 = 1/3``,
    ``w.beta beta' = 1/6 - g + g^2``; 4 ``w.alpha^3 = 1/4``,
    ``(w alpha).alpha beta' = 1/8 - g/3``, ``w.beta alpha^2 = 1/12 - g/3``,
    ``w.beta beta beta' = 1/24 - g/2 + 3/2 g^2 - g^3``.
    """
    g = big_gamma[0, 0]
    beta = alpha + big_gamma - np.diag(np.diag(big_gamma))
    bp, al = beta.sum(axis=1), alpha.sum(axis=1)
    return np.array(
        [
            w.sum() - 1.0,
            w @ bp - (0.5 - g),
            w @ al**2 - 1.0 / 3.0,
            w @ beta @ bp - (1.0 / 6.0 - g + g * g),
            w @ al**3 - 0.25,
            (w * al) @ alpha @ bp - (1.0 / 8.0 - g / 3.0),
            w @ beta @ al**2 - (1.0 / 12.0 - g / 3.0),
            w @ beta @ beta @ bp - (1.0 / 24.0 - g / 2.0 + 1.5 * g * g - g**3),
        ]
    )


def test_ros34pw2_tableau_meets_the_order_conditions():
    """ROS34PW2's coefficients: order 3 for b, order 2 for b_hat, stiffly accurate.

    The first four conditions of :func:`order_conditions` for ``b``, the first
    two for ``b_hat``, and ``b_hat`` not of order 3 (else the error estimate
    would vanish).  Stiffly accurate: in the transformed variables ``m_i = a_si``
    (i < s) and ``m_s = 1``.  A mistyped digit in a coefficient breaks one of
    these by far more than 1e-12.
    """
    alpha, big_gamma, b, b_hat = ROS34PW2_ALPHA, ROS34PW2_GAMMA, ROS34PW2_B, ROS34PW2_B_HAT
    assert np.max(np.abs(order_conditions(alpha, big_gamma, b)[:4])) < 1e-12
    assert np.max(np.abs(order_conditions(alpha, big_gamma, b_hat)[:2])) < 1e-12
    assert np.max(np.abs(order_conditions(alpha, big_gamma, b_hat)[2:4])) > 1e-3
    tab = Ros34PW2.tableau
    assert tab is ROS34PW2 and (tab.order, tab.estimate_order) == (Ros34PW2.order, Ros34PW2.estimate_order) == (3, 2)
    assert np.max(np.abs(tab.m[:-1] - tab.a[-1, :-1])) < 1e-12 and abs(tab.m[-1] - 1.0) < 1e-12


def test_rodas4p_tableau_meets_the_order_conditions():
    """RODAS4P's coefficients (given transformed): order 4 for b, order 3 for b_hat, stiffly accurate.

    Back in the original variables (:func:`original`), all eight conditions
    of :func:`order_conditions` hold for ``b`` to 1e-12 (measured: 4e-15) and
    the first four for ``b_hat``, while the order-4 ones fail for ``b_hat``
    (by 2e-2 and more: an estimate of order 3, as ``estimate_order`` says).
    Gamma has the diagonal ``gamma``; the stage times ``alpha_i`` and the
    time-derivative weights ``gamma_i`` are the row sums of ``alpha_ij`` and
    ``Gamma`` (the transformation is consistent with the times at which the
    stages are evaluated); stiffly accurate: ``m = a_6 + e_6``, ``alpha_6 = 1``
    and ``e`` picks the last stage (``u1 - U_6 = k_6``).
    """
    tab = Rodas4P.tableau
    assert tab is RODAS4P and (tab.order, tab.estimate_order) == (Rodas4P.order, Rodas4P.estimate_order) == (4, 3)
    alpha, big_gamma, b, b_hat = original(tab)
    np.testing.assert_allclose(np.diag(big_gamma), tab.gamma, rtol=1e-14)
    assert np.max(np.abs(order_conditions(alpha, big_gamma, b))) < 1e-12
    assert np.max(np.abs(order_conditions(alpha, big_gamma, b_hat)[:4])) < 1e-12
    assert np.min(np.abs(order_conditions(alpha, big_gamma, b_hat)[4:])) > 1e-3
    assert np.max(np.abs(alpha.sum(axis=1) - tab.alpha)) < 1e-12
    assert np.max(np.abs(big_gamma.sum(axis=1) - tab.gamma_i)) < 1e-12
    assert np.array_equal(tab.m, tab.a[-1] + np.eye(6)[5]) and tab.alpha[-1] == 1.0
    assert np.array_equal(tab.e, np.eye(6)[5])


def reference_step(stepper, t: float, u0: np.ndarray, h: float) -> tuple[np.ndarray, float]:
    """One Rosenbrock step written out in the original variables, with dense linear algebra::

        (M - gamma h J) k_i = h F(t + alpha_i h, u0 + sum_j alpha_ij k_j) + h J sum_{j<i} gamma_ij k_j
                              + gamma_i h^2 dF/dt
        u1 = u0 + sum_i b_i k_i,   error sum_i (b_i - b_hat_i) k_i

    (Hairer & Wanner IV.7 with a mass matrix), ``dF/dt`` a central difference
    of the forced rate; rigid loading: the stress of ``u1`` put back on the
    constraint.  Returns ``u1`` and the error norm.
    """
    model, tab = stepper.model, stepper.tableau
    alpha, big_gamma, b, b_hat = original(tab)
    f0, jac = model.rate_and_jacobian(u0, t)
    dense_j = jac.to_sparse().toarray()
    delta = 1e-5
    f_t = (model.rate(u0, t + delta) - model.rate(u0, t - delta)) / (2.0 * delta)
    matrix = np.diag(model.mass) - tab.gamma * h * dense_j
    k = np.zeros((b.size, u0.size))
    for i in range(b.size):
        u_i = u0 + alpha[i, :i] @ k[:i]
        rhs = h * model.rate(u_i, t + alpha[i].sum() * h) + h * dense_j @ (big_gamma[i, :i] @ k[:i])
        k[i] = np.linalg.solve(matrix, rhs + big_gamma[i].sum() * h * h * f_t)
    u1 = u0 + b @ k
    if not model.differential[-1]:
        u1[-1] = model.stress_of_step(u1[:-1], u1[-1], u1[-1], 1.0, t + h)
    return u1, stepper.error_norm((b - b_hat) @ k, u0, u1)


@pytest.mark.parametrize("mode", ["elastic", "rigid"])
@pytest.mark.parametrize("name", ["rodas4p", "ros34pw2"])
def test_the_loop_reproduces_a_reference_step(name, mode):
    """One step of the loop (transformed variables, bordered LU) equals :func:`reference_step`.

    The semi-discrete manufactured problem of ``tests/mms.py`` (sand with
    tapping, 12 cells on L = 4, a forcing that depends on t, so ``dF/dt`` and
    every ``gamma_i`` count), one step of h = 0.2 from t = 0.3: the state
    changes by 1.8e-2 relative, and the two steps agree to 1e-10 relative in
    u1 (measured: at most 3.3e-13) and 1e-6 in the error norm (measured: at
    most 1.2e-7; the two difference quotients of dF/dt differ).  One C_ij
    off by 0.1 % moves u1 by 4e-6, a sign of one gamma_i by 1e-4.
    """
    params = make_parameters("sand", "on")
    model = forced_model(params, Field(), 12, kind="semidiscrete", mode=mode)
    stepper = native(model, name)
    t, h = 0.3, 0.2
    u0 = Field().state(model.grid, t)
    if mode == "rigid":
        u0[-1] = model.stress_of_step(u0[:-1], u0[-1], u0[-1], 1.0, t)
    result = stepper.attempt(t, u0, h, stepper.start(t, u0))
    u1, error = reference_step(stepper, t, u0, h)
    assert np.max(np.abs(result.u - u0) / np.abs(u0)) > 1e-4
    np.testing.assert_allclose(result.u, u1, rtol=1e-10, atol=0.0)
    assert result.error == pytest.approx(error, rel=1e-6) and result.error > 0.0
