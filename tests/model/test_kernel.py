"""The compiled kernel against the numpy reference, and the ``numerics.kernel`` key.

Problem: ``LayerModel(kernel="compiled")`` evaluates ``F`` and every block of
``dF/du`` (lower, diag, upper, column, row, corner) by the numba kernel of
:mod:`shearband.model.kernel`; ``kernel="numpy"`` by the numpy functions of
:mod:`shearband.physics`.  They must agree to rounding on every switch of the
model (sand and glass, tapping off and on, source off, a constant
diffusivity, an overburden ``G = 0.5``) and on states that reach every branch
of the physics: a band (every cell flowing), a jammed core (q = 0 in some
cells: below yield with rho = 0), a reversed stress (q < 0), s = 0 (nothing
flows), chi from 1e-3 (Lambda underflows to 0) to 20 at a stress where ``|q|``
passes ``q0`` (no steady state: ``w = 1/chihat = 0``) and lies near it (the
``log1p`` form of ``ln(q0/q)``).  :meth:`LayerModel.rate` (no derivative)
equals the rate returned with the Jacobian, bit for bit, in each evaluation.

Tolerance (measured on these states, 2 cores): the largest difference of an
entry is 6.8e-14 of its block's largest entry, and 2.0e-12 of the entry
itself (the stress row of the jammed core, where ``phi`` just above yield is
a difference of nearly equal numbers).  An entry passes within
``1e-12 max|block| + 1e-11 |entry|``; a missing factor or term is an O(1)
error.  The causes: numpy's vectorized ``exp``, ``log``, ``tanh`` and the C
library's round differently in the last place, and the layer mean ``<q>`` is
summed in another order.
"""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest

from shearband.case.validation import case_from_dict
from shearband.errors import InputError
from shearband.model import kernel as compiled
from shearband.model import layer
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.physics.chihat_table import chihat_table
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state, yield_stress
from shearband.physics.vft import log_rate, reciprocal_chihat_flow

WIDTH = 20.0
CELLS = 16
ATOL = 1e-12  # of the block's largest entry
RTOL = 1e-11  # of the entry
BLOCKS = ("lower", "diag", "upper", "column", "row", "corner")
OPTIONS = {
    "plain": {},
    "source-off": {"source": False},
    "diffusivity": {"diffusivity": 0.3},
    "overburden": {"overburden": 0.5},
}
SCENES = [(m, t) for m in ("sand", "glass") for t in ("off", "on")]


def states(grid: Grid) -> dict[str, tuple[np.ndarray, float]]:
    """``(chi, s)`` reaching every branch (see the module docstring)."""
    y = grid.centres
    bump = np.exp(-((y - 0.4 * grid.width) ** 2) / 8.0)
    ramp = np.geomspace(1.0, 40.0, y.size)
    return {
        "band": (0.1 + 0.12 * bump, 0.46),
        "jammed-core": (0.1 + 0.6 * bump, 0.403),
        "reversed": (0.1 + 0.12 * bump, -0.46),
        "s=0": (0.1 + 0.12 * bump, 0.0),
        "chi-small": (1e-3 * ramp**1.06, 0.6),
        "chi-large": (0.5 * ramp, 3.0),
        "past-q0": (0.5 * ramp, 30.0),
    }


def model(scene: tuple[str, str], options: dict, kernel: str, rigid: bool = False) -> LayerModel:
    loading = RigidLoading(1e-3) if rigid else ElasticLoading(1e-3, 300.0)
    return LayerModel(make_parameters(*scene), Grid(WIDTH, CELLS), loading, c0=1.3, ell=2.0, kernel=kernel, **options)


