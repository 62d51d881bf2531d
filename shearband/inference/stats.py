"""Uncertainties and diagnostics: the least-squares covariance, what the data leave unconstrained,
and the convergence of a Markov chain (R-hat, effective sample size).

**Covariance** (least squares): with ``J`` the Jacobian of the normalized residuals in
internal coordinates at the optimum, ``C_z = (J^T J)^-1`` (by the singular value
decomposition: a direction whose singular value is below :data:`RANK_TOL` of the
largest is not determined, and every parameter with weight on it has an infinite
standard error), then ``C = D C_z D s2`` with ``D = diag(dv/dz)`` and ``s2`` the reduced
chi-square (the data's scatter sets the scale, as ``scipy.optimize.curve_fit``
does by default).  The 95 % interval is ``v +- t_{0.975, dof} sigma`` (Student's t:
``s2`` is estimated from ``dof`` residuals).

**Unconstrained** (docs/fitting.md, "Honest answers"): a parameter with a correlation
beyond :data:`MAX_CORRELATION` with another, a standard error larger than its
bounds' span, or an undetermined direction.

**Chains** (each walker a chain): the rank-normalized split R-hat and the bulk
effective sample size of Vehtari et al. (2021), the algorithms of ArviZ's ``rhat`` and
``ess`` (tests/inference/test_mcmc.py compares the two where ArviZ is installed; this
module does not import ArviZ, whose import alone took 5-30 s here), and emcee's
integrated autocorrelation time per parameter.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as scipy_stats

from .parameters import FreeParameter

#: A singular value below this fraction of the largest is an undetermined direction.
RANK_TOL = 1e-10
#: A correlation beyond this (in absolute value) leaves the pair unconstrained.
MAX_CORRELATION = 0.99


@dataclass(frozen=True)
class Uncertainty:
    """Standard errors, correlations and 95 % intervals of the parameters, and which are unconstrained."""

    standard_error: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    interval: np.ndarray  # (k, 2)
    unconstrained: tuple[str, ...]
    warnings: tuple[str, ...]


def covariance(jacobian: np.ndarray, slopes: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``(C, undetermined)``: the covariance of the values whose ``dv/dz`` are ``slopes`` (``inf``
    along undetermined directions) and, per parameter, whether an undetermined direction has weight on it."""
    k = len(slopes)
    _, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    good = s > RANK_TOL * (s[0] if len(s) and s[0] > 0 else 1.0)
    inv = np.zeros_like(s)
    inv[good] = 1.0 / s[good] ** 2
    cz = (vt.T * inv) @ vt
    undetermined = np.zeros(k, bool)
    for j in np.nonzero(~good)[0]:
        undetermined |= np.abs(vt[j]) > 1e-6
    if len(s) < k:  # fewer residuals than parameters
        undetermined[:] = True
    c = cz * np.outer(slopes, slopes) * scale
    c[undetermined, :] = np.inf
    c[:, undetermined] = np.inf
    return c, undetermined


def correlation(c: np.ndarray) -> np.ndarray:
    se = np.sqrt(np.diag(c))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = c / np.outer(se, se)
    r[~np.isfinite(r)] = np.nan
    np.fill_diagonal(r, 1.0)
    return r


