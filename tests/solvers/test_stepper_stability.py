"""Where time steppers fail, and that shearband notices.

* forward Euler beyond its diffusive stability limit ``c0 dy^2 / (2 D_max)``
  blows up and the run stops with a named reason (no NaN in any frame); below
  the limit it is bounded and accurate; adaptive stepping finds the limit;
* FiPy's sweeps fail to converge at too large a step: fixed steps stop,
  adaptive steps are rejected and retried smaller;
* Crank-Nicolson (A- but not L-stable) rings at a sharp band edge where
  bdf2 and backward Euler stay monotone;
* bdf2 stays stable and accurate at 100x the explicit limit.
"""

from __future__ import annotations

import numpy as np
import pytest
from mms import native, run_controller

from shearband.case.validation import case_from_dict
from shearband.errors import SolverStopped, StepFailed
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import RigidLoading
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state
from shearband.run.simulation import Simulation

TAPPED = make_parameters("sand", "on")
SAND = make_parameters("sand", "off")


# --------------------------------------------------------------------------- forward Euler, pure diffusion
DIFF_L, DIFF_N, DIFF_D = 10.0, 40, 0.5
DIFF_GRID = Grid(DIFF_L, DIFF_N)
DIFF_LIMIT = DIFF_GRID.dy**2 / (2.0 * DIFF_D)  # c0 = 1


def diffusion_exact(y, t):
    k1, k3 = np.pi / DIFF_L, 3.0 * np.pi / DIFF_L
    return (
        0.25 + 0.05 * np.cos(k1 * y) * np.exp(-DIFF_D * k1**2 * t) + 0.02 * np.cos(k3 * y) * np.exp(-DIFF_D * k3**2 * t)
    )


def diffusion_model() -> tuple[LayerModel, np.ndarray]:
    model = LayerModel(TAPPED, DIFF_GRID, RigidLoading(0.02), source=False, diffusivity=DIFF_D)
    chi = diffusion_exact(DIFF_GRID.centres, 0.0)
    return model, np.append(chi, model.loading.carried_stress(chi, model.params, 0.55))


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_forward_euler_diffusion_stability_limit(factor):
    """Forward Euler on constant-D diffusion: stable at 0.8x, stopped at 1.2x the limit.

    Problem: ``dchi/dt = D chi_yy`` (D = 0.5, L = 10, N = 40, no source,
    rigid loading), two cosine modes.  The limit is ``dt_c = dy^2/(2D)``
    (the Neumann Laplacian's largest eigenvalue is 4D/dy^2 sin^2(pi(N-1)/2N),
    so the exact limit is 1.0015 dt_c).  At 1.2 dt_c the highest mode is
    amplified by |1 - 2.4| = 1.4 per step from rounding level: after ~110
    steps (measured 114) chi goes negative and the controller stops with
    SolverStopped("step failed", "compactivity left chi > 0 ...").  At
    0.8 dt_c the run of 500 steps stays within the initial range and
    matches the exact series to < 1e-4 (measured 1.3e-5, FE's O(dt) error).
    """
    model, u0 = diffusion_model()
    t_end = 400 * DIFF_LIMIT
    spread = []

    def run():
        return run_controller(
            native(model, "forward_euler"),
            u0,
            t_end,
            dt=factor * DIFF_LIMIT,
            on_step=lambda st: spread.append(np.ptp(st.u[:-1])),
        )

    if factor > 1.0:
        with pytest.raises(SolverStopped) as stop:
            run()
        assert stop.value.reason == "step failed"
        assert "chi > 0" in stop.value.detail or "unstable" in stop.value.detail
        assert 20 < len(spread) < 333  # it took a while to grow from rounding, and did not finish
        assert spread[-1] > 2.0 * spread[0]  # the accepted steps before it were already growing
    else:
        state = run()
        assert state.steps == 500
        assert max(spread) <= spread[0] + 1e-15
        assert np.max(np.abs(state.u[:-1] - diffusion_exact(DIFF_GRID.centres, state.t))) < 1e-4