def mismatch(a: np.ndarray | float, b: np.ndarray | float) -> float:
    """The largest ``|a - b|`` over its tolerance (<= 1 passes), ``b`` the reference."""
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    tol = ATOL * np.max(np.abs(b), initial=0.0) + RTOL * np.abs(b)
    err = np.abs(a - b)
    return float(np.max(np.where(err == 0.0, 0.0, err / np.where(tol > 0.0, tol, 1e-300)), initial=0.0))


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_kernel_matches_the_numpy_reference_in_the_rate_and_every_block(scene, option):
    """``F`` and each Jacobian block of the kernel within the tolerance of numpy's, on every state."""
    fast, ref = model(scene, OPTIONS[option], "compiled"), model(scene, OPTIONS[option], "numpy")
    assert fast.kernel == "compiled" and ref.kernel == "numpy"
    bad = {}
    for name, (chi, s) in states(fast.grid).items():
        u = np.append(chi, s)
        f, jac = fast.rate_and_jacobian(u, 0.0)
        f_ref, jac_ref = ref.rate_and_jacobian(u, 0.0)
        ratios = {"F": mismatch(f, f_ref), "rate": mismatch(fast.rate(u, 0.0), ref.rate(u, 0.0))}
        ratios.update({b: mismatch(getattr(jac, b), getattr(jac_ref, b)) for b in BLOCKS})
        bad.update({(name, k): r for k, r in ratios.items() if not r <= 1.0})
    assert not bad, f"error / tolerance above 1 in {bad}"


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_rate_without_derivatives_is_the_rate_of_the_jacobian_evaluation(scene, kernel):
    """``rate(u)`` (value only) is the ``F`` of ``rate_and_jacobian(u)`` to the last bit, rigid
    and elastic, with an overburden too."""
    for rigid in (False, True):
        for options in ({}, {"overburden": 0.5}, {"source": False}):
            m = model(scene, options, kernel, rigid)
            for name, (chi, s) in states(m.grid).items():
                u = np.append(chi, s)
                np.testing.assert_array_equal(m.rate(u, 0.3), m.rate_and_jacobian(u, 0.3)[0], err_msg=name)


class Always:
    """A chooser that always picks ``variant`` (0: the cells on one thread, 1: on numba's threads)."""

    def __init__(self, variant: int) -> None:
        self.variant = variant
        self.calls = [0, 0]

    def pick(self) -> int:
        return self.variant

    def record(self, variant: int, seconds: float) -> None:
        self.calls[variant] += 1


@pytest.mark.parametrize("option", ["plain", "overburden"])
@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_cells_on_threads_give_the_serial_numbers_to_the_last_bit(scene, option):
    """The cell pass shared among numba's threads gives ``F`` and every block bit for bit as on
    one thread, on every state, on a layer long enough to be split (a run's numbers must not
    depend on which variant the chooser picked)."""
    if compiled.threads() < 2:
        pytest.skip("numba has one thread here")
    grid = Grid(WIDTH, 300)
    runs = {}
    for variant in (0, 1):
        m = LayerModel(make_parameters(*scene), grid, ElasticLoading(1e-3, 300.0), c0=1.3, ell=2.0, **OPTIONS[option])
        m.threads = {False: Always(variant), True: Always(variant)}
        runs[variant] = m
    for name, (chi, s) in states(grid).items():
        u = np.append(chi, s)
        (f0, j0), (f1, j1) = (runs[v].rate_and_jacobian(u, 0.0) for v in (0, 1))
        np.testing.assert_array_equal(f1, f0, err_msg=name)
        np.testing.assert_array_equal(runs[1].rate(u, 0.0), runs[0].rate(u, 0.0), err_msg=name)
        for b in BLOCKS:
            np.testing.assert_array_equal(getattr(j1, b), getattr(j0, b), err_msg=f"{name} {b}")
    assert runs[1].threads[True].calls[1] == len(states(grid)) and runs[0].threads[True].calls[0] > 0


def test_states_reach_every_branch():
    """The states of the comparison flow, jam (q = 0, a cell below yield, rho = 0), reverse,
    underflow (Lambda = 0 at chi = 1e-3), pass q0 and come near it, in the sand without tapping."""
    p = make_parameters("sand", "off")
    st = {name: (local_state(s, chi, p), chi, s) for name, (chi, s) in states(Grid(WIDTH, CELLS)).items()}
    q = {name: v[0].q for name, v in st.items()}
    assert np.all(q["band"] > 0.0)
    jam_chi, jam_s = st["jammed-core"][1:]
    jammed = q["jammed-core"] == 0.0
    assert 1 <= np.sum(jammed) < CELLS and np.all(yield_stress(jam_chi, p)[jammed] > jam_s)
    assert np.all(q["reversed"] < 0.0) and np.all(q["s=0"] == 0.0)
    assert st["chi-small"][0].lam[0] == 0.0 and np.any(q["chi-small"] > 0.0)
    lr = log_rate(q["past-q0"], p)
    assert np.any(lr <= 0.0) and np.any(lr > 0.0)
    near = (np.abs(q["chi-large"]) > 0.5 * p.q0) & (np.abs(q["chi-large"]) < 2.0 * p.q0)
    assert np.any(near & (np.abs(q["chi-large"]) < p.q0)) and np.any(near & (np.abs(q["chi-large"]) > p.q0))