def judge(
    parameters: Sequence[FreeParameter],
    best: np.ndarray,
    se: np.ndarray,
    corr: np.ndarray,
    undetermined: np.ndarray | None = None,
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The parameters the data leave unconstrained, and one warning per reason (naming them)."""
    names = [p.key for p in parameters]
    bad: set[str] = set()
    lines = []
    if undetermined is not None and np.any(undetermined):
        found = [n for n, u in zip(names, undetermined) if u]
        bad.update(found)
        lines.append(f"the data do not determine {', '.join(found)} (a combination of them leaves the fit unchanged)")
    for i in range(len(parameters)):
        for j in range(i + 1, len(parameters)):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) > MAX_CORRELATION:
                bad.update((names[i], names[j]))
                lines.append(
                    f"{names[i]} and {names[j]} are correlated by {corr[i, j]:+.4f}: the data constrain a "
                    "combination of them, not each"
                )
    for p, v, e in zip(parameters, best, se):
        if np.isfinite(e) and e > p.span:
            bad.add(p.key)
            lines.append(f"{p.key}: standard error {e:.3g} exceeds its bounds' span {p.span:.3g}")
        if np.isclose(p.internal(v), 0.0, atol=1e-9) or np.isclose(p.internal(v), 1.0, atol=1e-9):
            lines.append(f"{p.key} = {v:.6g} sits at its bound: the optimum lies outside the bounds, or at them")
    ordered = tuple(n for n in names if n in bad)
    return ordered, tuple(lines)


def least_squares_uncertainty(
    jacobian: np.ndarray, z: np.ndarray, best: np.ndarray, parameters: Sequence[FreeParameter], scale: float, dof: int
) -> Uncertainty:
    slopes = np.array([float(p.slope(zi)) for p, zi in zip(parameters, z)])
    c, undetermined = covariance(jacobian, slopes, scale)
    se = np.sqrt(np.diag(c))
    corr = correlation(c)
    t = float(scipy_stats.t.ppf(0.975, dof)) if dof > 0 else np.inf
    interval = np.column_stack([best - t * se, best + t * se])
    unconstrained, lines = judge(parameters, best, se, corr, undetermined)
    return Uncertainty(se, c, corr, interval, unconstrained, lines)


# ----------------------------------------------------------------------------- chains


def _split(draws: np.ndarray) -> np.ndarray:
    """``(chains, draws)`` to ``(2 chains, draws/2)``: each chain's halves."""
    half = draws.shape[1] // 2
    return np.vstack([draws[:, :half], draws[:, -half:]])


def _z_scale(draws: np.ndarray) -> np.ndarray:
    """Rank normalization: pooled ranks through the normal quantile, ``(r - 3/8)/(S + 1/4)``."""
    ranks = scipy_stats.rankdata(draws, method="average").reshape(draws.shape)
    return scipy_stats.norm.ppf((ranks - 0.375) / (draws.size + 0.25))


def _rhat(draws: np.ndarray) -> float:
    n = draws.shape[1]
    between = n * np.var(draws.mean(axis=1), ddof=1)
    within = np.mean(np.var(draws, axis=1, ddof=1))
    return float(np.sqrt((between / within + n - 1) / n))


def _autocovariance(draws: np.ndarray) -> np.ndarray:
    """Each chain's (biased) autocovariance at every lag, by FFT."""
    n = draws.shape[1]
    m = 2 ** int(np.ceil(np.log2(2 * n)))
    centred = draws - draws.mean(axis=1, keepdims=True)
    f = np.fft.rfft(centred, n=m, axis=1)
    return np.fft.irfft(f * np.conjugate(f), n=m, axis=1)[:, :n] / n


def _ess(draws: np.ndarray) -> float:
    """The effective sample size of ``(chains, draws)`` by Geyer's initial monotone sequence."""
    chains, n = draws.shape
    acov = _autocovariance(draws)
    mean_var = np.mean(acov[:, 0]) * n / (n - 1.0)
    var_plus = mean_var * (n - 1.0) / n + (np.var(draws.mean(axis=1), ddof=1) if chains > 1 else 0.0)
    rho = np.zeros(n)
    even, odd = 1.0, 1.0 - (mean_var - np.mean(acov[:, 1])) / var_plus
    rho[0], rho[1] = even, odd
    t = 1
    while t < n - 3 and even + odd > 0.0:  # initial positive sequence
        even = 1.0 - (mean_var - np.mean(acov[:, t + 1])) / var_plus
        odd = 1.0 - (mean_var - np.mean(acov[:, t + 2])) / var_plus
        if even + odd >= 0.0:
            rho[t + 1], rho[t + 2] = even, odd
        t += 2
    last = t - 2
    if even > 0.0:
        rho[last + 1] = even
    t = 1
    while t <= last - 2:  # made monotone
        if rho[t + 1] + rho[t + 2] > rho[t - 1] + rho[t]:
            rho[t + 1] = rho[t + 2] = 0.5 * (rho[t - 1] + rho[t])
        t += 2
    total = chains * n
    tau = -1.0 + 2.0 * np.sum(rho[: last + 1]) + np.sum(rho[last + 1 : last + 2])
    return float(total / max(tau, 1.0 / np.log10(total)))


def chain_diagnostics(chain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rank-normalized split R-hat (the larger of the bulk's and the folded tail's) and bulk
    effective sample size per parameter of ``chain`` ``(steps, walkers, k)``, each walker a chain
    (Vehtari, Gelman, Simpson, Carpenter and Buerkner, Bayesian Analysis 16, 667, 2021)."""
    rhat, ess = [], []
    for i in range(chain.shape[2]):
        draws = _split(chain[:, :, i].T)
        folded = np.abs(draws - np.median(draws))
        rhat.append(max(_rhat(_z_scale(draws)), _rhat(_z_scale(folded))))
        ess.append(_ess(_z_scale(draws)))
    return np.array(rhat), np.array(ess)


def effective_samples(chain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ess, tau)`` per parameter: ``steps * walkers / tau`` with tau the integrated autocorrelation time."""
    import emcee

    log = logging.getLogger("emcee")
    level = log.level
    log.setLevel(logging.ERROR)  # (a short chain is judged by min_ess, not by emcee's warning)
    try:
        tau = np.asarray(emcee.autocorr.integrated_time(chain, quiet=True), dtype=float)
    finally:
        log.setLevel(level)
    return chain.shape[0] * chain.shape[1] / tau, tau
