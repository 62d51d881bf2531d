"""Tests of the local STZ rheology and the functions around it.

Mirrors ``shearband.rheology`` (with ``vft``, ``volume``, ``source`` and
``params``, which the rheology is built from): the analytic derivatives an
implicit solver relies on, the stationary orientation bias ``m_eq``, the
inverse VFT law ``chihat(q)``, the volume law ``eq:V4`` and the Table I
parameters.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.errors import ParameterError
from shearband.physics import homogeneous
from shearband.physics.params import PARAMETER_NAMES, Parameters, make_parameters
from shearband.physics.rheology import (
    frictional_noise,
    local_state,
    max_plastic_rate,
    mechanical_noise,
    orientation_bias,
    orientation_drive,
    plastic_rate,
    stz_density,
    yield_stress,
)
from shearband.physics.source import chi_source
from shearband.physics.vft import chihat, chihat_flow, dchihat_dq, vft_rate
from shearband.physics.volume import misalignment_bias, volume

REL_STEP = 1e-6
RTOL = 1e-6
#: Stay this far (in s) from the rho = 0 yield stress, where q(s) has a kink.
KINK_MARGIN = 1e-4


# --- helpers ------------------------------------------------------------------
def stress_grid(p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """(s, chi) over s = +-(0.05..1.5), chi in (0.08..0.4), away from the yield kink.

    Besides the regular grid, stresses just above and below the jammed yield
    stress (by 3e-4 to 3e-2 relative) are included at every chi.
    """
    s = np.linspace(0.05, 1.5, 30)
    s = np.concatenate([-s[::-1], s])
    chi = np.linspace(0.08, 0.4, 17)
    s, chi = (a.ravel() for a in np.meshgrid(s, chi))
    near = np.array([-3e-2, -3e-3, -3e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2])
    chi_near = np.repeat(np.linspace(0.08, 0.4, 17), near.size)
    s_near = yield_stress(chi_near, p) * (1.0 + np.tile(near, 17))
    s, chi = np.concatenate([s, s_near, -s_near]), np.concatenate([chi, chi_near, chi_near])
    if not p.tapped:
        keep = np.abs(np.abs(s) - yield_stress(chi, p)) > KINK_MARGIN
        s, chi = s[keep], chi[keep]
    return s, chi


def central_difference(f, x: np.ndarray) -> np.ndarray:
    """Central difference of ``f`` at ``x`` with a relative step ``REL_STEP``.

    The step actually taken is ``(x+h) - (x-h)`` in floating point.
    """
    h = REL_STEP * np.abs(x)
    xp, xm = x + h, x - h
    return (f(xp) - f(xm)) / (xp - xm)


def assert_derivative(analytic, numeric, value, x, what: str) -> None:
    """``analytic`` agrees with ``numeric`` to ``RTOL`` relative.

    The scale is ``|analytic| + |value / x|``: where a derivative passes
    through zero, the round-off of the difference quotient is set by the
    size of the function itself.
    """
    analytic, numeric = np.asarray(analytic), np.asarray(numeric)
    assert np.all(np.isfinite(analytic)), what
    scale = np.abs(analytic) + np.abs(np.asarray(value) / np.asarray(x))
    err = np.abs(analytic - numeric)
    worst = np.argmax(err - RTOL * scale)
    assert np.all(err <= RTOL * scale), (
        f"{what}: analytic {analytic.flat[worst]!r} vs finite difference "
        f"{numeric.flat[worst]!r} at x = {np.asarray(x).flat[worst]!r}"
    )


# --- analytic derivatives against finite differences ------------------------------
@pytest.mark.parametrize(
    "derivative, value, variable",
    [
        ("dq_ds", "q", "s"),
        ("dq_dchi", "q", "chi"),
        ("dgamma_ds", "gamma", "s"),
        ("dgamma_dchi", "gamma", "chi"),
    ],
)
def test_local_state_derivatives(scene, derivative, value, variable):
    """``local_state``'s dq/ds, dq/dchi, dGamma/ds, dGamma/dchi equal central differences."""
    s, chi = stress_grid(scene)
    st = local_state(s, chi, scene)
    if variable == "s":
        numeric = central_difference(lambda x: getattr(local_state(x, chi, scene), value), s)
        x = s
    else:
        numeric = central_difference(lambda x: getattr(local_state(s, x, scene), value), chi)
        x = chi
    assert np.any(getattr(st, value) != 0.0)
    assert_derivative(
        getattr(st, derivative), numeric, getattr(st, value), x, f"{derivative} ({scene.material}, {scene.tapping})"
    )


