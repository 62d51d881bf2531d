"""Markov chain Monte Carlo: emcee's affine-invariant ensemble (the ``[fit]`` extra).

The walkers start from the least-squares optimum, spread by its covariance (the
inverse of ``J^T J`` in internal coordinates, the data's own uncertainties: no
reduced chi-square), so the chains begin near the posterior and the burn-in is
short.  The log posterior is ``-chi2/2`` plus the priors, ``-inf`` outside the
bounds (:meth:`~shearband.inference.objective.Objective.log_posterior`), and emcee
passes every walker of a half-ensemble at once (``vectorize=True``): one model call
per half step (``method.moves``: see :data:`MOVES`).  ``method.steps`` steps of ``method.walkers`` walkers, the first
``method.burn`` discarded, every ``method.thin``-th kept.

Convergence: the rank-normalized split R-hat of every parameter at most
``method.max_rhat`` and its bulk effective sample size at least ``method.min_ess``
(:func:`~shearband.inference.stats.chain_diagnostics`, ArviZ's algorithms); a chain that misses
either is the status ``not_converged`` (exit 3), naming the diagnostic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .objective import Objective
from .parameters import values
from .spec import Method
from .stats import chain_diagnostics, correlation, effective_samples

#: emcee's proposals by ``method.moves``: differential evolution (80 %) with its snooker
#: variant (20 %), which mixed 2.5 times faster than the stretch move on the coverage
#: check's posterior (integrated autocorrelation time 9 against 22 steps), or the stretch move.
MOVES = {
    "de": lambda m: [(m.DEMove(), 0.8), (m.DESnookerMove(), 0.2)],
    "stretch": lambda m: [(m.StretchMove(), 1.0)],
}


@dataclass(frozen=True)
class Posterior:
    """The kept samples (values), their summaries and the chain's diagnostics."""

    samples: np.ndarray  # (steps kept * walkers, k), values
    log_posterior: np.ndarray  # (steps kept * walkers,)
    median: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    interval: np.ndarray  # (k, 2): the 2.5 and 97.5 percentiles
    correlation: np.ndarray
    rhat: np.ndarray
    ess: np.ndarray
    tau: np.ndarray
    acceptance: float
    diagnostics: str
    converged: bool
    message: str
    evaluations: int


def _start(z: np.ndarray, cov: np.ndarray, walkers: int, rng: np.random.Generator) -> np.ndarray:
    k = len(z)
    usable = np.all(np.isfinite(cov)) and np.all(np.linalg.eigvalsh(0.5 * (cov + cov.T)) > 0)
    if usable:
        draws = rng.multivariate_normal(z, cov, size=walkers)
    else:
        draws = z + 1e-3 * rng.standard_normal((walkers, k))
    draws = np.abs(draws)  # reflect into [0, 1]
    draws = np.where(draws > 1.0, 2.0 - draws, draws)
    return np.clip(draws, 1e-12, 1.0 - 1e-12)


def sample(objective: Objective, method: Method, z: np.ndarray, cov_z: np.ndarray) -> Posterior:
    """Run the ensemble from the optimum ``z`` (internal) with the spread ``cov_z``."""
    import emcee

    k = len(z)
    rng = np.random.default_rng(method.seed)
    start = _start(z, cov_z, method.walkers, rng)
    calls = {"n": 0}

    def log_prob(Z: np.ndarray) -> np.ndarray:
        calls["n"] += len(Z)
        return objective.log_posterior(Z)[0]

    moves = MOVES[method.moves](emcee.moves)
    sampler = emcee.EnsembleSampler(method.walkers, k, log_prob, vectorize=True, moves=moves)
    sampler.random_state = np.random.RandomState(method.seed).get_state()
    sampler.run_mcmc(start, method.steps, progress=False)
    chain_z = sampler.get_chain(discard=method.burn, thin=method.thin)
    chain = values(objective.spec.parameters, chain_z)  # (steps, walkers, k)
    logp = sampler.get_log_prob(discard=method.burn, thin=method.thin).reshape(-1)
    flat = chain.reshape(-1, k)
    _, tau = effective_samples(chain)
    rhat, ess = chain_diagnostics(chain)
    cov = np.cov(flat, rowvar=False).reshape(k, k)
    problems = []
    names = [p.key for p in objective.spec.parameters]
    for name, r, e in zip(names, rhat, ess):
        if not r <= method.max_rhat:
            problems.append(f"{name}: R-hat {r:.4f} > {method.max_rhat:g}")
        if not e >= method.min_ess:
            problems.append(f"{name}: effective sample size {e:.0f} < {method.min_ess:g}")
    converged = not problems
    message = (
        "converged (R-hat and effective sample size within method.max_rhat and method.min_ess)"
        if converged
        else "not converged: " + "; ".join(problems) + " (run more steps, or more walkers)"
    )
    return Posterior(
        samples=flat,
        log_posterior=logp,
        median=np.median(flat, axis=0),
        mean=flat.mean(axis=0),
        sd=flat.std(axis=0, ddof=1),
        interval=np.percentile(flat, [2.5, 97.5], axis=0).T,
        correlation=correlation(cov),
        rhat=np.asarray(rhat, float),
        ess=np.asarray(ess, float),
        tau=np.asarray(tau, float),
        acceptance=float(np.mean(sampler.acceptance_fraction)),
        diagnostics="rank-normalized split R-hat, bulk ESS (Vehtari et al. 2021)",
        converged=converged,
        message=message,
        evaluations=calls["n"],
    )