def test_kernel_inverts_chihat_by_newton_where_the_table_does_not_hold():
    """Rates in a segment marked ``exact`` (here: all of them) go to the Newton iteration, which
    agrees with the table and with :func:`reciprocal_chihat_flow` to 1e-12 in ``w`` and its slope."""
    p = make_parameters("sand", "off")
    table = chihat_table(p)
    c = compiled.constants(p, 1.0, 1.0, True, None, table)
    q = np.concatenate([-np.geomspace(1e-300, 1.9, 40), np.geomspace(1e-12, 1.99, 200), [0.0, 2.0, 3.0]])
    w_ref, dw_ref = reciprocal_chihat_flow(q, p)
    for exact in (table.exact, np.ones_like(table.exact)):
        got = np.array(
            [compiled._reciprocal_chihat(v, c, table.rows, table.seg_scale, table.seg_base, exact) for v in q]
        )
        np.testing.assert_allclose(got[:, 0], w_ref, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(got[:, 1], dw_ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(dw_ref)))


def test_kernel_follows_the_parameters_of_the_model():
    """A new ``params`` on the model (the next segment of a schedule) reaches the kernel."""
    on, off = make_parameters("sand", "on"), make_parameters("sand", "off")
    fast, ref = model(("sand", "off"), {}, "compiled"), model(("sand", "on"), {}, "numpy")
    chi, s = states(fast.grid)["jammed-core"]
    u = np.append(chi, s)
    before = fast.rate(u, 0.0)
    fast.params = on
    assert mismatch(fast.rate(u, 0.0), ref.rate(u, 0.0)) <= 1.0
    assert mismatch(before, ref.rate(u, 0.0)) > 1e3  # tapping changes F
    fast.params = off
    np.testing.assert_array_equal(fast.rate(u, 0.0), before)


def test_kernel_falls_back_to_numpy_where_numba_cannot_be_imported(monkeypatch):
    """Without numba ``kernel="compiled"`` runs the numpy reference and says so."""
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba raises ImportError
    monkeypatch.delitem(sys.modules, "shearband.model.kernel")
    assert layer.compiled_kernel() is None
    m = model(("sand", "off"), {}, "compiled")
    assert m.kernel == "numpy"
    chi, s = states(m.grid)["band"]
    u = np.append(chi, s)
    np.testing.assert_array_equal(m.rate(u, 0.0), model(("sand", "off"), {}, "numpy").rate(u, 0.0))
    monkeypatch.undo()
    assert importlib.import_module("shearband.model.kernel") is compiled


def test_unknown_kernel_is_refused():
    with pytest.raises(ValueError, match="kernel must be one of compiled, numpy"):
        model(("sand", "off"), {}, "fortran")


LOADING = {"q": 1e-3, "strain": 0.1}


@pytest.mark.parametrize("given, resolved", [(None, "compiled"), ("compiled", "compiled"), ("numpy", "numpy")])
def test_numerics_kernel_key_reaches_the_model(given, resolved):
    """``numerics.kernel`` (default ``"compiled"``) is the model's evaluation."""
    from shearband.run.simulation import Simulation

    numerics = {} if given is None else {"kernel": given}
    case = case_from_dict({"layer": {"width": 10.0, "cells": 8}, "loading": LOADING, "numerics": numerics})
    assert case.numerics.kernel == resolved
    assert Simulation(case).model.kernel == resolved


def test_bad_numerics_kernel_is_one_line_naming_the_key():
    with pytest.raises(InputError) as err:
        case_from_dict({"loading": LOADING, "numerics": {"kernel": "fortran"}})
    text = str(err.value)
    assert "numerics.kernel" in text and "'compiled', 'numpy'" in text and "\n" not in text


@pytest.mark.parametrize("numba", [True, False], ids=["numba", "no-numba"])
def test_summary_says_which_kernel_ran(numba, monkeypatch):
    """``summary.json`` ``run.kernel``: ``"compiled"``, or ``"numpy"`` where numba is missing."""
    from shearband.run.simulation import Simulation
    from shearband.run.summary import summary

    if not numba:
        monkeypatch.setitem(sys.modules, "numba", None)
        monkeypatch.delitem(sys.modules, "shearband.model.kernel")
    case = case_from_dict({"layer": {"width": 10.0, "cells": 8}, "loading": LOADING})
    sim = Simulation(case)
    out = summary(case, sim, sim.initial_state(), {"status": "finished"}, 0.0, 0)
    assert out["run"]["kernel"] == ("compiled" if numba else "numpy")