def test_frictional_noise_derivative(scene):
    """dxi/dGamma of ``frictional_noise`` and ``local_state`` equal central differences in Gamma."""
    s, chi = stress_grid(scene)
    st = local_state(s, chi, scene)
    gamma = np.concatenate([st.gamma[st.gamma > 0.0], np.geomspace(1e-4, 3.0, 50)])
    xi, dxi = frictional_noise(gamma, scene, derivative=True)
    np.testing.assert_array_equal(frictional_noise(gamma, scene), xi)
    numeric = central_difference(lambda g: frictional_noise(g, scene), gamma)
    assert_derivative(dxi, numeric, xi, gamma, "dxi/dGamma")
    np.testing.assert_array_equal(st.dxi_dgamma, frictional_noise(st.gamma, scene, derivative=True)[1])
    np.testing.assert_array_equal(st.xi, frictional_noise(st.gamma, scene))


def test_frictional_noise_form():
    """xi = xi0 tanh(beta Gamma^2) for sand (``eq:xi``), identically 0 for glass beads."""
    gamma = np.geomspace(1e-3, 2.0, 40)
    sand = make_parameters("sand", "off")
    np.testing.assert_allclose(frictional_noise(gamma, sand), 1.2 * np.tanh(20.0 * gamma**2), rtol=1e-14)
    np.testing.assert_array_equal(frictional_noise(gamma, make_parameters("glass", "off")), 0.0)


@pytest.mark.parametrize("derivative, variable", [("d_chi", "chi"), ("d_s", "s")])
def test_source_derivatives(scene, derivative, variable):
    """``chi_source``'s d_chi and d_s equal central differences of its value."""
    s, chi = stress_grid(scene)
    src = chi_source(s, chi, scene)
    if variable == "s":
        numeric = central_difference(lambda x: chi_source(x, chi, scene).value, s)
        x = s
    else:
        numeric = central_difference(lambda x: chi_source(s, x, scene).value, chi)
        x = chi
    assert np.any(src.value > 0.0) and np.any(src.value < 0.0)
    assert_derivative(
        getattr(src, derivative), numeric, src.value, x, f"source {derivative} ({scene.material}, {scene.tapping})"
    )


def rates_for_vft(p: Parameters) -> np.ndarray:
    """Rates from the (s, chi) grid plus a log-spaced range up to near q0."""
    s, chi = stress_grid(p)
    q = np.abs(plastic_rate(s, chi, p))
    return np.concatenate([q[q > 0.0], np.geomspace(1e-250, 1.99, 60)])


def test_dchihat_dq(scene):
    """``dchihat_dq`` equals the central difference of ``chihat`` in q."""
    q = rates_for_vft(scene)
    numeric = central_difference(lambda x: chihat(x, scene), q)
    assert_derivative(dchihat_dq(q, scene), numeric, chihat(q, scene) - scene.chihat0, q, "dchihat/dq")


