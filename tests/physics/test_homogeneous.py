"""Tests of shearband.physics.homogeneous: the paper's steady state against rate.

The limits and claims of Lieou et al. 2014 (Sec. II.B and IV) for the
homogeneous solution of eq:X_ss2 with eq:q_s2, and the root finding that
produces it.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES
from reference.physics import steady_balance

from shearband import cli
from shearband.physics.homogeneous import steady_state, steady_states, stress_for_rate
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state, plastic_rate
from shearband.physics.vft import chihat

#: The rate range of the paper's figures.
Q_RANGE = np.geomspace(1e-7, 0.5, 200)

#: Sand with theta lowered to 0.1: three steady states at q = 6.5e-4.
MULTI_OVERRIDES = {"theta": 0.1}
MULTI_Q = 6.5e-4


@pytest.fixture(scope="module")
def curves():
    """All steady states over Q_RANGE for the four scenes, keyed by (material, tapping)."""
    out = {}
    with np.errstate(all="raise", under="ignore"):
        for material, tapping in SCENES:
            p = make_parameters(material, tapping)
            out[material, tapping] = (p, steady_states(Q_RANGE, p))
    return out


def chosen(states):
    """The state the CLI reports: the most dilated stable one."""
    return [s for s in states if s.stable][-1]


def volumes(curves, material, tapping) -> np.ndarray:
    return np.array([chosen(st).v_over_v0 for st in curves[material, tapping][1]])


def residual(q: float, chi: np.ndarray, p) -> np.ndarray:
    """R(chi) = Gamma (chihat - chi) - (xi + rho)(chi - theta) at fixed q (s carries q)."""
    chi = np.asarray(chi, dtype=float)
    s = stress_for_rate(np.full_like(chi, q), chi, p)
    st = local_state(s, chi, p)
    return steady_balance(st.gamma, chihat(q, p), st.xi, chi, p)


# --- the limits of Sec. II.B ---------------------------------------------------------
@pytest.mark.parametrize("material", ["sand", "glass"])
def test_slow_limit_without_tapping_is_chihat0(material):
    """Without tapping chi_ss -> chihat0 as q -> 0 (xi ~ Gamma^2 vanishes faster than Gamma).

    The approach is logarithmic (chihat(q) - chihat0 ~ chihat1 / ln(q0/q)),
    so the test asks for a gap below 2e-3 at q = 1e-7 that shrinks with
    every decade from 1e-5 down to 1e-12.  (For sand, friction already pulls
    chi_ss down at q = 1e-4: the dip of Fig. 1 begins there.)
    """
    p = make_parameters(material, "off")
    q = np.array([1e-5, 1e-6, 1e-7, 1e-9, 1e-12])
    gap = np.array([steady_state(v, p).chi_ss for v in q]) - p.chihat0
    assert np.all(gap > 0.0)
    assert np.all(np.diff(gap) < 0.0)
    assert gap[2] < 2e-3 and gap[-1] < 1e-3


@pytest.mark.parametrize("material", ["sand", "glass"])
def test_slow_limit_with_tapping_is_theta(material):
    """With tapping chi_ss -> theta as q -> 0 (Gamma -> 0 while rho stays)."""
    p = make_parameters(material, "on")
    q = np.array([1e-4, 1e-5, 1e-6, 1e-7, 1e-9])
    gap = np.array([steady_state(v, p).chi_ss for v in q]) - p.theta
    assert np.all(gap > 0.0)
    assert np.all(np.diff(gap) < 0.0)
    assert gap[3] < 1e-4 and gap[-1] < 1e-8


@pytest.mark.parametrize("material, tapping", [("sand", "off"), ("sand", "on"), ("glass", "on")])
def test_fast_limit_is_chihat(material, tapping):
    """chi_ss -> chihat(q) at large q: the relative gap shrinks from q = 0.5 on towards q0.

    The gap is (xi + rho)(chihat - theta) / ((Gamma + xi + rho) chihat).  For
    glass beads with tapping it is rho-sized already at q = 0.5.  For sand
    xi has saturated at xi0 = 1.2 by q ~ 0.05 while Gamma is still ~1 at
    q = 0.5, so chi_ss is still ~half of chihat there; the gap closes only as
    q -> q0, where the stress and Gamma diverge.
    """
    p = make_parameters(material, tapping)
    q = np.array([0.5, 1.0, 1.5, 1.9, 1.99])
    states = [steady_state(v, p) for v in q]
    gap = np.array([(s.chihat - s.chi_ss) / s.chihat for s in states])
    np.testing.assert_allclose([s.chihat for s in states], chihat(q, p), rtol=1e-15)
    assert np.all(gap > 0.0)
    assert np.all(np.diff(gap) < 0.0)
    assert gap[-1] < (2e-5 if material == "glass" else 0.02)
    if material == "glass":
        assert gap[0] < 1e-3


def test_glass_without_noise_follows_chihat(curves):
    """Glass beads without tapping have xi = rho = 0, so chi_ss = chihat(q) at every rate."""
    p, states = curves["glass", "off"]
    assert all(len(st) == 1 for st in states)
    np.testing.assert_allclose([st[0].chi_ss for st in states], chihat(Q_RANGE, p), rtol=1e-15)


@pytest.mark.parametrize("material", ["sand", "glass"])
def test_tapping_irrelevant_in_fast_limit(material):
    """V/V0 with and without tapping coincide in the fast limit (Fig. 1).

    Within 1% at q = 0.5, and the relative gap shrinks from the end of the
    compaction range (q = 0.05) towards q0.
    """
    off, on = make_parameters(material, "off"), make_parameters(material, "on")
    q = np.array([0.05, 0.5, 1.5, 1.9, 1.99])
    gap = np.array([abs(steady_state(v, on).v_over_v0 / steady_state(v, off).v_over_v0 - 1.0) for v in q])
    assert gap[1] < 0.01
    assert np.all(np.diff(gap) < 0.0)


# --- the shape of Fig. 1 ------------------------------------------------------------------
def test_sand_compaction_dip(curves):
    """Sand without tapping: V/V0 has its minimum between q = 1e-3 and 3e-2, at least 3%
    below its slow-shear value (q = 1e-7 and 1e-6), then dilates past it (auto-acoustic compaction)."""
    v = volumes(curves, "sand", "off")
    k = int(np.argmin(v))
    assert 1e-3 < Q_RANGE[k] < 3e-2
    slow = steady_state(1e-6, make_parameters("sand", "off")).v_over_v0
    assert v[k] <= 0.97 * slow and v[k] <= 0.97 * v[0]
    assert np.all(np.diff(v[k:]) > 0.0)
    assert v[-1] > v[0]


def test_glass_monotone_without_tapping(curves):
    """Glass beads without tapping: V/V0 increases strictly with q over 1e-7..0.5 (no dip)."""
    v = volumes(curves, "glass", "off")
    assert np.all(np.diff(v) > 0.0)


@pytest.mark.parametrize("material", ["sand", "glass"])
def test_tapping_compacts_at_slow_shear(curves, material):
    """Tapping lowers V/V0 in the slow, quasi-static regime (q <= 1e-4) for both materials."""
    slow = Q_RANGE <= 1e-4
    v_off, v_on = volumes(curves, material, "off"), volumes(curves, material, "on")
    assert np.all(v_on[slow] < v_off[slow])
    assert np.all(v_off[slow] - v_on[slow] > 0.005)


# --- self-consistency of the solution ---------------------------------------------------------
@pytest.mark.parametrize("material, tapping", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_solution_satisfies_q_s2(curves, material, tapping):
    """chi_ss and s/p put back into eq:q_s2 return the imposed q.

    To 1e-10 relative, plus the float64 floor: s itself carries half an ulp
    of error, and just above the jammed yield stress q(s) is so steep that
    this alone changes q by |dq/ds| spacing(s); the tolerance adds twice that,
    relative to q.
    """
    p, states = curves[material, tapping]
    for q, st in zip(Q_RANGE, states):
        for state in st:
            ls = local_state(state.s_over_p, state.chi_ss, p)
            q_back = float(plastic_rate(state.s_over_p, state.chi_ss, p))
            tol = 1e-10 + 2.0 * abs(float(ls.dq_ds)) * np.spacing(state.s_over_p) / q
            assert abs(q_back - q) <= tol * q, (q, q_back)


@pytest.mark.parametrize("material, tapping", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_solution_satisfies_X_ss2(curves, material, tapping):
    """chi_ss = (Gamma chihat + (xi + rho) theta)/(Gamma + xi + rho) (eq:X_ss2) to 1e-12,
    with Gamma and xi recomputed from (s/p, chi_ss) and chihat from q; V/V0 is eq:V4 of chi_ss."""
    from shearband.physics.volume import volume

    p, states = curves[material, tapping]
    for q, st in zip(Q_RANGE, states):
        ch = float(chihat(q, p))
        for state in st:
            ls = local_state(state.s_over_p, state.chi_ss, p)
            g, xi = float(ls.gamma), float(ls.xi)
            x_ss = (g * ch + (xi + p.rho) * p.theta) / (g + xi + p.rho)
            assert abs(x_ss - state.chi_ss) <= 1e-12 * state.chi_ss, (q, x_ss, state.chi_ss)
            assert state.gamma == pytest.approx(g, rel=1e-9)
            assert state.v_over_v0 == pytest.approx(float(volume(state.chi_ss, p)), rel=1e-15)


@pytest.mark.parametrize("material, tapping", SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def test_roots_found_bracketed_and_classified(curves, material, tapping):
    """For every q in 1e-7..0.5 there is at least one stable root, every root lies in
    (theta, chihat(q)], roots are ordered by chi, and a root is marked stable exactly
    when the residual R(chi) falls through it (R > 0 just below, R < 0 just above)."""
    p, states = curves[material, tapping]
    ch = chihat(Q_RANGE, p)
    for q, c, st in zip(Q_RANGE, ch, states):
        assert len(st) >= 1 and any(s.stable for s in st)
        chis = np.array([s.chi_ss for s in st])
        assert np.all(np.diff(chis) > 0.0)
        assert np.all((chis > p.theta) & (chis <= c))
        delta = 1e-7 * chis
        r_below = residual(q, chis - delta, p)
        r_above = residual(q, chis + delta, p)
        for s, lo, hi in zip(st, r_below, r_above):
            assert s.stable == bool(lo > 0.0 > hi), (q, s, lo, hi)
            assert lo * hi < 0.0


# --- several steady states ---------------------------------------------------------------------
def test_several_steady_states():
    """Sand with theta = 0.1 has three steady states at q = 6.5e-4: compact stable,
    unstable, dilated stable (R(chi) crosses zero three times); steady_state picks the
    most dilated stable one, and every state solves eq:X_ss2."""
    p = make_parameters("sand", "off", MULTI_OVERRIDES)
    st = steady_states(MULTI_Q, p)[0]
    assert len(st) == 3
    assert [s.stable for s in st] == [True, False, True]
    ch = float(chihat(MULTI_Q, p))
    for s in st:
        assert p.theta < s.chi_ss < ch
        x_ss = (s.gamma * ch + (s.xi + p.rho) * p.theta) / (s.gamma + s.xi + p.rho)
        assert x_ss == pytest.approx(s.chi_ss, rel=1e-12)
    r = residual(
        MULTI_Q,
        np.array(
            [
                st[0].chi_ss - 1e-3,
                0.5 * (st[0].chi_ss + st[1].chi_ss),
                0.5 * (st[1].chi_ss + st[2].chi_ss),
                st[2].chi_ss + 1e-3,
            ]
        ),
        p,
    )
    assert r[0] > 0.0 and r[1] < 0.0 and r[2] > 0.0 and r[3] < 0.0
    assert steady_state(MULTI_Q, p) == st[2]
    assert len(steady_states(1e-2, p)[0]) == 1


def test_cli_notes_several_steady_states(capsys):
    """The CLI reports the most dilated stable state and says on one stderr line that
    there are several; a rate with a single state adds no note."""
    code = cli.main(
        ["homogeneous", "--material", "sand", "--tapping", "off", "--set", "theta=0.1", "--q", str(MULTI_Q), "1e-2"]
    )
    out, err = capsys.readouterr()
    assert code == 0
    lines = err.splitlines()
    assert len(lines) == 1
    assert "3 steady states" in lines[0] and "unstable" in lines[0]
    rows = out.splitlines()[1:]
    assert len(rows) == 2
    best = steady_state(MULTI_Q, make_parameters("sand", "off", MULTI_OVERRIDES))
    assert float(rows[0].split(",")[1]) == best.chi_ss


def test_stress_for_rate_inverts_q(scene, rng):
    """stress_for_rate returns the s at which q(s, chi) = q (NaN when q exceeds the
    saturated rate 2 eps0 C0 Lambda), above the yield stress when jammed."""
    chi = rng.uniform(0.12, 0.6, 200)
    q_max = 2.0 * scene.eps0 * scene.C0 * 2.0 * np.exp(-1.0 / chi)
    q = q_max * rng.uniform(1e-6, 0.999, 200)
    s = stress_for_rate(q, chi, scene)
    st = local_state(s, chi, scene)
    tol = 1e-12 + 2.0 * np.abs(st.dq_ds) * np.spacing(s) / q
    assert np.all(np.abs(st.q - q) <= tol * q)
    assert np.all(s > 0.0)
    assert np.all(np.isnan(stress_for_rate(1.01 * q_max, chi, scene)))


def test_stress_for_rate_does_not_depend_on_the_batch(scene, rng):
    """Each root is the same bit for bit alone and in any batch (the frame
    theory solves one rate at a time, a sweep table many at once)."""
    chi = rng.uniform(0.12, 0.6, 60)
    q_max = 2.0 * scene.eps0 * scene.C0 * 2.0 * np.exp(-1.0 / chi)
    q = q_max * rng.uniform(1e-6, 0.999, 60)
    batch = stress_for_rate(q, chi, scene)
    alone = np.array([stress_for_rate(q[i : i + 1], chi[i : i + 1], scene)[0] for i in range(q.size)])
    order = rng.permutation(q.size)
    shuffled = stress_for_rate(q[order], chi[order], scene)
    assert np.array_equal(batch, alone)
    assert np.array_equal(batch[order], shuffled)
