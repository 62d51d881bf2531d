"""The integrator registry: every entry builds a working integrator; names, defaults, errors.

Problems (``shearband.solvers.registry``):

* every registered (backend, name), with every loading it declares, builds
  an integrator for a small layer (12 cells, sand with tapping, the banded
  state ``chi = 0.1 + 0.12 exp(-(y - 8)^2 / 8)`` at the stress carrying
  ``<q> = q_b = 1e-3``) that advances it to t = 2 tau (chi and s change by
  ~3%); the result agrees with a tight reference (bdf2 at rtol 1e-9) to
  1e-3 relative in chi and s (measured: at most 3.1e-4, by the first-order
  schemes and rk23 at the default rtol 1e-4);
* each backend has exactly one default, and ``default_stepper`` names it;
* an unknown name or backend raises KeyError naming what exists;
* ``one_step_schemes()`` are :class:`Stepper` subclasses whose name and
  declared order are those of their entries;
* an entry that needs an extra (FiPy, scikit-sundae) says what is missing,
  naming the module and the extra, only where the module is not found;
* the integrators with loops of their own (scipy_bdf, cvode) end a run
  whose rate always fails (a floating-point error) with a named stop;
* the table holds exactly the integrators a case may name, with their
  loadings, fixed-step support and extras;
* a row made by ``one_step`` takes the scheme's name, order and its
  docstring's first line as summary, and builds a step controller.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import make_loading
from shearband.physics.params import make_parameters
from shearband.solvers import registry
from shearband.solvers.base import Stepper
from shearband.solvers.controller import Controller
from shearband.solvers.settings import SolverSettings, Tolerances

PARAMS = make_parameters("sand", "on")
GRID = Grid(20.0, 12)
CHI = 0.1 + 0.12 * np.exp(-((GRID.centres - 8.0) ** 2) / 8.0)
T_END = 2.0
RIGID = make_loading("rigid", 1e-3)
ENTRIES = [(b, n, mode) for (b, n), e in registry.REGISTRY.items() for mode in e.loadings]


def initial_state(mode: str) -> tuple[LayerModel, np.ndarray]:
    model = LayerModel(PARAMS, GRID, make_loading(mode, 1e-3, 300.0))
    s = RIGID.carried_stress(CHI, PARAMS, 0.46)
    return model, np.append(CHI, s)


def advance(backend: str, name: str, mode: str, **options) -> np.ndarray:
    model, u0 = initial_state(mode)
    integrator = registry.make_integrator(backend, name, model, SolverSettings(Tolerances(**options)))
    state = integrator.initial_state(0.0, u0, 1e-3)
    integrator.advance_to(state, T_END)
    assert state.t == T_END
    return state.u


@pytest.fixture(scope="module")
def references() -> dict[str, np.ndarray]:
    return {mode: advance("native", "bdf2", mode, rtol=1e-9, atol=1e-12) for mode in ("elastic", "rigid")}


@pytest.mark.parametrize("backend, name, mode", ENTRIES, ids=[f"{b}-{n}-{m}" for b, n, m in ENTRIES])
def test_every_entry_advances_a_small_layer(backend, name, mode, references):
    """The integrator of each entry carries the banded layer to t = 2 within 1e-3 of the reference."""
    u = advance(backend, name, mode)
    model, u0 = initial_state(mode)
    model.check(u)
    ref = references[mode]
    assert np.max(np.abs(ref - u0) / np.abs(ref)) > 1e-2  # the layer did change: the check is not vacuous
    np.testing.assert_allclose(u, ref, rtol=1e-3, atol=0.0)


def test_each_backend_has_one_default():
    """Exactly one default per backend; ``default_stepper`` names it; native's is rodas4p (L-stable, 4th order)."""
    assert registry.backends()[0] == "native"
    for backend in registry.backends():
        defaults = [e.name for e in registry.REGISTRY.values() if e.backend == backend and e.default]
        assert defaults == [registry.default_stepper(backend)]
        assert registry.default_stepper(backend) in registry.steppers(backend)
    assert registry.default_stepper("native") == "rodas4p"
    assert registry.default_stepper("fipy") == "bdf2"


def test_unknown_stepper_or_backend_raises_key_error_naming_what_exists():
    """``entry`` and ``make_integrator`` refuse unknown names, listing the backend's steppers."""
    with pytest.raises(KeyError) as info:
        registry.entry("native", "rk45")
    message = str(info.value)
    assert "'rk45'" in message and "'native'" in message
    for name in registry.steppers("native"):
        assert name in message
    model, _ = initial_state("elastic")
    with pytest.raises(KeyError, match="no stepper 'bdf2' for backend 'nope'"):
        registry.make_integrator("nope", "bdf2", model)
    assert "rodas4p" not in registry.steppers("fipy")
    with pytest.raises(KeyError, match="known: backward_euler, bdf2"):
        registry.entry("fipy", "rodas4p")


