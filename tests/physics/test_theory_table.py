"""The tabulated homogeneous steady state against the root search it stands for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shearband.physics import theory_table
from shearband.physics.homogeneous import SLOWEST_RATE, steady_state
from shearband.physics.observables import theory_at
from shearband.physics.params import make_parameters
from shearband.physics.theory_table import ACCURACY, L_MIN, SteadyTable, stable_values, steady_table

CASES = [(m, t) for m in ("sand", "glass") for t in ("off", "on")]


def rates_over(p, u_lo: float, u_hi: float, count: int, seed: int) -> np.ndarray:
    """``count`` random rates, uniform in u = ln ln(q0/q) over [u_lo, u_hi]."""
    u = np.random.default_rng(seed).uniform(u_lo, u_hi, count)
    return p.q0 * np.exp(-np.exp(u))


def table_values(table: SteadyTable, q: np.ndarray) -> np.ndarray:
    return np.array([table(float(x)) or (math.nan,) * 3 for x in q])


def assert_within_accuracy(got: np.ndarray, exact: np.ndarray) -> float:
    """Same rates without a value, and every value within ACCURACY relative; the worst error."""
    np.testing.assert_array_equal(np.isnan(got), np.isnan(exact))
    have = ~np.isnan(exact)
    error = float(np.max(np.abs(got[have] / exact[have] - 1.0))) if have.any() else 0.0
    assert error <= ACCURACY
    return error


@pytest.mark.parametrize(("material", "tapping"), CASES)
def test_table_matches_the_root_search_over_a_run_s_rates(material: str, tapping: str) -> None:
    """Band rates of runs (1e-6 .. 0.5): every value within ACCURACY of the root search."""
    p = make_parameters(material, tapping)
    q = np.concatenate(
        [rates_over(p, math.log(math.log(p.q0 / 0.5)), math.log(math.log(p.q0 / 1e-6)), 48, seed=7), [1e-3, 1e-2, 0.1]]
    )
    table = SteadyTable(p)
    got = table_values(table, q)
    assert_within_accuracy(got, stable_values(q, p))
    assert table.nodes_solved > 0 and table.leaves >= 1


@pytest.mark.slow
@pytest.mark.parametrize(("material", "tapping"), CASES)
def test_table_matches_the_root_search_over_every_piece(material: str, tapping: str) -> None:
    """Dense random rates over the whole range [1e-300, q0), every piece visited."""
    p = make_parameters(material, tapping)
    table = SteadyTable(p)
    q = rates_over(p, table.u_min, table.u_max, 600, seed=11)
    got = table_values(table, q)
    error = assert_within_accuracy(got, stable_values(q, p))
    pieces = math.ceil(table.u_max / theory_table.PIECE) - math.floor(table.u_min / theory_table.PIECE)
    assert len(table.pieces) == pieces
    assert error <= ACCURACY


def test_table_values_are_the_steady_state_s() -> None:
    """At a rate the table reads the steady_state of the root search (chi_ss, s/p, V/V0)."""
    p = make_parameters("sand", "off")
    st = steady_state(1e-3, p)
    chi, s, v = steady_table(p)(1e-3)
    assert chi == pytest.approx(st.chi_ss, rel=ACCURACY)
    assert s == pytest.approx(st.s_over_p, rel=ACCURACY)
    assert v == pytest.approx(st.v_over_v0, rel=ACCURACY)
    assert theory_at(1e-3, p) == steady_table(p)(1e-3)


@pytest.mark.parametrize("q", [0.0, -1e-3, math.nan, math.inf, -math.inf, 2.0, 3.0, 1e-301, 5e-324])
def test_no_value_outside_the_range(q: float) -> None:
    """Outside [1e-300, q0) (q0 = 2 for sand) the table has no value, as the root search refuses."""
    p = make_parameters("sand", "off")
    assert p.q0 == 2.0
    table = SteadyTable(p)
    assert table(q) is None
    assert theory_at(q, p) is None
    assert table.nodes_solved == 0  # nothing was built for it


def test_rates_next_to_q0_and_at_the_slowest_rate_are_solved_exactly() -> None:
    """Within L_MIN of q0 the root search answers; at 1e-300 the last piece (or the root search)."""
    p = make_parameters("sand", "off")
    table = SteadyTable(p)
    near = p.q0 * math.exp(-0.1 * L_MIN)
    exact = stable_values(np.array([near]), p)[0]
    assert table(near) == tuple(exact)
    assert table.nodes_solved == 0
    got = table(SLOWEST_RATE)
    st = steady_state(SLOWEST_RATE, p)
    assert got is not None
    np.testing.assert_allclose(got, (st.chi_ss, st.s_over_p, st.v_over_v0), rtol=ACCURACY)


def test_rates_without_a_stable_state_have_no_value(monkeypatch: pytest.MonkeyPatch) -> None:
    """A piece with a node that has no stable steady state is halved, and where the root search
    has none the table has none: never an interpolated value across a gap."""
    p = make_parameters("sand", "off")
    real = theory_table.stable_values
    gap = (1e-3, 2e-3)

    def with_gap(q, params):
        out = real(q, params)
        out[(np.asarray(q) > gap[0]) & (np.asarray(q) < gap[1])] = np.nan
        return out

    monkeypatch.setattr(theory_table, "stable_values", with_gap)
    table = SteadyTable(p)
    assert table(1.5e-3) is None
    assert table(1.01e-3) is None and table(1.99e-3) is None
    below, above = table(0.9e-3), table(2.2e-3)
    assert below is not None and above is not None
    for q, got in ((0.9e-3, below), (2.2e-3, above)):
        np.testing.assert_allclose(got, real(np.array([q]), p)[0], rtol=ACCURACY)
    assert any(leaf.coefficients is None for leaves in table.pieces.values() for leaf in leaves)


def test_lookup_is_the_same_whatever_the_order_of_requests() -> None:
    """Fixed cuts: two tables asked in opposite orders (and one asked twice) give identical values."""
    p = make_parameters("glass", "on")
    q = rates_over(p, math.log(math.log(p.q0 / 0.1)), math.log(math.log(p.q0 / 1e-5)), 24, seed=3)
    forward, backward = SteadyTable(p), SteadyTable(p)
    a = table_values(forward, q)
    b = table_values(backward, q[::-1])[::-1]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(table_values(forward, q), a)
    assert forward.nodes_solved == backward.nodes_solved


def test_one_table_per_parameters() -> None:
    """steady_table keeps one table per Parameters: the same object, built pieces kept."""
    p = make_parameters("sand", "off")
    assert steady_table(p) is steady_table(make_parameters("sand", "off"))
    assert steady_table(p) is not steady_table(make_parameters("sand", "on"))
    steady_table(p)(1e-2)
    built = steady_table(p).nodes_solved
    steady_table(p)(1.0001e-2)
    assert steady_table(p).nodes_solved == built


@pytest.mark.parametrize("material", ["sand", "glass"])
def test_scalar_volume_is_eq_v4(material: str) -> None:
    """The table's V/V0 (eq:V4 in plain floats) is volume() to rounding, on both sides of chi_c."""
    from shearband.physics.volume import scalar_volume, volume

    p = make_parameters(material, "off")
    chi = np.linspace(0.02, 2.0 * p.chi_c, 997)
    np.testing.assert_allclose([scalar_volume(float(c), p) for c in chi], volume(chi, p), rtol=4e-16, atol=0)