def test_forward_euler_adaptive_steps_find_the_limit():
    """Adaptive forward Euler started 10x above the limit: rejections, then steps at the limit.

    Problem: as above, adaptive (rtol 1e-4), first step 10 dt_c, to
    t = 400 dt_c.  The error estimate ``dt/2 (f1 - f0)`` sees the unstable
    mode grow: steps are rejected (measured 4) and the accepted steps settle
    at the limit (median dt / dt_c measured 1.006 in [0.8, 1.25]), the
    solution stays accurate (< 1e-4, measured 2.5e-5).
    """
    model, u0 = diffusion_model()
    times = [0.0]
    state = run_controller(
        native(model, "forward_euler", rtol=1e-4, atol=1e-8),
        u0,
        400 * DIFF_LIMIT,
        dt_initial=10 * DIFF_LIMIT,
        on_step=lambda st: times.append(st.t),
    )
    steps = np.diff(times) / DIFF_LIMIT
    assert state.rejected > 0
    assert 0.8 < np.median(steps) < 1.25
    assert np.max(np.abs(state.u[:-1] - diffusion_exact(DIFF_GRID.centres, state.t))) < 1e-4


# --------------------------------------------------------------------------- forward Euler, full model
FLOW_Q = 1e-2
FLOW_SS = steady_state(FLOW_Q, SAND)


def flow_case(stepper: str, dt: float | None = None, rtol: float = 1e-4, mode: str = "rigid"):
    """Sand near its steady flow at q_b = 1e-2 with a 1 % seed: q nearly uniform, so the limit is sharp."""
    numerics = {"stepper": stepper, "rtol": rtol, "atol": 1e-12}
    if dt is not None:
        numerics["dt"] = dt
    return case_from_dict(
        {
            "material": {"preset": "sand"},
            "tapping": {"preset": "off"},
            "layer": {"width": 10.0, "cells": 50},
            "loading": {"q": FLOW_Q, "mode": mode, "strain": 0.5, "s_initial": FLOW_SS.s_over_p},
            "initial": {"chi": FLOW_SS.chi_ss, "perturbation": 0.01, "center": 5.0, "width": 2.0},
            "transport": {"ell": 2.0},
            "numerics": numerics,
            "output": {"every": 0.05},
        }
    )


@pytest.fixture(scope="module")
def flow_reference():
    """The explicit limit ``c0 dy^2 / (2 ell^2 q_max)`` of the flow case and a tight bdf2 solution."""
    sim = Simulation(flow_case("bdf2", rtol=1e-9))
    u0 = sim.initial_u()
    q_max = float(np.max(np.abs(local_state(u0[-1], u0[:-1], SAND).q)))
    limit = sim.case.transport.c0 * sim.grid.dy**2 / (2.0 * sim.case.transport.ell**2 * q_max)
    return limit, sim.run_in_memory()


def frames_until_stopped(sim: Simulation):
    """Frames of a run, and the SolverStopped that ended it early (or None)."""
    state = sim.initial_state()
    frames = [sim.frame(0, state)]
    try:
        for index in range(1, len(sim.times)):
            sim.advance(state, index)
            frames.append(sim.frame(index, state))
    except SolverStopped as stop:
        return frames, stop, state
    return frames, None, state


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_forward_euler_full_model_stability_limit(flow_reference, factor):
    """The full model: forward Euler at 0.8x / 1.2x of ``c0 dy^2 / (2 ell^2 q_max)``.

    Problem: sand, no tapping, rigid loading at q_b = 1e-2 from the
    homogeneous steady state (chi = 0.2354) plus a 0.01 Gaussian seed,
    ell = 2, L = 10, N = 50 (dt_c = 0.459: diffusion, 4 ell^2 q/dy^2 = 4.3,
    dominates the source slope 0.24).  Through Simulation with a fixed
    numerics.dt.  At 1.2 dt_c: SolverStopped("step failed", measured after
    56 steps: chi left > 0), every frame written before it finite.  At
    0.8 dt_c: all frames, final chi within 1e-6 of the bdf2 reference
    (measured 5.5e-9).  (Elastic loading is limited by the stress mode
    ``dt < 2/(mu <dq/ds>)`` long before diffusion, so it is not used here.)
    """
    limit, reference = flow_reference
    sim = Simulation(flow_case("forward_euler", dt=factor * limit))
    frames, stop, state = frames_until_stopped(sim)
    assert all(np.all(np.isfinite(f.fields["chi"])) and np.isfinite(f.stress) for f in frames)
    if factor > 1.0:
        assert stop is not None and stop.reason == "step failed"
        assert len(frames) < len(sim.times)
        assert state.steps > 20
    else:
        assert stop is None and len(frames) == len(reference)
        assert np.max(np.abs(frames[-1].fields["chi"] - reference[-1].fields["chi"])) < 1e-6