def test_chihat_flow_derivative(scene):
    """``chihat_flow``'s d chihat / d ln q equals the central difference in ln q.

    Also: its chihat is ``chihat(|q|)`` for either sign of q, and the no-flow
    cells (q = 0) get the limit ``chihat0`` with derivative 0.
    """
    q = rates_for_vft(scene)
    ch, dch = chihat_flow(q, scene)
    np.testing.assert_allclose(ch, chihat(q, scene), rtol=1e-15, atol=0.0)
    lnq = np.log(q)
    numeric = central_difference(lambda x: chihat(np.exp(x), scene), lnq)
    assert_derivative(dch, numeric, ch - scene.chihat0, lnq, "dchihat/dlnq")
    np.testing.assert_allclose(dch, q * dchihat_dq(q, scene), rtol=1e-10)
    ch_neg, dch_neg = chihat_flow(-q, scene)
    np.testing.assert_array_equal(ch_neg, ch)
    np.testing.assert_array_equal(dch_neg, dch)
    ch0, dch0 = chihat_flow(np.array([0.0, 1e-3, 0.0]), scene)
    assert ch0[0] == ch0[2] == scene.chihat0 and dch0[0] == dch0[2] == 0.0
    assert ch0[1] == chihat(1e-3, scene)


# --- m_eq -------------------------------------------------------------------------
def printed_m_eq(s, chi, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """eq:m_eq as printed, (s0/2s)[b - sqrt(b^2 - 4 (s/s0) T)], and its condition number."""
    u = s / p.s0
    t = np.tanh(p.eps0 * s / (p.epsZ * chi))
    b = 1.0 + u * t + p.rho / (2.0 * p.C0)
    root = np.sqrt(b * b - 4.0 * u * t)
    return (b - root) / (2.0 * u), b / (b - root)


@pytest.mark.parametrize("rho", [5e-4, 0.05, 1.0])
def test_m_eq_matches_printed_form(rho):
    """The stable m_eq agrees with the paper's printed eq:m_eq where that is well conditioned.

    The printed form subtracts two nearly equal numbers when 4 u T << b^2;
    its relative round-off is about eps * b/(b - sqrt(...)), so only points
    where that ratio is below 1e3 are compared, to 1e-11 relative.
    """
    p = make_parameters("sand", "on", rho=rho)
    s, chi = (a.ravel() for a in np.meshgrid(np.linspace(0.01, 3.0, 80), np.linspace(0.05, 1.0, 40)))
    printed, cond = printed_m_eq(s, chi, p)
    good = cond < 1e3
    assert good.sum() > 0.5 * good.size
    np.testing.assert_allclose(orientation_bias(s, chi, p)[good], printed[good], rtol=1e-11)
    np.testing.assert_allclose(local_state(s, chi, p).m[good], printed[good], rtol=1e-11)


def reference_phi(u: float, x: float, rho_over_2c0: float, tapped: bool) -> float:
    """``T - m_eq`` in 60-digit decimal arithmetic from the float inputs u = |s|/s0, x.

    ``T = tanh(x)`` is evaluated in decimals too, so the reference carries no
    float64 rounding beyond that of its inputs.
    """
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 60
        u_, x_, r_ = Decimal(float(u)), Decimal(float(x)), Decimal(float(rho_over_2c0))
        t_ = 1 - 2 / ((2 * x_).exp() + 1)
        if not tapped:
            return float(t_ - 1 / u_) if u_ * t_ >= 1 else 0.0
        b = 1 + u_ * t_ + r_
        return float(t_ - 2 * t_ / (b + (b * b - 4 * u_ * t_).sqrt()))


@pytest.mark.parametrize("rho", [5e-4, 1e-8])
def test_m_eq_tapped_keeps_digits_near_unit_drive(rho):
    """T - m_eq (hence q and Gamma) keeps its digits where (s/s0) T is close to 1.

    The stable form ``m = 2T/(b + R)`` promises no cancellation, but
    ``R^2 = b^2 - 4 u T`` computed as written subtracts two numbers near 4
    when u T ~ 1 and rho is small, leaving only ``(1 - uT)^2 + 2 r (1 + uT) + r^2``
    (r = rho/2C0).  Writing ``R^2 = (1 - uT + r)^2 + 4 r u T`` (a sum of
    non-negative terms) keeps the digits.  Checked against a 60-digit
    evaluation from the same float inputs, to 1e-13 relative (the
    conditioning of T - m in uT is about 1/sqrt(r), i.e. 1e-12 at rho = 1e-8,
    so the tolerance there is 1e-11).
    """
    p = make_parameters("sand", "on", rho=rho)
    r = p.rho / (2.0 * p.C0)
    tol = 1e-13 if rho >= 1e-4 else 1e-11
    worst = 0.0
    for chi in (0.1, 0.2, 0.3):
        s = p.s0 * np.linspace(0.99, 1.02, 301)
        st = local_state(s, chi, p)
        phi = st.q / (2.0 * p.eps0 * p.C0 * st.lam)
        x = p.eps0 * s / (p.epsZ * chi)
        ref = np.array([reference_phi(uk, xk, r, True) for uk, xk in zip(s / p.s0, x)])
        worst = max(worst, float(np.max(np.abs(phi - ref) / ref)))
    assert worst <= tol, f"relative error of T - m_eq up to {worst:.3g}"


def test_m_eq_jammed_keeps_digits_above_yield():
    """With rho = 0, T - s0/s above yield is accurate to a few ulps of its terms.

    ``(u - 1)/u - 2/(exp(2x) + 1)`` cannot be more accurate than the rounding
    of its two terms (q is ill-conditioned in s just above yield), so the
    absolute error allowed is 8 eps ((u - 1)/u + 1 - T).
    """
    p = make_parameters("sand", "off")
    eps = np.finfo(float).eps
    for chi in (0.1, 0.2, 0.3):
        sy = float(yield_stress(np.array([chi]), p)[0])
        s = sy * (1.0 + np.geomspace(1e-12, 1.0, 200))
        st = local_state(s, chi, p)
        phi = st.q / (2.0 * p.eps0 * p.C0 * st.lam)
        u = s / p.s0
        x = p.eps0 * s / (p.epsZ * chi)
        ref = np.array([reference_phi(uk, xk, 0.0, False) for uk, xk in zip(u, x)])
        bound = 8.0 * eps * ((u - 1.0) / u + 1.0 - np.tanh(x)) + 4.0 * eps * np.abs(ref)
        assert np.all(np.abs(phi - ref) <= bound)


def test_m_eq_jammed_branch():
    """rho = 0: m = T below yield with q and Gamma exactly 0; m = s0/s above yield.

    The printed eq:m_eq with rho = 0 reduces to min(T, s0/s), which is this branch.
    """
    p = make_parameters("sand", "off")
    s, chi = (a.ravel() for a in np.meshgrid(np.linspace(0.01, 2.0, 120), np.linspace(0.05, 0.6, 23)))
    sy = yield_stress(chi, p)
    below, above = s < sy - 1e-9, s > sy + 1e-9
    assert below.any() and above.any()
    st = local_state(s, chi, p)
    t = orientation_drive(s, chi, p)
    np.testing.assert_array_equal(st.m[below], t[below])
    assert np.all(st.q[below] == 0.0) and np.all(st.gamma[below] == 0.0)
    np.testing.assert_allclose(st.m[above], p.s0 / s[above], rtol=1e-15)
    assert np.all(st.q[above] > 0.0)
    printed, _ = printed_m_eq(s, chi, p)
    np.testing.assert_allclose(orientation_bias(s, chi, p), printed, rtol=1e-12)


def test_yield_stress_solves_yield_condition():
    """``yield_stress`` solves (s/s0) T(s) = 1 and tends to s0 at small chi."""
    p = make_parameters("sand", "off")
    chi = np.linspace(0.03, 1.0, 50)
    sy = yield_stress(chi, p)
    np.testing.assert_allclose(sy / p.s0 * orientation_drive(sy, chi, p), 1.0, rtol=1e-14)
    assert np.all(np.diff(sy) >= 0.0) and np.all(np.diff(sy[chi > 0.1]) > 0.0)
    assert abs(yield_stress(np.array([0.03]), p)[0] - p.s0) < 1e-12


def test_m_eq_finite_at_zero_stress(scene):
    """At s = 0 every local quantity is finite and m = q = Gamma = 0.

    Near s = 0 the tapped m tends to T / (1 + rho/2C0) (the small-u limit of
    eq:m_eq), so the stable form is continuous there.
    """
    chi = np.array([0.08, 0.2, 0.4])
    st = local_state(np.zeros(3), chi, scene)
    for name in ("m", "q", "gamma", "xi", "dq_ds", "dq_dchi", "dgamma_ds", "dgamma_dchi", "dxi_dgamma"):
        assert np.all(np.isfinite(getattr(st, name))), name
    np.testing.assert_array_equal(st.m, 0.0)
    np.testing.assert_array_equal(st.q, 0.0)
    np.testing.assert_array_equal(st.gamma, 0.0)
    small = 1e-9
    t = orientation_drive(small, chi, scene)
    m = orientation_bias(small, chi, scene)
    np.testing.assert_allclose(m, t / (1.0 + scene.rho / (2.0 * scene.C0)), rtol=1e-8)
    src = chi_source(0.0, chi, scene)
    for name in ("value", "d_chi", "d_s"):
        assert np.all(np.isfinite(getattr(src, name))), name


def test_odd_symmetry_in_stress(scene, rng):
    """m and q are odd in s, Gamma and xi even; the derivatives have the matching parity."""
    s = rng.uniform(0.0, 2.0, 300)
    chi = rng.uniform(0.06, 0.6, 300)
    plus, minus = local_state(s, chi, scene), local_state(-s, chi, scene)
    assert np.any(plus.q > 0.0)
    for name in ("m", "q", "dq_dchi", "dgamma_ds"):
        np.testing.assert_array_equal(getattr(minus, name), -getattr(plus, name), err_msg=name)
    for name in ("gamma", "xi", "lam", "dq_ds", "dgamma_dchi", "dxi_dgamma"):
        np.testing.assert_array_equal(getattr(minus, name), getattr(plus, name), err_msg=name)
    np.testing.assert_array_equal(orientation_bias(-s, chi, scene), -orientation_bias(s, chi, scene))
    np.testing.assert_array_equal(plastic_rate(-s, chi, scene), -plastic_rate(s, chi, scene))
    np.testing.assert_array_equal(mechanical_noise(-s, chi, scene), mechanical_noise(s, chi, scene))


def test_rate_and_noise_formulas(scene, rng):
    """q = 2 eps0 Lambda C0 (T - m) = eps0 Lambda Gamma s0 / s (eq:q_s, eq:Gamma), Lambda = 2 exp(-1/chi)."""
    s = rng.uniform(0.05, 2.0, 200)
    chi = rng.uniform(0.06, 0.6, 200)
    st = local_state(s, chi, scene)
    np.testing.assert_allclose(st.lam, 2.0 * np.exp(-1.0 / chi), rtol=1e-15)
    np.testing.assert_allclose(stz_density(chi), st.lam, rtol=0)
    t = np.tanh(scene.eps0 * s / (scene.epsZ * chi))
    flowing = np.abs(t - st.m) > 1e-6 * t
    assert flowing.sum() > 50
    np.testing.assert_allclose(st.q[flowing], (2 * scene.eps0 * st.lam * scene.C0 * (t - st.m))[flowing], rtol=1e-8)
    np.testing.assert_allclose(st.q, scene.eps0 * st.lam * st.gamma * scene.s0 / s, rtol=1e-13)


# --- chihat -------------------------------------------------------------------------
def test_chihat_inverts_vft(scene):
    """chihat(vft_rate(ch)) returns ch to 1e-12 relative in ch - chihat0.

    ``ch - chihat0`` runs from 3e-5 (below that q = vft_rate(ch) underflows
    below 1e-300: eq:vft has exp(-chihat1 / (ch - chihat0))) up to ch = 3.
    """
    x = np.geomspace(3e-5, 3.0 - scene.chihat0, 400)
    ch = scene.chihat0 + x
    q = vft_rate(ch, scene)
    assert np.all((q > 0.0) & (q < scene.q0))
    back = chihat(q, scene)
    np.testing.assert_allclose(back - scene.chihat0, x, rtol=1e-12)


def test_vft_rate_is_eq_vft(scene):
    """vft_rate is 1/q = (1/q0) exp[A/ch + alpha_eff(ch)] with Table I constants."""
    ch = np.array([0.31, 0.35, 0.5, 1.0])
    alpha = 0.02 / (ch - 0.3) * np.exp(-3.0 * (ch - 0.3) / (0.33 - 0.3))
    np.testing.assert_allclose(1.0 / vft_rate(ch, scene), 0.5 * np.exp(2.0 / ch + alpha), rtol=1e-13)


def test_chihat_vectorized(scene):
    """chihat preserves the shape of its argument and agrees with element-wise calls."""
    q = np.geomspace(1e-9, 1.5, 12).reshape(3, 4)
    ch = chihat(q, scene)
    assert ch.shape == (3, 4)
    assert np.ndim(chihat(1e-3, scene)) == 0
    np.testing.assert_array_equal(ch, np.array([float(chihat(v, scene)) for v in q.flat]).reshape(3, 4))
    assert chihat(q[:, :1], scene).shape == (3, 1)


def test_chihat_monotone_and_limits(scene):
    """chihat increases strictly over q in 1e-300..1.999, tends to chihat0 as q -> 0
    and grows without bound as q -> q0."""
    q = np.logspace(-300, np.log10(1.999), 2000)
    ch = chihat(q, scene)
    assert np.all(np.diff(ch) > 0.0)
    assert 0.0 < ch[0] - scene.chihat0 < 1e-4
    gaps = chihat(np.array([1e-10, 1e-50, 1e-150, 1e-300]), scene) - scene.chihat0
    assert np.all(np.diff(gaps) < 0.0) and np.all(gaps > 0.0)
    assert chihat(scene.q0 * (1 - 1e-9), scene) > 50.0


@pytest.mark.parametrize("bad", [0.0, -1.0, 2.0, 3.0, np.nan, np.inf])
def test_chihat_rejects_rates_outside_range(scene, bad):
    """chihat raises ValueError (not NaN) for q outside (0, q0), alone or in an array."""
    with pytest.raises(ValueError, match="q0"):
        chihat(bad, scene)
    with pytest.raises(ValueError):
        chihat(np.array([1e-3, bad, 0.1]), scene)
    with pytest.raises(ValueError):
        dchihat_dq(bad, scene)


# --- volume ---------------------------------------------------------------------------
def test_misalignment_bias_solves_eta_eq():
    """eta_eq solves eta = tanh(2 eta eps_a / (epsZ chi)) to 1e-12, is > 0 below chi_c and decreasing."""
    p = make_parameters("sand", "off")
    chi_c = 2 * p.eps_a / p.epsZ
    assert p.chi_c == pytest.approx(chi_c, rel=1e-15)
    chi = np.concatenate([np.linspace(0.02, 0.99 * chi_c, 200), chi_c * (1.0 - np.geomspace(1e-3, 1e-8, 6))])
    eta = misalignment_bias(chi, p)
    residual = eta - np.tanh(2.0 * eta * p.eps_a / (p.epsZ * chi))
    assert np.all(np.abs(residual) <= 1e-12)
    assert np.all(eta > 0.0)
    assert np.all(np.diff(eta[:200]) < 0.0)


def test_misalignment_bias_vanishes_above_chi_c():
    """eta_eq = 0 at and above chi_c = 2 eps_a / epsZ (the only root there)."""
    p = make_parameters("sand", "off")
    chi = np.concatenate([[p.chi_c], np.linspace(p.chi_c * (1 + 1e-9), 3.0, 50)])
    np.testing.assert_array_equal(misalignment_bias(chi, p), 0.0)
    p2 = make_parameters("sand", "off", eps_a=0.05)
    assert misalignment_bias(0.19, p2) > 0.0 and misalignment_bias(0.21, p2) == 0.0


def test_volume_eq_V4():
    """V/V0 = 1 - eta^2 eps_a + eps1 (chi - chihat0) for sand; glass beads have no eta term."""
    chi = np.linspace(0.05, 1.5, 100)
    sand, glass = make_parameters("sand", "off"), make_parameters("glass", "on")
    linear = 1.0 + 0.3 * (chi - 0.3)
    np.testing.assert_allclose(volume(chi, glass), linear, rtol=1e-15)
    eta = misalignment_bias(chi, sand)
    np.testing.assert_allclose(volume(chi, sand), linear - 0.1 * eta**2, rtol=1e-15)
    below = chi < sand.chi_c
    assert np.all(volume(chi[below], sand) < volume(chi[below], glass))
    np.testing.assert_array_equal(volume(chi[~below], sand), volume(chi[~below], glass))
    assert np.all(np.diff(volume(chi, sand)) > 0.0)


# --- parameters ------------------------------------------------------------------------
#: Table I of the paper (tab:parameters) and the text of Sec. IV, transcribed.
TABLE_I = {
    "s0": 0.4,
    "C0": 1.0,
    "xi0": 1.2,
    "beta": 20.0,
    "chihat0": 0.3,
    "chihat1": 0.02,
    "chihatA": 0.33,
    "A": 2.0,
    "q0": 2.0,
    "eps0": 1.5,
    "epsZ": 0.5,
    "eps1": 0.3,
    "eps_a": 0.1,
}
TAPPING_TABLE = {"off": {"rho": 0.0, "theta": 0.2}, "on": {"rho": 5e-4, "theta": 0.18}}


@pytest.mark.parametrize("material", ["sand", "glass"])
@pytest.mark.parametrize("tapping", ["off", "on"])
def test_presets_are_table_I(material, tapping):
    """The presets hold the values of Table I; glass beads have xi = 0 and no misalignment."""
    p = make_parameters(material, tapping)
    expected = {**TABLE_I, **TAPPING_TABLE[tapping]}
    if material == "glass":
        expected["xi0"] = 0.0
    for name, value in expected.items():
        if name == "beta" and material == "glass":
            continue
        assert getattr(p, name) == value, name
    assert p.misalignment == (material == "sand")
    assert p.frictional == (material == "sand")
    assert p.tapped == (tapping == "on")
    assert (p.material, p.tapping) == (material, tapping)
    assert p.chi_c == pytest.approx(0.4, rel=1e-15)
    assert set(PARAMETER_NAMES) <= set(p.as_dict())


def test_overrides_by_name():
    """Overrides replace exactly the named entries, by keyword or mapping, and with_values revalidates."""
    base = make_parameters("sand", "on")
    p = make_parameters("sand", "on", theta=0.17)
    q = make_parameters("sand", "on", {"theta": 0.17, "xi0": 2})
    assert p.theta == 0.17 and q.theta == 0.17 and q.xi0 == 2.0 and isinstance(q.xi0, float)
    for name in PARAMETER_NAMES:
        if name != "theta":
            assert getattr(p, name) == getattr(base, name), name
    assert base.with_values(beta=40.0).beta == 40.0 and base.beta == 20.0
    with pytest.raises(ParameterError) as info:
        base.with_values(theta=0.3)
    assert info.value.key == "theta"


@pytest.mark.parametrize(
    "name, value",
    [
        ("rho", -1e-4),
        ("q0", -2.0),
        ("C0", 0.0),
        ("xi0", -1.0),
        ("beta", -5.0),
        ("theta", 0.3),
        ("theta", 0.35),
        ("theta", -0.01),
        ("eps0", 0.0),
        ("epsZ", -0.5),
        ("eps1", 0.0),
        ("eps_a", -0.1),
        ("chihatA", 0.3),
        ("chihatA", 0.25),
        ("chihat0", 0.0),
        ("chihat1", -0.01),
        ("s0", float("nan")),
        ("A", float("inf")),
        ("s0", "0.4"),
        ("A", True),
        ("temperature", 1.0),
    ],
)
def test_invalid_parameters_rejected(name, value):
    """Invalid or unknown parameters raise ParameterError naming the parameter."""
    with pytest.raises(ParameterError) as info:
        make_parameters("sand", "off", **{name: value})
    assert info.value.key == name
    assert name in str(info.value)
    assert info.value.exit_code == 2


def test_chihat0_raised_past_chihatA_names_chihatA():
    """Raising chihat0 to chihatA is rejected (eq:vft needs chihatA > chihat0)."""
    with pytest.raises(ParameterError) as info:
        make_parameters("glass", "on", chihat0=0.33)
    assert info.value.key == "chihatA"


@pytest.mark.parametrize("kind, name", [("material", "rock"), ("tapping", "sometimes")])
def test_unknown_presets_rejected(kind, name):
    """Unknown material or tapping presets raise ParameterError naming the preset kind."""
    args = {"material": "sand", "tapping": "off", kind: name}
    with pytest.raises(ParameterError) as info:
        make_parameters(args["material"], args["tapping"])
    assert info.value.key == kind and name in str(info.value)


def test_parameters_frozen():
    """A Parameters is immutable."""
    p = make_parameters("sand", "off")
    with pytest.raises(AttributeError):
        p.theta = 0.1  # type: ignore[misc]


@pytest.mark.slow
def test_stress_for_rate_stops_where_the_rate_is_flat_to_rounding(monkeypatch):
    """Just above the jammed yield stress (q down to 1e-300) q(s) is flat to rounding: each
    root still ends within the rounding of q(s), in far fewer than the 200 iterations allowed
    (measured: at most 51 Newton iterations on this grid, where stopping on Newton's step
    alone took all 200 for 2830 of its 180000 entries).

    A root passes when ``|q(s) - q| <= |dq/ds| ulp(s) + 1e-15 q_max`` (the rounding of ``phi``
    is absolute, of q_max = 2 eps0 C0 Lambda): measured at most 0.64 of that, with and without
    tapping; no root lies more than 4 ulps below the yield stress."""
    q, chi = (a.ravel() for a in np.meshgrid(np.geomspace(1e-300, 1.0, 3000), np.linspace(0.02, 0.9, 60)))
    calls: list[int] = []

    def counted(s, c, params):
        calls.append(1)
        return local_state(s, c, params)

    for p in (make_parameters("sand", "off"), make_parameters("sand", "on")):
        calls.clear()
        monkeypatch.setattr(homogeneous, "local_state", counted)
        s = homogeneous.stress_for_rate(q, chi, p)
        monkeypatch.undo()
        assert len(calls) <= 100
        ok = np.isfinite(s)
        assert ok.sum() > 0.9 * s.size
        assert np.all(np.isnan(s[~ok])) and np.all(q[~ok] >= max_plastic_rate(chi[~ok], p))
        st = local_state(s[ok], chi[ok], p)
        tol = np.abs(st.dq_ds) * np.spacing(s[ok]) + 1e-15 * max_plastic_rate(chi[ok], p)
        assert np.all(np.abs(st.q - q[ok]) <= tol)
        if not p.tapped:
            assert np.all(s[ok] >= yield_stress(chi[ok], p) * (1.0 - 4.0 * np.finfo(float).eps))