def test_one_step_schemes_are_steppers_with_their_declared_order():
    """Each one-step scheme is a Stepper subclass; name and order match its registry entry."""
    schemes = registry.one_step_schemes()
    assert {"backward_euler", "bdf2", "crank_nicolson", "forward_euler", "rk23"} <= set(schemes)
    assert "scipy_bdf" not in schemes and "cvode" not in schemes  # they have loops of their own
    for name, cls in schemes.items():
        e = registry.entry("native", name)
        assert issubclass(cls, Stepper) and cls is not Stepper
        assert cls.name == name and e.scheme is cls
        assert isinstance(cls.order, int) and cls.order == e.order >= 1
        assert e.summary and e.summary == cls.__doc__.strip().splitlines()[0]
    assert {n: schemes[n].order for n in ("backward_euler", "bdf2", "crank_nicolson", "forward_euler", "rk23")} == {
        "backward_euler": 1,
        "bdf2": 2,
        "crank_nicolson": 2,
        "forward_euler": 1,
        "rk23": 3,
    }


def test_missing_names_the_module_and_its_extra(monkeypatch):
    """``Entry.missing()``: None where the module is found; else the module and ``pip install 'shearband[extra]'``."""
    import importlib.util

    needing = {name: e for name, e in registry.REGISTRY.items() if e.requires is not None}
    assert {("native", "cvode"), ("fipy", "bdf2")} <= set(needing)
    assert registry.entry("native", "rodas4p").missing() is None
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "sksundae" else real(name, *a))
    message = registry.entry("native", "cvode").missing()
    assert message is not None and "sksundae" in message and "pip install 'shearband[cvode]'" in message
    assert registry.entry("native", "rodas4p").missing() is None
    if real("fipy") is not None:
        assert registry.entry("fipy", "bdf2").missing() is None


@pytest.mark.parametrize("name", ["scipy_bdf", "cvode"])
def test_a_loop_of_its_own_stops_by_name_when_the_rate_always_fails(name, monkeypatch):
    """Every rate and Jacobian raises FloatingPointError: the restarts run out, SolverStopped names it."""
    from shearband.errors import SolverStopped

    if registry.entry("native", name).missing() is not None:
        pytest.skip(registry.entry("native", name).missing())
    model, u0 = initial_state("elastic")
    integrator = registry.make_integrator("native", name, model, SolverSettings(Tolerances()))
    state = integrator.initial_state(0.0, u0, 1e-3)

    def failing(self, u, t):
        raise FloatingPointError("overflow encountered in exp")

    monkeypatch.setattr(LayerModel, "rate", failing)
    monkeypatch.setattr(LayerModel, "rate_and_jacobian", failing)
    with pytest.raises(SolverStopped) as stop:
        integrator.advance_to(state, T_END)
    assert stop.value.reason == "step failed" and "FloatingPointError" in stop.value.detail
    assert state.steps == 0 and state.rejected > 1


def test_the_table_lists_every_integrator_once():
    """The (backend, name) rows, with the loadings, fixed steps and extras a case is checked against."""
    table = {key: (e.loadings, e.fixed_step, e.requires, e.scheme is not None) for key, e in registry.REGISTRY.items()}
    both, elastic = ("elastic", "rigid"), ("elastic",)
    assert table == {
        ("native", "forward_euler"): (both, True, None, True),
        ("native", "rk23"): (both, True, None, True),
        ("native", "backward_euler"): (both, True, None, True),
        ("native", "bdf2"): (both, True, None, True),
        ("native", "crank_nicolson"): (both, True, None, True),
        ("native", "rodas4p"): (both, True, None, True),
        ("native", "ros34pw2"): (both, True, None, True),
        ("native", "scipy_bdf"): (elastic, False, None, False),
        ("native", "cvode"): (elastic, False, ("sksundae", "cvode"), False),
        ("fipy", "backward_euler"): (both, True, ("fipy", "fipy"), False),
        ("fipy", "bdf2"): (both, True, ("fipy", "fipy"), False),
    }
    assert all(key == (e.backend, e.name) and e.summary for key, e in registry.REGISTRY.items())


def test_a_one_step_row_builds_a_controller(monkeypatch):
    """``one_step("test", Dummy)`` in the table: an entry whose build drives the scheme with a Controller."""

    class Dummy(Stepper):
        """A scheme that exists only in this test.

        More text.
        """

        name = "dummy"
        order = 3

    row = registry.one_step("test", Dummy, default=True)
    monkeypatch.setattr(registry, "REGISTRY", {**registry.REGISTRY, ("test", "dummy"): row})
    e = registry.entry("test", "dummy")
    assert (e.order, e.default, e.scheme, e.summary) == (3, True, Dummy, "A scheme that exists only in this test.")
    assert registry.steppers("test") == ("dummy",) and registry.default_stepper("test") == "dummy"
    model, _ = initial_state("elastic")
    built = registry.make_integrator("test", "dummy", model, SolverSettings(Tolerances(rtol=1e-6)))
    assert isinstance(built, Controller) and isinstance(built.stepper, Dummy)
    assert built.stepper.model is model and built.stepper.tol.rtol == 1e-6
