"""A 60-digit reference of the homogeneous steady state (``eq:X_ss2`` with ``eq:q_s2``).

Written with :mod:`decimal` and bisection only, independently of
shearband.physics: ``chihat`` by bisection of ``eq:vft`` in ``ln(chihat -
chihat0)``, the stress that carries q by bisection in ``ln s``, and the root
of ``R(chi) = Gamma (chihat - chi) - (xi + rho)(chi - theta)`` by bisection in
chi.  ``Gamma = (s/s0) q / (eps0 Lambda)`` is ``eq:q_s`` with ``eq:Gamma``.
Every float input is taken at its exact binary value.  About 0.3-0.8 s a root.
"""

from __future__ import annotations

from collections.abc import Mapping
from decimal import Decimal, localcontext
from typing import Any

PRECISION = 60


def _tanh(x: Decimal) -> Decimal:
    if x < Decimal("1e-12"):
        return x - x**3 / 3 + 2 * x**5 / 15
    e = (-2 * x).exp()
    return (1 - e) / (1 + e)


def _drive_excess(s: Decimal, chi: Decimal, p: Mapping[str, Decimal]) -> Decimal:
    """``T - m_eq`` (``eq:Ts``, ``eq:m_eq`` in the paper's quadratic form)."""
    u = s / p["s0"]
    t = _tanh(p["eps0"] * s / (p["epsZ"] * chi))
    if p["rho"] == 0:  # jammed: m = T below yield, s0/s above
        return t - 1 / u if u * t >= 1 else Decimal(0)
    r = p["rho"] / (2 * p["C0"])
    b = 1 + u * t + r
    return t - 2 * t / (b + (b * b - 4 * u * t).sqrt())


def _density(chi: Decimal) -> Decimal:
    return 2 * (-1 / chi).exp()


def _stress(q: Decimal, chi: Decimal, p: Mapping[str, Decimal]) -> Decimal:
    rate = 2 * p["eps0"] * p["C0"] * _density(chi)
    lo, hi = Decimal("1e-320").ln(), Decimal("1e30").ln()
    for _ in range(90):
        mid = (lo + hi) / 2
        if rate * _drive_excess(mid.exp(), chi, p) < q:
            lo = mid
        else:
            hi = mid
    return ((lo + hi) / 2).exp()


def _chihat(q: Decimal, p: Mapping[str, Decimal]) -> Decimal:
    log_rate = (p["q0"] / q).ln()
    width = p["chihatA"] - p["chihat0"]
    lo, hi = Decimal("1e-320").ln(), Decimal("1e15").ln()
    for _ in range(230):
        mid = (lo + hi) / 2
        x = mid.exp()
        g = p["A"] / (p["chihat0"] + x) + p["chihat1"] / x * (-3 * x / width).exp()
        if g > log_rate:
            lo = mid
        else:
            hi = mid
    return p["chihat0"] + ((lo + hi) / 2).exp()


def _balance(q: Decimal, chi: Decimal, ch: Decimal, p: Mapping[str, Decimal]):
    s = _stress(q, chi, p)
    gamma = s / p["s0"] * q / (p["eps0"] * _density(chi))
    xi = p["xi0"] * _tanh(p["beta"] * gamma * gamma) if p["xi0"] > 0 else Decimal(0)
    return gamma * (ch - chi) - (xi + p["rho"]) * (chi - p["theta"]), s, gamma


def reference_state(q: float, params: Mapping[str, Any], lo: float, hi: float) -> tuple[float, float, float, float]:
    """``(chi_ss, s/p, Gamma, chihat)`` of the root of R in ``[lo, min(hi, chihat)]``.

    R must change sign over the bracket (else ValueError); a root at ``chihat``
    itself (``xi + rho = 0``) is returned as it is.
    """
    with localcontext() as ctx:
        ctx.prec = PRECISION
        p = {k: Decimal(float(v)) for k, v in params.items() if isinstance(v, float)}
        rate = Decimal(float(q))
        ch = _chihat(rate, p)
        a, b = Decimal(float(lo)), min(Decimal(float(hi)), ch)
        r_b = _balance(rate, b, ch, p)[0]
        if r_b == 0:
            a = b
        r_a = _balance(rate, a, ch, p)[0]
        if r_a * r_b > 0:
            raise ValueError(f"[{lo}, {hi}] does not bracket a steady state at q = {q}")
        while b - a > Decimal("1e-22") * b:
            mid = (a + b) / 2
            if (_balance(rate, mid, ch, p)[0] > 0) == (r_a > 0):
                a = mid
            else:
                b = mid
        chi = (a + b) / 2
        _, s, gamma = _balance(rate, chi, ch, p)
        return float(chi), float(s), float(gamma), float(ch)
