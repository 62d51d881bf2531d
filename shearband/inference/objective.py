"""The objective of a fit: normalized residuals, the chi-square and the log posterior.

For data rows ``i`` (a relative data set's reference row left out: its residual is
0 by construction) ``r_i = (model_i - y_i) / sigma_i`` and ``chi2 = sum r_i^2``.
A prior adds its rows (:meth:`~shearband.inference.parameters.Prior.residual`) to
the residuals least squares minimizes, and its log density to the log posterior
``-chi2/2 + log prior`` the sampler draws from; neither enters ``chi2``.  A
parameter set the model cannot evaluate has residuals :data:`FAILED` (least squares
backs off from it) and log posterior ``-inf``.
"""

from __future__ import annotations

import numpy as np

from .models import Model
from .parameters import values
from .spec import FitSpec

#: The normalized residual of a row the model could not evaluate.
FAILED = 1e6


class Objective:
    """Residuals and log posterior of ``spec`` under ``model``, in internal coordinates ``z``."""

    def __init__(self, spec: FitSpec, model: Model):
        self.spec = spec
        self.model = model
        self.y = np.concatenate([d.table.y for d in spec.datasets])
        self.sigma = np.concatenate([d.table.sigma for d in spec.datasets])
        self.counted = np.concatenate([d.counted for d in spec.datasets])
        self.priors = [(i, p.prior) for i, p in enumerate(spec.parameters) if p.prior is not None]

    def values(self, Z: np.ndarray) -> np.ndarray:
        return values(self.spec.parameters, Z)

    def predictions(self, Z: np.ndarray) -> np.ndarray:
        """``(m, rows)`` model values (NaN where it failed) at internal ``Z`` ``(m, k)``."""
        return self.model.predict(self.values(np.atleast_2d(Z)))

    def data_residuals(self, predictions: np.ndarray) -> np.ndarray:
        """``(m, counted rows)``; :data:`FAILED` where the model has no value."""
        r = (predictions[:, self.counted] - self.y[self.counted]) / self.sigma[self.counted]
        bad = ~np.all(np.isfinite(r), axis=1)
        r[bad] = FAILED
        return r

    def prior_residuals(self, Z: np.ndarray) -> np.ndarray:
        V = self.values(np.atleast_2d(Z))
        if not self.priors:
            return np.zeros((len(V), 0))
        return np.stack([prior.residual(V[:, i]) for i, prior in self.priors], axis=1)

    def residuals(self, Z: np.ndarray) -> np.ndarray:
        """``(m, counted rows + priors)``: what least squares minimizes."""
        Z = np.atleast_2d(Z)
        return np.hstack([self.data_residuals(self.predictions(Z)), self.prior_residuals(Z)])

    def chi_square(self, predictions: np.ndarray) -> np.ndarray:
        return np.sum(self.data_residuals(predictions) ** 2, axis=1)

    def log_posterior(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(log posterior, chi2)`` of each row of ``Z``: ``-inf`` outside the bounds or where the model fails."""
        Z = np.atleast_2d(Z)
        prior = np.zeros(len(Z))
        for i, p in enumerate(self.spec.parameters):
            prior += p.log_prior(Z[:, i])
        inside = np.isfinite(prior)
        logp = np.full(len(Z), -np.inf)
        chi2 = np.full(len(Z), np.nan)
        if np.any(inside):
            pred = self.predictions(np.clip(Z[inside], 0.0, 1.0))
            ok = np.all(np.isfinite(pred[:, self.counted]), axis=1)
            c = self.chi_square(pred)
            chi2[inside] = np.where(ok, c, np.nan)
            logp[inside] = np.where(ok, -0.5 * c + prior[inside], -np.inf)
        return logp, chi2