@pytest.mark.parametrize("mode", ["rigid", "elastic"])
def test_bdf2_is_stable_far_beyond_the_explicit_limit(flow_reference, mode):
    """bdf2 with a fixed step of 100x the explicit limit: stable and accurate.

    Problem: the flow case of the previous test (rigid and elastic, mu = 300),
    fixed dt = 100 dt_c = 46 (10 steps to strain 0.5; frames every strain
    0.05, so one step per frame).  Stable means: no stop, the error never
    above a quarter of the seed (measured max 1.8e-3 after the first,
    backward-Euler, step: 46 time units, 11 relaxation times 1/0.24), damped by more
    than 100x by the end (measured 1.8e-3 -> 8.3e-7), and the final chi
    within 1e-5 of the bdf2 reference at rtol 1e-9.  (Elastic failed here before the first Newton iterate
    of a step without history became u0 instead of the explicit Euler
    predictor, which put the stress at -12.)
    """
    limit, reference = flow_reference
    sim = Simulation(flow_case("bdf2", dt=100.0 * limit, mode=mode))
    frames, result = sim.run_frames()
    assert result.finished and result.state.steps == 10
    assert len(frames) == len(reference)
    errs = [float(np.max(np.abs(f.fields["chi"] - r.fields["chi"]))) for f, r in zip(frames, reference)]
    print(f"bdf2 at 100x the explicit limit ({mode}): chi error at the frames", " ".join(f"{e:.1e}" for e in errs))
    seed = float(np.ptp(frames[0].fields["chi"]))
    assert max(errs) < 0.25 * seed
    assert errs[-1] < 1e-2 * errs[1]  # the first (backward-Euler) step's error is damped, not amplified
    assert errs[-1] < 1e-5


# --------------------------------------------------------------------------- FiPy sweeps
def fipy_flow_case(dt: float | None = None, dt_initial: float | None = None):
    numerics = {"backend": "fipy", "rtol": 1e-2}
    if dt is not None:
        numerics["dt"] = dt
    if dt_initial is not None:
        numerics["dt_initial"] = dt_initial
    return case_from_dict(
        {
            "material": {"preset": "sand"},
            "tapping": {"preset": "off"},
            "layer": {"width": 20.0, "cells": 20},
            "loading": {"q": 1e-2, "mode": "elastic", "strain": 0.2, "s_initial": 0.5},
            "initial": {"chi": 0.2, "perturbation": 0.02, "center": 10.0, "width": 2.0},
            "numerics": numerics,
            "output": {"every": 0.2},
        }
    )


@pytest.mark.system
def test_fipy_sweeps_fail_at_too_large_a_step():
    """FiPy's sweeps stall at a large step: a fixed step stops, an adaptive one is retried.

    Problem: sand, no tapping, a flowing layer (chi = 0.2 with a 0.02 seed,
    q_b = 1e-2, elastic, 20 cells).  The sweeps are a fixed-point iteration
    with the positive source slope (dS/dchi ~ +0.1) and the diffusivity
    lagged, which contracts slowly or not at all when dt dS/dchi is of order
    one.  Expected and measured: at a fixed dt = 10 the sweeps do not
    converge (SolverStopped "step failed: FiPy sweeps did not converge"),
    while the native Newton converges at the same step; adaptive from
    dt = 10 the failed attempt (its second sweep does not contract) is
    rejected, the controller retries at a quarter of the step, and the run
    completes.
    """
    from shearband.solvers import fipy

    with pytest.raises(SolverStopped) as stop:
        Simulation(fipy_flow_case(dt=10.0)).run_in_memory()
    assert stop.value.reason == "step failed"
    assert "sweeps did not converge" in stop.value.detail

    native_case = fipy_flow_case(dt=10.0)
    data = native_case.data
    data["numerics"]["backend"] = "native"
    data["numerics"]["stepper"] = "backward_euler"
    Simulation(case_from_dict(data)).run_in_memory()  # Newton copes with the same step

    sim = Simulation(fipy_flow_case(dt_initial=10.0))
    stepper = sim.integrator.stepper
    assert isinstance(stepper, fipy.FipyStepper)
    failures: list[tuple[float, str]] = []
    attempt = stepper.attempt

    def recording_attempt(t, u0, dt, history):
        try:
            return attempt(t, u0, dt, history)
        except StepFailed as failure:
            failures.append((dt, failure.reason))
            raise

    stepper.attempt = recording_attempt
    frames, result = sim.run_frames()
    assert len(frames) == len(sim.times)
    assert failures and failures[0][0] == 10.0 and "sweeps did not converge" in failures[0][1]
    assert result.state.rejected >= len(failures)


