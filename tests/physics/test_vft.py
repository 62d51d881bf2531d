"""Tests of shearband.physics.vft: chihat(q), the inverse of eq:vft, from its table.

The table (a piecewise cubic Hermite interpolant of ``z = ln(chihat - chihat0)``
against ``u = ln ln(q0/q)``) is checked against the forward law eq:vft, against
the Newton inversion it replaces (``chihat_exact``) and against finite
differences, on rates spanning every float in (0, q0); ``w = 1/chihat``, what
the source uses, is checked at and past q0, where no steady state exists.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.physics.chihat_table import TABLE_U_RANGE, chihat_table
from shearband.physics.params import make_parameters
from shearband.physics.vft import (
    chihat,
    chihat_exact,
    chihat_flow,
    dchihat_dq,
    log_rate,
    reciprocal_chihat_flow,
    vft_exponent,
)

TABLE_I = make_parameters("sand", "off")
#: Other VFT constants (a wider alpha_eff, a weaker A, q0 = 5): the table adapts to them.
OTHER = make_parameters("glass", "off", chihat0=0.25, chihat1=0.05, chihatA=0.35, A=1.5, q0=5.0)
VFT_SETS = pytest.mark.parametrize("p", [TABLE_I, OTHER], ids=["table-I", "other"])
ACCURACY = 1e-12


def dense_rates(p) -> np.ndarray:
    """q from 1e-323 (subnormal) to q0/2, log-spaced, and q0 (1 - d) for d from 1/2 to 1e-16."""
    q = np.concatenate([np.geomspace(1e-323, 0.5 * p.q0, 200_001), p.q0 * (1.0 - np.geomspace(0.5, 1e-16, 50_001))])
    assert np.all((q > 0.0) & (q < p.q0))
    return q


def assert_close(actual, desired, rtol: float, atol=0.0) -> None:
    """``|actual - desired| <= atol + rtol |desired|`` element-wise (``atol`` may be an array)."""
    err = np.abs(np.asarray(actual) - desired)
    bound = atol + rtol * np.abs(desired)
    worst = int(np.argmax(err - bound))
    assert np.all(err <= bound), (
        f"{np.asarray(actual).flat[worst]!r} vs {np.asarray(desired).flat[worst]!r} (entry {worst})"
    )


def implied_relative_error(ch: np.ndarray, q: np.ndarray, p) -> np.ndarray:
    """The relative change of chihat that would close the forward residual of eq:vft.

    ``(g(chihat) - ln(q0/q)) / (chihat g'(chihat))``: to first order the
    relative error of chihat, measured by the forward law alone.
    """
    g, dg = vft_exponent(ch, p, derivative=True)
    return np.abs((g - log_rate(q, p)) / (dg * ch))


@VFT_SETS
def test_table_satisfies_the_forward_law(p):
    """chihat(q) and 1/w(q) put back into eq:vft reproduce ln(q0/q) to 1e-12 relative in chihat,
    over every float rate in (0, q0), subnormal ones and q0 (1 - 1e-16) included."""
    q = dense_rates(p)
    ch = chihat(q, p)
    worst = implied_relative_error(ch, q, p)
    assert worst.max() <= ACCURACY, q[np.argmax(worst)]
    w, _ = reciprocal_chihat_flow(q, p)
    assert implied_relative_error(1.0 / w, q, p).max() <= ACCURACY


@VFT_SETS
def test_table_matches_newton(p):
    """The table agrees with the Newton inversion to 1e-12 relative in chihat, in w, and in
    chihat - chihat0 (up to the spacing of chihat itself, ~2e-12 of the gap at q = 1e-323)."""
    q = dense_rates(p)
    ch, ref = chihat(q, p), chihat_exact(q, p)
    np.testing.assert_allclose(ch, ref, rtol=ACCURACY, atol=0.0)
    assert_close(ch - p.chihat0, ref - p.chihat0, rtol=ACCURACY, atol=2.0 * np.spacing(ref))
    w, _ = reciprocal_chihat_flow(q, p)
    np.testing.assert_allclose(w, 1.0 / ref, rtol=ACCURACY, atol=0.0)


@VFT_SETS
def test_slope_is_the_derivative_of_the_inverse(p):
    """dw/dln q equals w^2 / g'(chihat) (the inverse-function rule on the exact root) to 1e-8,
    chihat_flow's d chihat/d ln q equals -1/g'(chihat) and dchihat_dq -1/(q g'(chihat)).

    The interpolant's slope errs by O(h^3): measured 2e-10 relative at worst (Table I).
    """
    q = dense_rates(p)
    ref = chihat_exact(q, p)
    _, dg = vft_exponent(ref, p, derivative=True)
    w, dw = reciprocal_chihat_flow(q, p)
    np.testing.assert_allclose(dw, w * w / dg, rtol=1e-8, atol=0.0)
    ch, dch = chihat_flow(q, p)
    np.testing.assert_allclose(dch, -1.0 / dg, rtol=1e-8, atol=0.0)
    # d chihat/dq = 1/(q g') overflows below q ~ 1e-308
    normal = q > 1e-300
    np.testing.assert_allclose(dchihat_dq(q[normal], p), -1.0 / (q[normal] * dg[normal]), rtol=1e-8, atol=0.0)


@VFT_SETS
def test_slope_against_finite_differences(p):
    """dw/dln q equals the central difference of w in ln q (step 1e-5, or L/10 near q0 so as
    not to cross it) to 1e-6, from q = 1e-300 up to q0 (1 - 1e-12)."""
    q = np.concatenate([np.geomspace(1e-300, 0.5 * p.q0, 3000), p.q0 * (1.0 - np.geomspace(0.5, 1e-12, 500))])
    h = np.minimum(1e-5, 0.1 * log_rate(q, p))
    plus, minus = q * (1.0 + h), q * (1.0 - h)
    step = np.log1p((plus - minus) / minus)  # ln(plus/minus), exact to rounding
    numeric = (reciprocal_chihat_flow(plus, p)[0] - reciprocal_chihat_flow(minus, p)[0]) / step
    w, dw = reciprocal_chihat_flow(q, p)
    assert_close(dw, numeric, rtol=1e-6, atol=1e-12 * w / h)


@VFT_SETS
def test_w_at_and_past_q0(p):
    """w = 1/chihat -> 0 like L/A as q -> q0- (L = ln(q0/q)), with dw/dln q -> -1/A;
    at and past q0 (no steady state) w = 0 with slope 0: a kink with finite one-sided slopes.
    At q = 0 the limit 1/chihat0 with slope 0; the sign of q does not matter."""
    delta = np.geomspace(1e-2, 1e-15, 14)
    below = p.q0 * (1.0 - delta)
    w, dw = reciprocal_chihat_flow(below, p)
    L = log_rate(below, p)
    ratio = w * p.A / L
    assert np.all(np.abs(ratio[5:] - 1.0) < 1e-12)
    assert np.all(np.abs(dw[5:] * p.A + 1.0) < 1e-8)
    past = np.array([p.q0, np.nextafter(p.q0, np.inf), 1.001 * p.q0, 3.0 * p.q0, 1e300, np.inf])
    w_past, dw_past = reciprocal_chihat_flow(np.concatenate([past, -past]), p)
    np.testing.assert_array_equal(w_past, 0.0)
    np.testing.assert_array_equal(dw_past, 0.0)
    w0, dw0 = reciprocal_chihat_flow(np.array([0.0, -0.0]), p)
    np.testing.assert_array_equal(w0, 1.0 / p.chihat0)
    np.testing.assert_array_equal(dw0, 0.0)
    w_neg, dw_neg = reciprocal_chihat_flow(-below, p)
    np.testing.assert_array_equal(w_neg, w)
    np.testing.assert_array_equal(dw_neg, dw)
    ch, dch = chihat_flow(past, p)
    assert np.all(ch == np.inf) and np.all(dch == 0.0)
    assert np.isnan(reciprocal_chihat_flow(np.array([np.nan]), p)[0][0])


def test_shapes():
    """Scalars give 0-d arrays, arrays keep their shape."""
    q = np.geomspace(1e-9, 1.5, 12).reshape(3, 4)
    assert chihat(q, TABLE_I).shape == (3, 4) and dchihat_dq(q, TABLE_I).shape == (3, 4)
    assert np.ndim(chihat(1e-3, TABLE_I)) == 0
    w, dw = reciprocal_chihat_flow(q, TABLE_I)
    assert w.shape == dw.shape == (3, 4)
    assert np.ndim(reciprocal_chihat_flow(1e-3, TABLE_I)[0]) == 0


def test_table_is_cached_by_the_vft_constants():
    """One table per (chihat0, chihat1, chihatA, A): parameters differing elsewhere (q0,
    material, tapping) share it, other VFT constants build another."""
    table = chihat_table(TABLE_I)
    assert chihat_table(make_parameters("glass", "on")) is table
    assert chihat_table(TABLE_I.with_values(q0=3.0, eps0=1.0)) is table
    other = chihat_table(OTHER)
    assert other is not table
    assert chihat_table(TABLE_I.with_values(chihat1=0.021)) is not table
    # every segment refined to a finite size (measured: 13153 nodes for Table I)
    assert table.nodes < 20_000 and other.nodes < 20_000
    assert (table.u_lo, table.u_hi) == TABLE_U_RANGE


def test_every_rate_lies_in_the_table_and_newton_serves_beyond():
    """With q0 at the top of its range (1e3) every float rate in (0, q0), down to the smallest
    subnormal, has u = ln ln(q0/q) inside the table; a log-rate beyond it (as from a q0 above
    the range) goes to the Newton inversion, bit for bit."""
    from reference.physics import table_covers

    from shearband.physics import cell
    from shearband.physics.params import RANGES

    p = TABLE_I.with_values(q0=RANGES["q0"][1])
    q = np.array([5e-324, 1e-310, 1e-3, 1.0, p.q0 * (1.0 - 2.0**-52)])
    u = np.log(log_rate(q, p))
    assert np.all((u >= TABLE_U_RANGE[0]) & (u <= TABLE_U_RANGE[1]))
    np.testing.assert_allclose(chihat(q, p), chihat_exact(q, p), rtol=ACCURACY)
    beyond = np.array([1e10, 100.0, 1e-20])
    table = chihat_table(p)
    assert np.sum(~table_covers(table, np.log(beyond))) == 2
    c, arrays = cell.constants(p), (table.rows, table.seg_scale, table.seg_base, table.exact)
    for lr in beyond[[0, 2]]:
        assert cell.excess(lr, c, *arrays) == cell.excess_newton(lr, c)


def test_log_rate_keeps_its_digits_near_q0():
    """ln(q0/q) from log1p of the exact difference q0 - q: relative 1e-15 at q = q0 (1 - 1e-12),
    where ln of the rounded ratio q0/q would be off by ~1e-4 relative."""
    q = TABLE_I.q0 * (1.0 - 1e-12)
    exact = -np.log1p((q - TABLE_I.q0) / TABLE_I.q0)  # q - q0 is exact (Sterbenz)
    assert log_rate(q, TABLE_I) == pytest.approx(exact, rel=1e-15)
    assert log_rate(TABLE_I.q0, TABLE_I) == 0.0
    assert log_rate(1.5 * TABLE_I.q0, TABLE_I) < 0.0
    assert log_rate(0.0, TABLE_I) == np.inf and log_rate(np.inf, TABLE_I) == -np.inf
