"""Tests of shearband.solvers.fipy: FiPy sweeps against the native backward Euler.

Both backends solve the same backward-Euler equations
``M (u1 - u0) = dt F(u1, t + dt)``: the native one by Newton, the FiPy one by
sweeps (FiPy's linear solve of chi with the coefficients lagged, then the
stress).  Each stops when its increment is below ``newton_tol (|u| + atol)``
(``newton_tol = 1e-10`` by default).  Newton converges quadratically, the
sweeps linearly with a contraction well below 1/2 at these steps, so each
step is solved to a few ``newton_tol``; over the <= 40 steps of a run the
two can drift apart by at most ~ steps x newton_tol ~ 4e-9 (backward Euler
damps rather than amplifies such perturbations).  The comparisons therefore
ask for 1e-8 relative; a wrong face average or source linearization differs
by ~1e-3.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from shearband.errors import SolverStopped, StepFailed
from shearband.io.case import case_from_dict
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters
from shearband.run.simulation import Simulation
from shearband.solvers.base import Tolerances
from shearband.solvers.fipy import FipyStepper
from shearband.solvers.implicit import BackwardEuler

#: Relative agreement asked of FiPy against native backward Euler (see module docstring).
AGREEMENT = 1e-8

Q_B = 1e-3


def seeded_case(backend: str, mode: str = "elastic", tapping: str = "off", **numerics):
    """A 20-grain layer with a weak spot in the middle: a band forms by strain 0.01."""
    stepper = {"stepper": "backward_euler"} if backend == "native" else {}
    return case_from_dict({
        "loading": {"q": Q_B, "strain": 0.01, "mode": mode},
        "tapping": {"preset": tapping},
        "layer": {"width": 20.0, "cells": 40},
        "initial": {"chi": 0.1, "perturbation": 0.1, "center": 10.0, "width": 2.0},
        "numerics": {"backend": backend, **stepper, **numerics},
        "output": {"every": 0.0025},
    })


def run(case):
    sim = Simulation(case)
    return sim, sim.run_in_memory()


# --- same step sequence, same answer ------------------------------------------------
@pytest.mark.parametrize("mode, tapping", [("elastic", "off"), ("rigid", "off"), ("elastic", "on")],
                         ids=["elastic", "rigid", "sand-tapping"])
def test_fipy_matches_native_backward_euler_on_a_forming_band(mode, tapping):
    """chi(y) and s at every frame agree to 1e-8 with the same fixed steps (dt = 0.25)."""
    sim_f, fipy_frames = run(seeded_case("fipy", mode, tapping, dt=0.25))
    sim_n, native_frames = run(seeded_case("native", mode, tapping, dt=0.25))
    assert sim_f.final_state.steps == sim_n.final_state.steps == 40
    assert sim_f.final_state.rejected == 0
    # A band has formed: the weak spot flows several times faster than the nominal rate.
    final = fipy_frames[-1]
    assert final.fields["q"].max() > 3.0 * Q_B
    assert final.fields["chi"].max() - final.fields["chi"].min() > 0.05
    assert len(fipy_frames) == len(native_frames) == 5
    for f, n in zip(fipy_frames, native_frames):
        assert f.time == n.time
        np.testing.assert_allclose(f.fields["chi"], n.fields["chi"], rtol=AGREEMENT, atol=0.0)
        assert f.stress == pytest.approx(n.stress, rel=AGREEMENT, abs=0.0)


# --- one step, every switch of the model ---------------------------------------------
def localized_state(grid: Grid) -> np.ndarray:
    y = grid.centres
    chi = 0.1 + 0.12 * np.exp(-((y - 0.4 * grid.width) ** 2) / 8.0)
    return np.append(chi, 0.46)


def smooth_forcing(grid: Grid, f_s: float = 2e-2):
    def forcing(t):
        return 1e-3 * (1.0 + t) * np.cos(np.pi * grid.centres / grid.width), f_s
    return forcing


@pytest.mark.parametrize(
    "source, diffusivity, forced, rigid",
    [(True, None, False, False), (False, None, False, False), (False, 0.3, False, False),
     (True, 0.3, False, False), (True, None, True, False), (True, None, True, True)],
    ids=["full", "no-source", "linear-diffusion", "constant-D", "forced", "forced-rigid"],
)
def test_one_step_equals_native_backward_euler(source, diffusivity, forced, rigid):
    """One step from a banded state: u1, the error estimate and the history agree.

    Both backends put the stress back through the one stress row of the
    loading, so rigid loading with a forcing of that row is the same step too.
    """
    p = make_parameters("sand", "off")
    grid = Grid(20.0, 40)
    # the rigid row's forcing shifts the carried rate: keep it below the layer's capacity
    forcing = smooth_forcing(grid, 0.2 * Q_B if rigid else 2e-2) if forced else None
    loading = RigidLoading(Q_B) if rigid else ElasticLoading(Q_B, 300.0)
    model = LayerModel(p, grid, loading, forcing=forcing, source=source, diffusivity=diffusivity)
    tol = Tolerances(newton_tol=1e-12)
    u0, dt = localized_state(grid), 0.2
    if rigid:
        u0[-1] = model.stress_of_step(u0[:-1], u0[-1], u0[-1], 1.0, 0.0)
    native, fipy = BackwardEuler(model, tol), FipyStepper(model, tol)
    history = native.start(0.0, u0)
    a = native.attempt(0.0, u0, dt, history)
    b = fipy.attempt(0.0, u0, dt, history)
    assert np.max(np.abs(b.u - u0) / u0) > 1e-4  # the step does something
    np.testing.assert_allclose(b.u, a.u, rtol=1e-10, atol=0.0)
    assert b.error == pytest.approx(a.error, rel=1e-8)
    np.testing.assert_allclose(b.history["F"], a.history["F"], rtol=1e-6, atol=1e-12)
    assert b.history["dt_prev"] == dt and b.history["u_prev"] is u0
    assert b.newton_iterations >= 2


# --- the homogeneous steady state ----------------------------------------------------
def test_uniform_layer_reaches_the_homogeneous_steady_state():
    """A resolved uniform layer at q = 1e-2 settles on steady_state(q) to 1e-8 by strain 2.5."""
    q = 1e-2
    case = case_from_dict({
        "loading": {"q": q, "strain": 2.5},
        "layer": {"width": 20.0, "cells": 10, "resolve": True},
        "initial": {"chi": 0.25},
        "numerics": {"backend": "fipy"},
        "output": {"every": 0.5},
    })
    sim, frames = run(case)
    assert sim.grid.cells == 10  # resolved: the FiPy grid is used, not the 0D shortcut
    ss = steady_state(q, case.params)
    chi, s = frames[-1].fields["chi"], frames[-1].stress
    np.testing.assert_allclose(chi, ss.chi_ss, rtol=1e-8, atol=0.0)
    assert s == pytest.approx(ss.s_over_p, rel=1e-8)
    # ... from far away: chi starts 6 % off and the stress at 0.
    assert abs(frames[0].fields["chi"][0] / ss.chi_ss - 1.0) > 0.05 and frames[0].stress == 0.0


# --- too large a step ------------------------------------------------------------------
def test_unconverged_sweeps_are_rejected_and_retried():
    """Few sweeps and a huge first step: attempts fail, the controller shrinks dt, the run ends."""
    case = seeded_case("fipy", dt_initial=2.0, max_sweeps=5).updated({"loading.strain": 0.002,
                                                                      "output.every": 0.002})
    sim = Simulation(case)
    stepper = sim.integrator.stepper
    failures = []
    attempt = stepper.attempt

    def recording_attempt(*args, **kwargs):
        try:
            return attempt(*args, **kwargs)
        except StepFailed as failure:
            failures.append(failure.reason)
            raise

    stepper.attempt = recording_attempt
    frames = sim.run_in_memory()
    assert sim.final_state.rejected > 0
    assert failures and all("FiPy sweeps did not converge in 5 sweeps" in r for r in failures)
    assert frames[-1].time == pytest.approx(2.0)
    assert np.all(np.isfinite(frames[-1].fields["chi"]))


def test_fixed_step_too_large_stops_the_run():
    """With a fixed step at which the sweeps stall, the run stops and says why."""
    case = seeded_case("fipy", dt=25.0).updated({"loading.strain": 0.05, "output.every": 0.05})
    with pytest.raises(SolverStopped) as info:
        Simulation(case).run_in_memory()
    assert info.value.reason == "step failed"
    assert "FiPy sweeps did not converge in 50 sweeps" in info.value.detail
    assert "dt = 25" in info.value.detail


# --- FiPy stays out of the native backend ---------------------------------------------
def test_native_backend_does_not_import_fipy():
    code = (
        "import sys\n"
        "from shearband.io.case import case_from_dict\n"
        "from shearband.run.simulation import Simulation\n"
        "case = case_from_dict({'loading': {'q': 1e-3, 'strain': 0.001}, 'layer': {'width': 20.0, 'cells': 20},\n"
        "    'initial': {'chi': 0.1, 'perturbation': 0.1, 'center': 10.0}})\n"
        "Simulation(case).run_in_memory()\n"
        "print('fipy' in sys.modules, 'pyvista' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]
