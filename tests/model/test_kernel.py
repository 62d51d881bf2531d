"""The compiled kernel against the numpy reference, and the ``numerics.kernel`` key.

Problem: ``LayerModel`` evaluates ``F`` and every block of ``dF/du`` (lower,
diag, upper, column, row, corner) by the compiled kernel of
:mod:`shearband.model.kernel`, and its cell fields (``flow``, ``source_terms``)
by the same compiled cell functions over arrays; the numpy reference of
``tests/reference`` (the readable formulation) must agree with both to
rounding on every switch of the model (sand and glass, tapping off and on,
source off, a constant diffusivity, an overburden ``G = 0.5``) and on states
that reach every branch of the physics: a band (every cell flowing), a jammed
core (q = 0 in some cells: below yield with rho = 0), a reversed stress
(q < 0), s = 0 (nothing flows), chi from 1e-3 (Lambda underflows to 0) to 20
at a stress where ``|q|`` passes ``q0`` (no steady state: ``w = 1/chihat = 0``)
and lies near it (the ``log1p`` form of ``ln(q0/q)``).
:meth:`LayerModel.rate` (no derivative) equals the rate returned with the
Jacobian, bit for bit, in each evaluation.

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

import numpy as np
import pytest
from reference import layer as ref_layer
from reference import physics as ref

from shearband.case.validation import case_from_dict
from shearband.errors import InputError
from shearband.model import kernel as compiled
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.physics import cell
from shearband.physics.chihat_table import chihat_table
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state, yield_stress
from shearband.physics.vft import log_rate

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


def model(scene: tuple[str, str], options: dict, rigid: bool = False, cells: int = CELLS, **kw) -> LayerModel:
    loading = RigidLoading(1e-3) if rigid else ElasticLoading(1e-3, 300.0)
    return LayerModel(make_parameters(*scene), Grid(WIDTH, cells), loading, c0=1.3, ell=2.0, **options, **kw)


def mismatch(a: np.ndarray | float, b: np.ndarray | float, atol: float = ATOL) -> float:
    """The largest ``|a - b|`` over its tolerance (<= 1 passes), ``b`` the reference."""
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    tol = atol * np.max(np.abs(b), initial=0.0) + RTOL * np.abs(b)
    err = np.abs(a - b)
    return float(np.max(np.where(err == 0.0, 0.0, err / np.where(tol > 0.0, tol, 1e-300)), initial=0.0))


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_kernel_matches_the_numpy_reference_in_the_rate_and_every_block(scene, option):
    """``F`` and each Jacobian block of the kernel within the tolerance of the reference's, on every state."""
    fast = model(scene, OPTIONS[option])
    assert fast.kernel == "compiled"
    bad = {}
    for name, (chi, s) in states(fast.grid).items():
        u = np.append(chi, s)
        f, jac = fast.rate_and_jacobian(u, 0.0)
        f_ref, jac_ref = ref_layer.rate_and_jacobian(fast, u, 0.0)
        ratios = {"F": mismatch(f, f_ref), "rate": mismatch(fast.rate(u, 0.0), f_ref)}
        ratios.update({b: mismatch(getattr(jac, b), getattr(jac_ref, b)) for b in BLOCKS})
        bad.update({(name, k): r for k, r in ratios.items() if not r <= 1.0})
    assert not bad, f"error / tolerance above 1 in {bad}"


FIELDS = ("lam", "m", "q", "gamma", "xi", "dq_ds", "dq_dchi", "dgamma_ds", "dgamma_dchi", "dxi_dgamma")
#: ``dGamma/dchi = 2 C0 u T_chi (1 - dm/dT)`` carries ``T_chi = -(1 - T^2) x/chi``, whose ``1 - T^2``
#: is mostly rounding once T is within 1e-10 of 1 (the compact cells at s = 0.46), in both
#: evaluations: measured 5.4e-11 of the field's largest entry (every other field: 2.1e-13).
FIELD_ATOL = {"dgamma_dchi": 1e-10}


