"""The cvode stepper (SUNDIALS CVODE through scikit-sundae): accuracy, tolerance, resume, failures, refusal.

Problems: the localizing benchmark scene, small (sand without tapping,
L = 50, elastic mu = 100, q_b = 1e-3, chi = 0.08 with a 0.02 Gaussian seed
of width 2 at mid-layer) on 60 cells to strain 0.2, through the band's
formation (W falls from 50 to about 4 and grows again).

* the band width W = (sum |q| dy)^2 / sum q^2 dy at every frame (every
  0.01 in strain: W falls from 15 to 2.8 by strain 0.02, then widens to
  8.5) agrees with rodas4p's at rtol 1e-8 to within 1e-3 at rtol 1e-7
  (measured 1.4e-4), the final state to 1e-4 (measured 8.7e-6);
* the error of the final state against that reference falls as rtol
  tightens: 1e-3 -> 1e-5 -> 1e-7 each at least 10x smaller (measured
  3.4e-2, 7.5e-4, 8.7e-6: CVODE's global error is some 100 rtol on this
  scene, rodas4p's about 1 rtol);
* both linear solvers (GMRES on the bordered LU, SuperLU_MT) agree with
  rodas4p as closely;
* the Jacobian given to CVODE is the model's BorderedMatrix over the mass
  in CSC form, entry for entry;
* a run resumed from a frame checkpoint takes the same steps as the
  uninterrupted one (CVODE restarts at every frame);
* a rate that always fails ends the run as a named stop, never a
  traceback; rigid loading is refused;
* where scikit-sundae is not installed, ``load_case`` and ``shearband
  check`` refuse the stepper in one line naming the extra.
"""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from shearband.case.validation import case_from_dict, load_case
from shearband.cli import main
from shearband.errors import InputError, SolverStopped, StepFailed
from shearband.io.checkpoint import read_checkpoint, save_checkpoint
from shearband.model.layer import LayerModel
from shearband.run.simulation import Simulation, strict_arithmetic
from shearband.solvers.settings import StepControl, Tolerances

pytest.importorskip("sksundae")

from shearband.solvers.cvode import Cvode, bordered_pattern, bordered_values  # noqa: E402


def scene(
    stepper: str = "cvode",
    rtol: float = 1e-5,
    cells: int = 60,
    strain: float = 0.2,
    mode: str = "elastic",
    frames: int = 4,
) -> dict:
    return {
        "material": {"preset": "sand"},
        "tapping": {"preset": "off"},
        "layer": {"width": 50.0, "cells": cells},
        "loading": {"q": 1e-3, "mode": mode, "mu": 100.0, "strain": strain},
        "initial": {"chi": 0.08, "perturbation": 0.02, "center": 25.0, "width": 2.0},
        "numerics": {"stepper": stepper, "rtol": rtol, "atol": 1e-4 * rtol},
        "output": {"every": strain / frames},
    }


def widths(frames) -> np.ndarray:
    """W of every frame after the first (the unstressed layer does not flow)."""
    out = []
    for f in frames[1:]:
        q = np.abs(f.fields["q"])
        out.append(q.sum() ** 2 / (q**2).sum())
    return np.array(out) * (50.0 / frames[0].fields["q"].size)


@functools.cache
def final_state(stepper: str, rtol: float) -> tuple[np.ndarray, np.ndarray]:
    """The final state and W at every frame (every 0.01 in strain) of the scene by ``stepper``."""
    sim = Simulation(case_from_dict(scene(stepper, rtol, frames=20)))
    frames = sim.run_in_memory()
    assert len(frames) == len(sim.times)
    return np.append(frames[-1].fields["chi"], frames[-1].stress), widths(frames)


@pytest.fixture(scope="module")
def reference() -> tuple[np.ndarray, np.ndarray]:
    return final_state("rodas4p", 1e-8)


def test_band_width_agrees_with_rodas4p(reference):
    """At rtol 1e-7, W at every frame within 1e-3 of rodas4p's at rtol 1e-8, the final state within 1e-4."""
    u_ref, w_ref = reference
    u, w = final_state("cvode", 1e-7)
    assert w_ref[0] > 10.0 and w_ref.min() < 4.0 and w_ref[-1] > 6.0  # the band forms and widens: not vacuous
    np.testing.assert_allclose(w, w_ref, rtol=1e-3)
    np.testing.assert_allclose(u, u_ref, rtol=1e-4)


def test_error_falls_with_the_tolerance(reference):
    """The final-state error against the reference falls at least 10x per 100x in rtol."""
    u_ref, _ = reference
    errors = [float(np.max(np.abs(final_state("cvode", rtol)[0] / u_ref - 1.0))) for rtol in (1e-3, 1e-5, 1e-7)]
    assert errors[0] > 1e-5  # the loose run is measurably off: the ladder is not vacuous
    assert errors[1] < errors[0] / 10 and errors[2] < errors[1] / 10, errors


