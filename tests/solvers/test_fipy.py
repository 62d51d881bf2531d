"""Tests of shearband.solvers.fipy: FiPy sweeps against the native backward Euler and BDF2.

Both backends solve the same implicit equations, backward Euler
``M (u1 - u0) = dt F(u1, t + dt)`` or variable-step BDF2
``M (u1 - r) = h F(u1, t + dt)`` (one backward-Euler step of size ``h``
from BDF2's combination ``r`` of ``u0`` and ``u_prev``): the native one by
Newton, the FiPy one by sweeps (FiPy's linear solve of chi with the
coefficients lagged, then the stress).  Each stops when its increment is
below ``newton_tol (|u| + atol)`` (``newton_tol = 1e-10`` by default).
Newton converges quadratically, the sweeps linearly with a contraction well
below 1/2 at these steps, so each step is solved to a few ``newton_tol``;
over the <= 40 steps of a run the two can drift apart by at most ~ steps x
newton_tol ~ 4e-9 (backward Euler and BDF2 damp rather than amplify such
perturbations).  The comparisons therefore ask for 1e-8 relative; a wrong
face average or source linearization differs by ~1e-3, a BDF2 step with
the wrong ``r`` or ``h`` by the time error (~1e-4 here).  These comparisons
use FiPy's tight stop (fixed steps get it from the registry; adaptive runs
set ``sweep_fraction = 0``); the default tolerance-relative stop of
adaptive runs is tested against it at the end.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from mms import Field, forced_model, native, observed_order
from run_helpers import resume_between_frames

from shearband.case.validation import case_from_dict
from shearband.errors import SolverStopped, StepFailed
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters
from shearband.run.simulation import Simulation
from shearband.solvers import registry
from shearband.solvers.base import Tolerances
from shearband.solvers.controller import Controller, StepControl
from shearband.solvers.fipy import FipyBDF2, FipyStepper
from shearband.solvers.implicit import BackwardEuler
from shearband.solvers.settings import SolverSettings, Sweeps

#: The default tolerance-relative stop of adaptive FiPy sweeps (``numerics.sweep_fraction``).
SWEEP_FRACTION = Sweeps().sweep_fraction
#: Relative agreement asked of FiPy against native backward Euler and BDF2 (see module docstring).
AGREEMENT = 1e-8

Q_B = 1e-3


def seeded_case(
    backend: str,
    mode: str = "elastic",
    tapping: str = "off",
    stepper: str = "backward_euler",
    overburden: float = 0.0,
    **numerics,
):
    """A 20-grain layer with a weak spot in the middle: a band forms by strain 0.01."""
    return case_from_dict(
        {
            "loading": {"q": Q_B, "strain": 0.01, "mode": mode},
            "tapping": {"preset": tapping},
            "layer": {"width": 20.0, "cells": 40, "overburden": overburden},
            "initial": {"chi": 0.1, "perturbation": 0.1, "center": 10.0, "width": 2.0},
            "numerics": {"backend": backend, "stepper": stepper, **numerics},
            "output": {"every": 0.0025},
        }
    )


def run(case, tight: bool = False):
    sim = Simulation(case)
    if tight:
        sim.integrator.stepper.sweep_fraction = 0.0
    frames, result = sim.run_frames()
    assert result.finished, result.as_status()
    return sim, frames, result


# --- same step sequence, same answer ------------------------------------------------
@pytest.mark.parametrize(
    "mode, tapping, overburden",
    [
        pytest.param("elastic", "off", 0.0, marks=pytest.mark.slow),  # > 20 s; the others cover it
        ("rigid", "off", 0.0),
        ("elastic", "on", 0.0),
        ("elastic", "off", 0.3),
        ("rigid", "off", 0.3),
        ("elastic", "on", 0.3),
    ],
    ids=["elastic", "rigid", "sand-tapping", "overburden", "overburden-rigid", "overburden-tapping"],
)
def test_fipy_matches_native_backward_euler_on_a_forming_band(mode, tapping, overburden):
    """chi(y) and s at every frame agree to 1e-8 with the same fixed steps (dt = 0.25), also
    under an overburden (G = 0.3: the pressure rises by 30 % from the moving wall to y = 0)."""
    _, fipy_frames, run_f = run(seeded_case("fipy", mode, tapping, dt=0.25, overburden=overburden))
    _, native_frames, run_n = run(seeded_case("native", mode, tapping, dt=0.25, overburden=overburden))
    assert run_f.state.steps == run_n.state.steps == 40
    assert run_f.state.rejected == 0
    # A band has formed: the weak spot flows several times faster than the nominal rate.
    final = fipy_frames[-1]
    assert final.fields["q"].max() > 3.0 * Q_B
    assert final.fields["chi"].max() - final.fields["chi"].min() > 0.05
    assert len(fipy_frames) == len(native_frames) == 5
    for f, n in zip(fipy_frames, native_frames):
        assert f.time == n.time
        np.testing.assert_allclose(f.fields["chi"], n.fields["chi"], rtol=AGREEMENT, atol=0.0)
        assert f.stress == pytest.approx(n.stress, rel=AGREEMENT, abs=0.0)


@pytest.mark.parametrize(
    "mode, overburden", [("elastic", 0.0), ("rigid", 0.0), ("elastic", 0.3)], ids=["elastic", "rigid", "overburden"]
)
def test_fipy_bdf2_matches_native_bdf2_on_a_forming_band(mode, overburden):
    """Adaptive BDF2 (FiPy's tight stop, newton_tol 1e-12): the same accepted steps, frames to 1e-8.

    The controller chooses the steps from the error estimates, so equal step
    sequences (each step time to 1e-8, the same rejections) mean the two
    estimates agree as well as the states.  The run is variable-step (the
    step ratio ranges over [0.22, 2.4] elastic, [0.79, 2.4] rigid), so BDF2's
    ``r`` and ``h`` are not those of constant steps; measured: step times to
    8e-10, frames to 1.2e-11.
    """
    steps: dict[str, list[tuple[float, float]]] = {"fipy": [], "native": []}
    sims, frames, results = {}, {}, {}
    for backend, record in steps.items():
        sims[backend] = Simulation(seeded_case(backend, mode, stepper="bdf2", newton_tol=1e-12, overburden=overburden))
        sims[backend].integrator.stepper.sweep_fraction = 0.0  # FiPy: the tight stop (native: no such thing)
        frames[backend], results[backend] = sims[backend].run_frames(lambda st, rec=record: rec.append((st.t, st.dt)))
    assert isinstance(sims["fipy"].integrator.stepper, FipyBDF2)
    f_state, n_state = results["fipy"].state, results["native"].state
    assert (f_state.steps, f_state.rejected) == (n_state.steps, n_state.rejected)
    assert len(steps["fipy"]) == len(steps["native"]) == f_state.steps > 10
    np.testing.assert_allclose(steps["fipy"], steps["native"], rtol=AGREEMENT, atol=0.0)
    dts = np.array(steps["native"])[:, 1]
    assert np.max(dts[1:] / dts[:-1]) > 1.5 and np.min(dts[1:] / dts[:-1]) < 0.9  # truly variable steps
    final = frames["fipy"][-1]
    assert final.fields["q"].max() > 3.0 * Q_B
    assert final.fields["chi"].max() - final.fields["chi"].min() > 0.05
    assert len(frames["fipy"]) == len(frames["native"]) == 5
    for f, n in zip(frames["fipy"], frames["native"]):
        assert f.time == n.time
        np.testing.assert_allclose(f.fields["chi"], n.fields["chi"], rtol=AGREEMENT, atol=0.0)
        assert f.stress == pytest.approx(n.stress, rel=AGREEMENT, abs=0.0)


# --- order in time ---------------------------------------------------------------------
@pytest.mark.slow  # 150 fixed FiPy steps of 100 tight sweeps per scheme: > 20 s each
@pytest.mark.parametrize("name, low, high", [("backward_euler", 0.85, 1.15), ("bdf2", 1.8, 2.3)])
def test_fipy_time_order_by_refinement(name, low, high):
    """Fixed steps dt = T/n, n = 10..80, on the semi-discrete MMS: error ~ dt^order.

    Problem: that of ``test_time_order`` in ``test_mms.py`` (8 cells, sand
    with tapping, elastic mu = 10, q_b = 0.02, ell = 1, the field of
    ``tests/mms.py`` with w = 2, T = 2; the forcing makes the grid values
    u*(t) exact, so only the time error is left), built through the
    registry with ``numerics.dt``.  Expected order 1 (backward_euler) and 2
    (bdf2, its first step backward Euler, whose local error O(dt^2) does not
    spoil the global order); measured 0.99 and 2.12 (local slopes 2.19,
    2.14, 2.00).  Each error also equals the native scheme's at the same
    steps (measured to 6e-9 relative).
    """
    field, t_end = Field(w=2.0), 2.0
    h, errs = [], []
    for n in (10, 20, 40, 80):
        dt = t_end / n
        errors = []
        for backend in ("fipy", "native"):
            model = forced_model(make_parameters("sand", "on"), field, 8, kind="semidiscrete", mu=10.0, ell=1.0)
            u0 = field.state(model.grid, 0.0)
            if backend == "fipy":
                settings = SolverSettings(
                    Tolerances(atol=1e-12, newton_tol=1e-12),
                    StepControl(dt_fixed=dt),
                    Sweeps(max_sweeps=100, sweep_tol=1e-12),
                )
                integrator = registry.make_integrator("fipy", name, model, settings)
                assert integrator.stepper.sweep_fraction == 0.0  # fixed steps: the tight stop
            else:
                integrator = Controller(native(model, name), StepControl(dt_fixed=dt))
            state = integrator.initial_state(0.0, u0, dt)
            integrator.advance_to(state, t_end)
            assert state.steps == n and state.t == t_end
            errors.append(float(np.max(np.abs(state.u - field.state(model.grid, t_end)))))
        assert errors[0] == pytest.approx(errors[1], rel=1e-6)
        h.append(dt)
        errs.append(errors[0])
    observed = observed_order(h, errs)
    print(f"fipy {name}: time order {observed:.3f} (errors {errs[0]:.3g} .. {errs[-1]:.3g})")
    assert low <= observed <= high, f"fipy {name}: order {observed:.3f} ({errs})"


# --- the registry ----------------------------------------------------------------------
def test_registry_builds_both_fipy_steppers_and_bdf2_is_the_default():
    """``("fipy", "bdf2")`` is the FiPy default (order 2, fixed steps, both loadings); each name builds its class."""
    assert registry.steppers("fipy") == ("backward_euler", "bdf2")
    assert registry.default_stepper("fipy") == "bdf2"
    for name, cls, order in (("backward_euler", FipyStepper, 1), ("bdf2", FipyBDF2, 2)):
        e = registry.entry("fipy", name)
        assert (e.order, e.fixed_step, e.loadings, e.default) == (order, True, ("elastic", "rigid"), name == "bdf2")
        assert cls.name == name and cls.order == order
        model = LayerModel(make_parameters("sand", "off"), Grid(20.0, 12), ElasticLoading(Q_B, 300.0))
        sweeps = Sweeps(max_sweeps=7, sweep_tol=1e-9, sweep_fraction=0.05)
        built = registry.make_integrator("fipy", name, model, SolverSettings(sweeps=sweeps))
        assert isinstance(built, Controller) and type(built.stepper) is cls
        assert (built.stepper.max_sweeps, built.stepper.sweep_tol, built.stepper.sweep_fraction) == (7, 1e-9, 0.05)
        fixed = registry.make_integrator(
            "fipy", name, model, SolverSettings(control=StepControl(dt_fixed=0.1), sweeps=sweeps)
        )
        assert fixed.stepper.sweep_fraction == 0.0  # fixed steps: tight sweeps
    assert FipyBDF2.max_step_ratio == 2.4 and FipyStepper.max_step_ratio == np.inf
    case = case_from_dict(
        {
            "loading": {"q": Q_B, "strain": 0.01},
            "layer": {"width": 20.0, "cells": 12},
            "initial": {"chi": 0.1, "perturbation": 0.1},
            "numerics": {"backend": "fipy"},
        }
    )
    assert case.numerics.stepper == "bdf2"
    assert type(Simulation(case).integrator.stepper) is FipyBDF2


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
    "source, diffusivity, forced, rigid, overburden",
    [
        (True, None, False, False, 0.0),
        (False, None, False, False, 0.0),
        (False, 0.3, False, False, 0.0),
        (True, 0.3, False, False, 0.0),
        (True, None, True, False, 0.0),
        (True, None, True, True, 0.0),
        (True, None, False, False, 0.5),
        (True, None, True, True, 0.5),
    ],
    ids=[
        "full",
        "no-source",
        "linear-diffusion",
        "constant-D",
        "forced",
        "forced-rigid",
        "overburden",
        "overburden-forced-rigid",
    ],
)
def test_one_step_equals_native_backward_euler(source, diffusivity, forced, rigid, overburden):
    """One step from a banded state: u1, the error estimate and the history agree.

    Both backends put the stress back through the one stress row of the
    loading, so rigid loading with a forcing of that row is the same step too.
    """
    p = make_parameters("sand", "off")
    grid = Grid(20.0, 40)
    # the rigid row's forcing shifts the carried rate: keep it below the layer's capacity
    forcing = smooth_forcing(grid, 0.2 * Q_B if rigid else 2e-2) if forced else None
    loading = RigidLoading(Q_B) if rigid else ElasticLoading(Q_B, 300.0)
    model = LayerModel(p, grid, loading, forcing=forcing, source=source, diffusivity=diffusivity, overburden=overburden)
    tol = Tolerances(newton_tol=1e-12)
    u0, dt = localized_state(grid), 0.2
    if rigid:
        u0[-1] = model.stress_of_step(u0[:-1], u0[-1], u0[-1], 1.0, 0.0)
    native, fipy = BackwardEuler(model, tol), FipyStepper(model, tol)  # sweep_fraction 0: tight
    history = native.start(0.0, u0)
    a = native.attempt(0.0, u0, dt, history)
    b = fipy.attempt(0.0, u0, dt, history)
    assert np.max(np.abs(b.u - u0) / u0) > 1e-4  # the step does something
    np.testing.assert_allclose(b.u, a.u, rtol=1e-10, atol=0.0)
    assert b.error == pytest.approx(a.error, rel=1e-8)
    np.testing.assert_allclose(b.history.F, a.history.F, rtol=1e-6, atol=1e-12)
    assert b.history.dt_prev == dt and b.history.u_prev is u0
    assert b.newton_iterations >= 2


# --- the homogeneous steady state ----------------------------------------------------
@pytest.mark.parametrize("tight", [pytest.param(True, marks=pytest.mark.slow), False], ids=["tight", "default"])
def test_uniform_layer_reaches_the_homogeneous_steady_state(tight):
    """A resolved uniform layer at q = 1e-2 settles on steady_state(q) by strain 2.5.

    To 1e-8 with the tight stop; with the default tolerance-relative stop
    (rtol 1e-4) to 1e-5, a tenth of rtol (measured 2.5e-6: each step's
    sweeps stop once the iteration error is a fraction of the tolerance).
    """
    q = 1e-2
    case = case_from_dict(
        {
            "loading": {"q": q, "strain": 2.5},
            "layer": {"width": 20.0, "cells": 10, "resolve": True},
            "initial": {"chi": 0.25},
            "numerics": {"backend": "fipy"},
            "output": {"every": 0.5},
        }
    )
    sim, frames, _ = run(case, tight)
    assert sim.grid.cells == 10  # resolved: the FiPy grid is used, not the 0D shortcut
    ss = steady_state(q, case.params)
    chi, s = frames[-1].fields["chi"], frames[-1].stress
    close = 1e-8 if tight else 0.1 * case.numerics.rtol
    np.testing.assert_allclose(chi, ss.chi_ss, rtol=close, atol=0.0)
    assert s == pytest.approx(ss.s_over_p, rel=close)
    # ... from far away: chi starts 6 % off and the stress at 0.
    assert abs(frames[0].fields["chi"][0] / ss.chi_ss - 1.0) > 0.05 and frames[0].stress == 0.0


# --- too large a step ------------------------------------------------------------------
def test_unconverged_sweeps_are_rejected_and_retried():
    """Few sweeps (tight stop) and a huge first step: attempts fail, the controller shrinks dt, the run ends."""
    case = seeded_case("fipy", dt_initial=2.0, max_sweeps=5).updated({"loading.strain": 0.002, "output.every": 0.002})
    sim = Simulation(case)
    stepper = sim.integrator.stepper
    stepper.sweep_fraction = 0.0
    failures = []
    attempt = stepper.attempt

    def recording_attempt(*args, **kwargs):
        try:
            return attempt(*args, **kwargs)
        except StepFailed as failure:
            failures.append(failure.reason)
            raise

    stepper.attempt = recording_attempt
    frames, result = sim.run_frames()
    assert result.finished and result.state.rejected > 0
    assert failures and all("FiPy sweeps did not converge in 5 sweeps" in r for r in failures)
    assert frames[-1].time == pytest.approx(2.0)
    assert np.all(np.isfinite(frames[-1].fields["chi"]))


def test_fixed_step_too_large_stops_the_run():
    """With a fixed step at which the sweeps do not contract, the run stops at the second sweep and says why."""
    case = seeded_case("fipy", dt=25.0).updated({"loading.strain": 0.05, "output.every": 0.05})
    with pytest.raises(SolverStopped) as info:
        Simulation(case).run_in_memory()
    assert info.value.reason == "step failed"
    assert "FiPy sweeps did not converge: not contracting at sweep 2" in info.value.detail
    assert "dt = 25" in info.value.detail


# --- FiPy stays out of the native backend ---------------------------------------------
def test_native_backend_does_not_import_fipy():
    code = (
        "import sys\n"
        "from shearband.case.validation import case_from_dict\n"
        "from shearband.run.simulation import Simulation\n"
        "case = case_from_dict({'loading': {'q': 1e-3, 'strain': 0.001}, 'layer': {'width': 20.0, 'cells': 20},\n"
        "    'initial': {'chi': 0.1, 'perturbation': 0.1, 'center': 10.0}})\n"
        "Simulation(case).run_in_memory()\n"
        "print('fipy' in sys.modules, 'pyvista' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]


# --- the stop tied to the error tolerance, the implicit positive slope ---------------
def forming_band_attempts(mode: str = "elastic"):
    """The BDF2 attempts of a tight adaptive FiPy run of the seeded band: (model, tol, [(args, sweeps)])."""
    sim = Simulation(seeded_case("fipy", mode, stepper="bdf2"))
    stepper = sim.integrator.stepper
    stepper.sweep_fraction = 0.0
    attempts = []
    attempt = stepper.attempt

    def recording_attempt(t, u0, dt, history):
        result = attempt(t, u0, dt, history)
        if history.u_prev is not None:
            attempts.append(((t, u0.copy(), dt, history), result.newton_iterations))
        return result

    stepper.attempt = recording_attempt
    sim.run_in_memory()
    return stepper.model, stepper.tol, attempts


def hardest(attempts):
    """The attempt that took the most tight sweeps."""
    return max(attempts, key=lambda a: a[1])[0]


def wrms(a: np.ndarray, b: np.ndarray, tol: Tolerances) -> float:
    return float(np.sqrt(np.mean(((a - b) / (tol.atol + tol.rtol * np.abs(b))) ** 2)))


@pytest.mark.parametrize("mode", ["elastic", "rigid"])
def test_tolerance_relative_stop_is_cheaper_and_within_a_fraction_of_the_tolerance(mode):
    """The forming band's hardest BDF2 step: the stop at 0.2 of the error tolerance against the tight one.

    Fresh steppers (no carried rate), the same step: the tolerance-relative
    stop takes at most half the sweeps, and its u1 is within
    ``SWEEP_FRACTION`` of the tight u1 in the weighted RMS norm of the error
    test (the iteration error it allows), its error estimate within 0.1.
    """
    model, tol, attempts = forming_band_attempts(mode)
    args = hardest(attempts)
    tight = FipyBDF2(model, tol).attempt(*args)
    loose = FipyBDF2(model, tol, sweeps=Sweeps(sweep_fraction=SWEEP_FRACTION)).attempt(*args)
    print(
        f"{mode}: sweeps {tight.newton_iterations} tight, {loose.newton_iterations} tolerance-relative; "
        f"difference {wrms(loose.u, tight.u, tol):.3g} x tolerance"
    )
    assert tight.newton_iterations >= 6
    assert 2 <= loose.newton_iterations <= tight.newton_iterations // 2
    assert wrms(loose.u, tight.u, tol) <= SWEEP_FRACTION
    assert abs(loose.error - tight.error) <= 0.1


@pytest.mark.slow  # every forming-band BDF2 attempt twice, tight: > 20 s
def test_the_implicit_positive_slope_cuts_the_tight_sweeps(monkeypatch):
    """The forming band's BDF2 steps, tight stop: the implicit positive source slope takes fewer
    sweeps in all than plain Picard with only ``min(S', 0)`` implicit, to the same u1."""
    from shearband.solvers import fipy

    model, tol, attempts = forming_band_attempts()
    results: dict[str, list] = {"implicit slope": [], "explicit slope": []}
    for args, _ in attempts:
        results["implicit slope"].append(FipyBDF2(model, tol).attempt(*args))
    monkeypatch.setattr(fipy, "POSITIVE_SLOPE", 0.0)
    for args, _ in attempts:
        results["explicit slope"].append(FipyBDF2(model, tol).attempt(*args))
    totals = {k: sum(r.newton_iterations for r in v) for k, v in results.items()}
    print(f"sweeps over {len(attempts)} BDF2 attempts: {totals}")
    assert totals["explicit slope"] > totals["implicit slope"]
    for other, plain in zip(results["explicit slope"], results["implicit slope"]):
        np.testing.assert_allclose(other.u, plain.u, rtol=1e-9, atol=0.0)


def test_default_adaptive_run_carries_the_rate_and_stays_accurate():
    """Default numerics (tolerance-relative stop): fewer than 2 sweeps per attempt, some of one sweep
    (the carried rate), and chi as close to a tight native reference (rtol 1e-7) as the tight FiPy run.

    Measured: 1.57 sweeps per attempt (tight: ~8); largest chi error over the frames 4.5e-4 (tight
    3.8e-4, both the time error of rtol 1e-4).
    """
    counts: list[int] = []
    sim = Simulation(seeded_case("fipy", stepper="bdf2"))
    stepper = sim.integrator.stepper
    assert stepper.sweep_fraction == SWEEP_FRACTION
    solve = stepper._solve

    def recording_solve(*args):
        u, sweeps, carry = solve(*args)
        counts.append(sweeps)
        return u, sweeps, carry

    stepper._solve = recording_solve
    frames = sim.run_in_memory()
    _, tight_frames, _ = run(seeded_case("fipy", stepper="bdf2"), tight=True)
    _, reference, _ = run(seeded_case("native", stepper="bdf2", rtol=1e-7))

    def error(fr) -> float:
        return max(float(np.max(np.abs(f.fields["chi"] / r.fields["chi"] - 1.0))) for f, r in zip(fr, reference))

    print(f"sweeps per attempt {np.mean(counts):.2f}; chi error {error(frames):.3g}, tight {error(tight_frames):.3g}")
    assert np.mean(counts) < 2.0 and 1 in counts and max(counts) > 1
    assert len(frames) == len(tight_frames) == len(reference) == 5
    assert error(frames) <= 1.5 * error(tight_frames)


def test_resume_between_frames_is_exact_with_the_carried_sweep_rate(tmp_path):
    """The sweeps' contraction rate travels in the step history: a state taken between frames,
    through ``save_checkpoint``/``read_checkpoint`` and a new Simulation (a fresh FiPy stepper),
    ends bit for bit where the uninterrupted default run does."""
    state, mid, resumed = resume_between_frames(seeded_case("fipy", stepper="bdf2"), 12, tmp_path)
    assert mid.history.stepper.sweep_rate is not None
    assert resumed.steps > 12
    assert np.array_equal(resumed.u, state.u)
    assert (resumed.dt, resumed.steps, resumed.rejected) == (state.dt, state.steps, state.rejected)