@pytest.mark.parametrize("option", ["plain", "source-off", "overburden"])
@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_cell_fields_match_the_numpy_reference(scene, option):
    """The array path (``flow``, ``source_terms``, ``rates``: frames, trackers, FiPy) within the same
    tolerance of the reference on every state, field by field; ``rates`` is ``flow``'s ``q`` bit for bit."""
    m = model(scene, OPTIONS[option])
    bad = {}
    for name, (chi, s) in states(m.grid).items():
        st, st_ref = m.flow(s, chi), ref_layer.flow(m, s, chi)
        src, src_ref = m.source_terms(s, chi), ref_layer.source_terms(m, s, chi)
        ratios = {k: mismatch(getattr(st, k), getattr(st_ref, k), FIELD_ATOL.get(k, ATOL)) for k in FIELDS}
        ratios.update({f"S {k}": mismatch(getattr(src, k), getattr(src_ref, k)) for k in ("value", "d_chi", "d_s")})
        finite = np.isfinite(src_ref.chihat)
        assert np.array_equal(finite, np.isfinite(src.chihat)), name
        ratios["chihat"] = mismatch(src.chihat[finite], src_ref.chihat[finite])
        bad.update({(name, k): r for k, r in ratios.items() if not r <= 1.0})
        np.testing.assert_array_equal(m.rates(s, chi), st.q)
    assert not bad, f"error / tolerance above 1 in {bad}"


@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_rate_without_derivatives_is_the_rate_of_the_jacobian_evaluation(scene):
    """``rate(u)`` (value only) is the ``F`` of ``rate_and_jacobian(u)`` to the last bit, rigid
    and elastic, with an overburden too."""
    for rigid in (False, True):
        for options in ({}, {"overburden": 0.5}, {"source": False}):
            m = model(scene, options, rigid)
            for name, (chi, s) in states(m.grid).items():
                u = np.append(chi, s)
                np.testing.assert_array_equal(m.rate(u, 0.3), m.rate_and_jacobian(u, 0.3)[0], err_msg=name)