def test_both_linear_solvers_agree_with_rodas4p(reference, monkeypatch):
    """GMRES on the bordered LU (the default) and SuperLU_MT on the sparse Jacobian: at rtol 1e-7 each
    within 1e-3 of rodas4p in W and 1e-4 in the final state, and the two runs are not the same run."""
    import shearband.solvers.cvode as module

    u_ref, w_ref = reference
    runs = {}
    for linear in module.LINEAR_SOLVERS:
        monkeypatch.setattr(module, "LINEAR", linear)
        sim = Simulation(case_from_dict(scene("cvode", 1e-7, frames=20)))
        frames = sim.run_in_memory()
        runs[linear] = (
            np.append(frames[-1].fields["chi"], frames[-1].stress),
            widths(frames),
            sim.model.jacobian_evaluations,
        )
        np.testing.assert_allclose(runs[linear][1], w_ref, rtol=1e-3)
        np.testing.assert_allclose(runs[linear][0], u_ref, rtol=1e-4)
    assert not np.array_equal(runs["bordered"][0], runs["sparse"][0])  # two solvers, not one twice
    with pytest.raises(ValueError, match="linear must be one of"):
        Cvode(Simulation(case_from_dict(scene())).model, Tolerances(), StepControl(), linear="lapack")


def test_jacobian_is_the_bordered_matrix_over_the_mass():
    """What CVODE receives: the model's Jacobian scaled by 1/M, in the pattern's CSC order."""
    sim = Simulation(case_from_dict(scene(cells=7)))
    cvode = sim.integrator
    assert isinstance(cvode, Cvode)
    u = sim.initial_u() + np.append(0.01 * np.sin(np.arange(7.0)), 0.3)
    out = np.empty(cvode.pattern.nnz)
    with strict_arithmetic():
        cvode._jac(0.0, u, np.empty(8), out)
    _, jac = sim.model.rate_and_jacobian(u, 0.0)
    dense = jac.to_sparse().toarray() / sim.model.mass[:, None]
    got = cvode.pattern.copy()
    got.data = out
    np.testing.assert_array_equal(got.toarray(), dense)
    pattern, order = bordered_pattern(7)
    assert pattern.nnz == 3 * 7 - 2 + 2 * 7 + 1 and sorted(order) == list(range(pattern.nnz))
    assert bordered_values(jac).size == pattern.nnz


def test_resume_from_a_frame_takes_the_same_steps(tmp_path: Path):
    """The state at frame 2 through a checkpoint, continued by a fresh Simulation: the same final state."""
    case = case_from_dict(scene(rtol=1e-4))
    sim = Simulation(case)
    state = sim.initial_state()
    at_frame = None
    for index in range(1, len(sim.times)):
        state = sim.advance(state, index)
        if index == 2:
            save_checkpoint(tmp_path, state, index + 1, "fingerprint", 0.0)
            at_frame = (state.t, state.steps)
    assert at_frame is not None and 0 < at_frame[1] < state.steps
    other = Simulation(case)
    resumed = read_checkpoint(tmp_path).state
    for index in range(3, len(other.times)):
        resumed = other.advance(resumed, index)
    assert np.array_equal(resumed.u, state.u) and resumed.steps == state.steps
    assert resumed.dt == state.dt


def test_a_rate_that_always_fails_is_a_named_stop(monkeypatch):
    """Every rate evaluation fails: CVODE gives up, the restarts run out, a SolverStopped names the cause."""
    sim = Simulation(case_from_dict(scene(cells=10)))
    state = sim.initial_state()

    def failing(self, u, t):
        raise StepFailed("a test failure")

    monkeypatch.setattr(LayerModel, "rate", failing)
    monkeypatch.setattr(LayerModel, "rate_and_jacobian", failing)
    with pytest.raises(SolverStopped) as stop:
        sim.advance(state, 1)
    assert "a test failure" in stop.value.detail and "CVODE" in stop.value.detail
    assert state.rejected == StepControl().max_retries + 1 and state.steps == 0


def test_rigid_loading_is_refused():
    """CVODE has no mass matrix for the algebraic stress row: validation and the class refuse rigid loading."""
    rigid = scene(mode="rigid")
    rigid["loading"]["q"] = 1e-5  # a rate the initial layer can carry rigidly
    with pytest.raises(InputError, match="numerics.stepper"):
        case_from_dict(rigid)
    rigid["numerics"]["stepper"] = "rodas4p"
    model = Simulation(case_from_dict(rigid)).model
    with pytest.raises(ValueError, match="elastic"):
        Cvode(model, Tolerances(), StepControl())


def test_refused_in_one_line_without_the_extra(tmp_path: Path, monkeypatch, capsys):
    """No scikit-sundae: load_case and ``shearband check`` refuse stepper cvode naming the extra; rodas4p runs."""
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "sksundae" else real(name, *a))
    path = tmp_path / "case.toml"
    path.write_text(
        '[loading]\nq = 1e-3\nstrain = 0.1\n[initial]\nchi = 0.08\nperturbation = 0.02\n[numerics]\nstepper = "cvode"\n'
    )
    with pytest.raises(InputError) as caught:
        load_case(path)
    message = str(caught.value)
    assert "numerics.stepper" in message and "shearband[cvode]" in message and "\n" not in message
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "shearband[cvode]" in err and "Traceback" not in err
    path.write_text(path.read_text().replace('"cvode"', '"rodas4p"'))
    assert main(["check", str(path)]) == 0
