"""The homogeneous steady state at every rate the CLI accepts, q = 1e-300 .. q0.

Against a 60-digit reference (tests/physics/decimal_reference.py), one
steady state per rate in the slow regime, chi_ss monotone there, and the two
q -> 0 limits of the paper (Sec. II.B) as tested asymptotes: chi_ss ->
chihat0 without tapping, chi_ss -> theta with tapping.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES
from decimal_reference import reference_state

from shearband.physics.homogeneous import steady_state, steady_states, stress_for_rate
from shearband.physics.params import make_parameters
from shearband.physics.rheology import stz_density, yield_stress
from shearband.physics.vft import chihat

#: Relative accuracy of chi_ss, s/p and Gamma (docs/model.md, "Homogeneous steady state").
TOLERANCE = 2e-14
#: The slowest rate the CLI accepts.
Q_LOW = 1e-300
#: Rates of the slow regime, where chi_ss rises with q in every scene (the sand's dip starts above).
SLOW = np.geomspace(Q_LOW, 1e-5, 150)


@pytest.mark.parametrize(
    "material, tapping, q",
    [
        ("sand", "off", 1e-300),
        ("sand", "off", 3.16e-20),
        ("sand", "off", 6.7e-3),
        ("sand", "off", 1.5),
        ("sand", "on", 1e-300),
        ("sand", "on", 1e-7),
        ("sand", "on", 1e-3),
        ("glass", "off", 1e-40),
        ("glass", "on", 1e-40),
        ("glass", "on", 1.99),
    ],
)
def test_matches_the_decimal_reference(material, tapping, q):
    """chi_ss, s/p and Gamma agree with the 60-digit reference to TOLERANCE relative
    (q = 1e-300 to 1.99; 3.16e-20 and 1e-40 are where the solver used to return noise)."""
    p = make_parameters(material, tapping)
    st = steady_state(q, p)
    lo = max(p.theta, st.chi_ss * (1.0 - 1e-6))
    chi, s, gamma, ch = reference_state(q, p.as_dict(), lo, st.chi_ss * (1.0 + 1e-6))
    assert st.chi_ss == pytest.approx(chi, rel=TOLERANCE, abs=0.0)
    assert st.s_over_p == pytest.approx(s, rel=TOLERANCE, abs=0.0)
    assert st.gamma == pytest.approx(gamma, rel=TOLERANCE, abs=0.0)
    assert st.chihat == pytest.approx(ch, rel=TOLERANCE, abs=0.0)


def test_each_of_several_states_matches_the_reference():
    """Sand with theta = 0.1 at q = 6.5e-4: all three roots (stable, unstable, stable)."""
    p = make_parameters("sand", "off", theta=0.1)
    states = steady_states(6.5e-4, p)[0]
    assert [st.stable for st in states] == [True, False, True]
    for st in states:
        chi, s, gamma, _ = reference_state(6.5e-4, p.as_dict(), st.chi_ss * (1 - 1e-9), st.chi_ss * (1 + 1e-9))
        assert st.chi_ss == pytest.approx(chi, rel=TOLERANCE, abs=0.0)
        assert st.s_over_p == pytest.approx(s, rel=TOLERANCE, abs=0.0)
        assert st.gamma == pytest.approx(gamma, rel=TOLERANCE, abs=0.0)


@pytest.fixture(scope="module")
def slow_curves():
    """Every steady state over SLOW, per scene."""
    with np.errstate(all="raise", under="ignore"):
        return {scene: steady_states(SLOW, make_parameters(*scene)) for scene in SCENES}


@pytest.mark.parametrize("scene", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_one_state_and_monotone_in_the_slow_regime(slow_curves, scene):
    """From q = 1e-300 to 1e-5 every rate has exactly one steady state, stable, in
    [theta, chihat(q)], and chi_ss does not fall as q rises (it used to list 15-36 spurious
    states per rate and jump about below 1e-16)."""
    p = make_parameters(*scene)
    states = slow_curves[scene]
    assert all(len(st) == 1 and st[0].stable for st in states)
    chi = np.array([st[0].chi_ss for st in states])
    assert np.all(np.diff(chi) >= 0.0)
    assert np.all((chi >= p.theta) & (chi <= chihat(SLOW, p)))
    assert all(st[0].gamma >= 0.0 and np.isfinite(st[0].s_over_p) for st in states)


@pytest.mark.parametrize("tapping", ["off", "on"])
def test_glass_monotone_up_to_q0(tapping):
    """Glass beads: chi_ss rises strictly with q from 1e-5 to just below q0, one state per rate."""
    p = make_parameters("glass", tapping)
    q = np.geomspace(1e-5, 0.9995 * p.q0, 120)
    states = steady_states(q, p)
    assert all(len(st) == 1 and st[0].stable for st in states)
    assert np.all(np.diff([st[0].chi_ss for st in states]) > 0.0)


@pytest.mark.parametrize("material", ["sand", "glass"])
def test_slow_limit_without_tapping_asymptote(slow_curves, material):
    """Without tapping chi_ss -> chihat0 as q -> 0, along the asymptote of eq:vft

        chi_ss - chihat0 = chihat1 / (L - A/chihat0 + 3 chihat1/(chihatA - chihat0)) (1 + O(1/L^2)),

    L = ln(q0/q) (xi ~ Gamma^2 vanishes faster than Gamma, so chi_ss -> chihat(q)).
    The relative gap to the asymptote is below 3/L^2 and shrinks as q -> 0."""
    p = make_parameters(material, "off")
    chi = np.array([st[0].chi_ss for st in slow_curves[material, "off"]])
    log_rate = np.log(p.q0 / SLOW)
    asymptote = p.chihat1 / (log_rate - p.A / p.chihat0 + 3.0 * p.chihat1 / (p.chihatA - p.chihat0))
    gap = (chi - p.chihat0) / asymptote - 1.0
    slow = SLOW <= 1e-30
    assert np.all(np.abs(gap[slow]) * log_rate[slow] ** 2 < 3.0)
    assert np.all(np.diff(gap[SLOW <= 1e-7]) >= 0.0)  # (above, the sand's friction sets in)
    assert chi[0] - p.chihat0 < 3e-5


@pytest.mark.parametrize("material", ["sand", "glass"])
def test_slow_limit_with_tapping_asymptote(slow_curves, material):
    """With tapping chi_ss -> theta as q -> 0.  In the linear-response regime
    ``s = q (1 + r) / (2 eps0 C0 Lambda k r)`` (``r = rho/2C0``, ``k = eps0/(epsZ theta)``),
    ``Gamma = (s/s0) q / (eps0 Lambda)``, and eq:X_ss2 gives
    ``chi_ss - theta = Gamma (chihat(q) - theta) / rho``: within 1 % for q = 1e-11 .. 1e-8,
    and chi_ss = theta to the last bit once that is below half an ulp."""
    p = make_parameters(material, "on")
    window = np.geomspace(1e-11, 1e-8, 7)
    q = np.concatenate([SLOW, window])
    chi = np.array(
        [st[0].chi_ss for st in slow_curves[material, "on"]] + [st[0].chi_ss for st in steady_states(window, p)]
    )
    r = p.rho / (2.0 * p.C0)
    lam = float(stz_density(p.theta))
    k = p.eps0 / (p.epsZ * p.theta)
    s = q * (1.0 + r) / (2.0 * p.eps0 * p.C0 * lam * k * r)
    predicted = (s / p.s0) * q / (p.eps0 * lam) * (chihat(q, p) - p.theta) / p.rho
    inside = (q >= 1e-11) & (q <= 1e-8)
    np.testing.assert_allclose(chi[inside] - p.theta, predicted[inside], rtol=1e-2)
    tiny = predicted < 0.5 * np.spacing(p.theta)
    assert tiny.sum() > 100
    assert np.all(chi[tiny] == p.theta)


def test_stress_at_the_slowest_rates():
    """Jammed (rho = 0): the stress that carries q <= 1e-20 is the yield stress to 4 ulps (the
    bracket the root search closes); tapped: it is proportional to q (linear response) to 1e-13 down to q = 1e-300."""
    chi = np.linspace(0.2, 0.31, 12)
    q = np.array([1e-300, 1e-200, 1e-100, 1e-20])
    jammed = make_parameters("sand", "off")
    sy = yield_stress(chi, jammed)
    for value in q:
        s = stress_for_rate(np.full(chi.size, value), chi, jammed)
        assert np.all(np.abs(s - sy) <= 4.0 * np.spacing(sy))
    tapped = make_parameters("sand", "on")
    ratio = np.array([stress_for_rate(np.full(chi.size, v), chi, tapped) / v for v in q])
    np.testing.assert_allclose(ratio, np.broadcast_to(ratio[-1], ratio.shape), rtol=1e-13)