@pytest.mark.parametrize("option", ["plain", "source-off", "overburden"])
@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_cells_on_threads_give_the_serial_numbers_to_the_last_bit(scene, option):
    """The cell pass shared among numba's threads gives ``F``, every block and the cell fields bit
    for bit as on one thread, on every state, on a layer long enough to be split (a run's
    numbers must not depend on ``numerics.threads``)."""
    if compiled.available_threads() < 2:
        pytest.skip("numba has one thread here")
    runs = {t: model(scene, OPTIONS[option], cells=300, threads=t) for t in (1, 2)}
    assert [runs[t].threads for t in (1, 2)] == [1, 2]
    for name, (chi, s) in states(runs[1].grid).items():
        u = np.append(chi, s)
        (f1, j1), (f2, j2) = (runs[t].rate_and_jacobian(u, 0.0) for t in (1, 2))
        np.testing.assert_array_equal(f2, f1, err_msg=name)
        np.testing.assert_array_equal(runs[2].rate(u, 0.0), runs[1].rate(u, 0.0), err_msg=name)
        for b in BLOCKS:
            np.testing.assert_array_equal(getattr(j2, b), getattr(j1, b), err_msg=f"{name} {b}")
        st1, st2 = (runs[t].flow(s, chi) for t in (1, 2))
        src1, src2 = (runs[t].source_terms(s, chi) for t in (1, 2))
        for k in FIELDS:
            np.testing.assert_array_equal(getattr(st2, k), getattr(st1, k), err_msg=f"{name} {k}")
        for k in ("value", "d_chi", "d_s", "chihat"):
            np.testing.assert_array_equal(getattr(src2, k), getattr(src1, k), err_msg=f"{name} {k}")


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
    agrees with the table and with the reference's ``reciprocal_chihat_flow`` to 1e-12 in ``w``
    and its slope (the compiled inversion the kernel and the array path share)."""
    p = make_parameters("sand", "off")
    table = chihat_table(p)
    q = np.concatenate([-np.geomspace(1e-300, 1.9, 40), np.geomspace(1e-12, 1.99, 200), [0.0, 2.0, 3.0]])
    w_ref, dw_ref = ref.reciprocal_chihat_flow(q, p)
    for exact in (table.exact, np.ones_like(table.exact)):
        exact.flags.writeable = False
        got = cell.run(
            cell.INVERT, cell.constants(p), cell.column(q), table=(table.rows, table.seg_scale, table.seg_base, exact)
        )
        np.testing.assert_allclose(got[cell.INV_W], w_ref, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(got[cell.INV_DW], dw_ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(dw_ref)))


def test_kernel_follows_the_parameters_of_the_model():
    """A new ``params`` on the model (the next segment of a schedule) reaches the kernel."""
    on, off = make_parameters("sand", "on"), make_parameters("sand", "off")
    fast, other = model(("sand", "off"), {}), model(("sand", "on"), {})
    chi, s = states(fast.grid)["jammed-core"]
    u = np.append(chi, s)
    before = fast.rate(u, 0.0)
    fast.params = on
    assert mismatch(fast.rate(u, 0.0), ref_layer.rate(other, u, 0.0)) <= 1.0
    assert mismatch(before, ref_layer.rate(other, u, 0.0)) > 1e3  # tapping changes F
    fast.params = off
    np.testing.assert_array_equal(fast.rate(u, 0.0), before)


def test_every_entry_point_is_compiled_once():
    """Evaluating every kind of quantity (the kernel, each array pass, chihat by table and by
    Newton, scalars and arrays, read-only inputs) compiles each entry point for one signature
    only: a second would cost a fresh install seconds."""
    from shearband.physics import homogeneous, rheology, source, vft, volume

    p = make_parameters("sand", "on")
    m = model(("sand", "on"), {"overburden": 0.5})
    u = np.append(states(m.grid)["band"][0], 0.46)
    m.rate(u, 0.0), m.rate_and_jacobian(u, 0.0), m.flow(0.46, u[:-1]), m.source_terms(0.46, u[:-1])
    frozen = np.full(3, 0.2)
    frozen.flags.writeable = False
    rheology.local_state(0.5, frozen, p), rheology.local_state(np.array([[0.5]]), 0.2, p)
    rheology.frictional_noise(0.3, p), rheology.yield_stress(frozen, p), source.chi_source(0.5, 0.2, p)
    vft.chihat(1e-3, p), vft.chihat_exact(frozen * 1e-3, p), vft.vft_exponent(0.5, p), volume.volume(frozen, p)
    homogeneous.steady_state(1e-3, p)
    for entry in (cell.cell_pass, cell.excess_newton, compiled.faces):  # (a callee of a cached
        assert len(entry.signatures) <= 1, (entry.__name__, entry.signatures)  # function is not compiled)
    assert len(cell.cell_pass.signatures) == len(compiled.faces.signatures) == 1


def test_unknown_kernel_is_refused():
    with pytest.raises(ValueError, match="kernel must be one of compiled"):
        model(("sand", "off"), {}, kernel="numpy")


LOADING = {"q": 1e-3, "strain": 0.1}


@pytest.mark.parametrize("given", [None, "compiled"])
def test_numerics_kernel_key_reaches_the_model(given):
    """``numerics.kernel`` (default and only value ``"compiled"``) is the model's evaluation."""
    from shearband.run.simulation import Simulation

    numerics = {} if given is None else {"kernel": given}
    case = case_from_dict({"layer": {"width": 10.0, "cells": 8}, "loading": LOADING, "numerics": numerics})
    assert case.numerics.kernel == "compiled"
    assert Simulation(case).model.kernel == "compiled"


@pytest.mark.parametrize("value", ["numpy", "fortran"])
def test_a_kernel_other_than_compiled_is_one_line_naming_the_key(value):
    """``numerics.kernel = "numpy"`` (the evaluation that was removed) is refused, saying so."""
    with pytest.raises(InputError) as err:
        case_from_dict({"loading": LOADING, "numerics": {"kernel": value}})
    text = str(err.value)
    assert "numerics.kernel" in text and "'compiled'" in text and "numpy evaluation was removed" in text
    assert "\n" not in text


def test_summary_says_which_kernel_ran_on_how_many_threads():
    """``summary.json`` ``run.kernel`` is ``"compiled"``, ``run.threads`` the resolved count."""
    from shearband.run.simulation import Simulation
    from shearband.run.summary import summary

    case = case_from_dict({"layer": {"width": 10.0, "cells": 8}, "loading": LOADING})
    sim = Simulation(case)
    out = summary(case, sim, sim.initial_state(), {"status": "finished"}, 0.0, 0)
    assert out["run"]["kernel"] == "compiled" and out["run"]["threads"] == 1