# --------------------------------------------------------------------------- Crank-Nicolson ringing
def band_edge(n: int = 80, width: float = 20.0) -> tuple[Grid, np.ndarray]:
    """chi = 0.25 on 8 < y < 12 in a layer at 0.1, one transition cell of 0.175 at each edge."""
    grid = Grid(width, n)
    y = grid.centres
    chi = np.full(n, 0.1)
    band = (y > 8.0) & (y < 12.0)
    chi[band] = 0.25
    edges = np.nonzero(np.diff(band.astype(int)))[0]
    chi[edges[0]] = 0.175
    chi[edges[1] + 1] = 0.175
    return grid, chi


def monotonicity_defect(chi: np.ndarray) -> float:
    """How far the left half falls below its running maximum (0 for a profile rising to the centre)."""
    half = chi[: chi.size // 2]
    return float(np.max(np.maximum.accumulate(half) - half))


@pytest.mark.parametrize("problem", ["full", "constant-D"])
def test_crank_nicolson_rings_at_a_sharp_band_edge(problem):
    """Large fixed steps on a sharp band edge: CN oscillates, bdf2 and backward Euler stay monotone.

    Problem: L = 20, N = 80, chi = 0.25 in a band 8 < y < 12 in a layer at
    0.1 with one transition cell, rigid loading at q_b = 1e-3 (sand, no
    tapping).  "full": the whole model with ell = 4 (band diffusivity
    ell^2 q = 0.078, explicit limit dt_c = 0.40); "constant-D": no source,
    D = 0.05 (dt_c = 0.625).  Ten fixed steps of 30 dt_c.  For the stiffest
    diffusion modes CN's amplification (1 - z/2)/(1 + z/2) -> -1 flips their
    sign every step instead of damping them: the profile, symmetric and
    rising monotonically to the band centre, grows spurious extrema.
    Measured over the ten steps: CN total variation up to 1.42x (full) /
    1.6x (constant-D) its initial value and a dip of 0.038 / 0.059 below the
    running maximum on the rising flank; bdf2 and backward Euler: total
    variation never above the initial one and no dip (0 to rounding).
    """
    grid, chi0 = band_edge()
    if problem == "full":
        model = LayerModel(SAND, grid, RigidLoading(1e-3), ell=4.0)
    else:
        model = LayerModel(SAND, grid, RigidLoading(1e-3), source=False, diffusivity=0.05)
    u0 = np.append(chi0, model.loading.carried_stress(chi0, model.params, 0.6))
    if problem == "full":
        q_max = float(np.max(np.abs(local_state(u0[-1], chi0, SAND).q)))
        limit = grid.dy**2 / (2.0 * model.ell**2 * q_max)
    else:
        limit = grid.dy**2 / (2.0 * 0.05)
    tv0 = float(np.sum(np.abs(np.diff(chi0))))
    measured = {}
    for name in ("crank_nicolson", "bdf2", "backward_euler"):
        tv, dip = [], []

        def record(st, tv=tv, dip=dip):
            tv.append(float(np.sum(np.abs(np.diff(st.u[:-1])))) / tv0)
            dip.append(monotonicity_defect(st.u[:-1]))

        run_controller(native(model, name), u0, 10 * 30 * limit, dt=30 * limit, on_step=record)
        measured[name] = (max(tv), max(dip))
    print(problem, {k: (round(a, 3), f"{b:.2e}") for k, (a, b) in measured.items()})
    cn_tv, cn_dip = measured["crank_nicolson"]
    assert cn_tv > 1.3 and cn_dip > 0.02
    for name in ("bdf2", "backward_euler"):
        tv, dip = measured[name]
        assert tv <= 1.0 + 1e-12 and dip < 1e-12, f"{name}: TV {tv}, dip {dip}"
