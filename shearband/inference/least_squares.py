"""Least squares: ``scipy.optimize.least_squares`` (trust region reflective, within the bounds).

The fit runs in internal coordinates ``z`` in ``[0, 1]``
(:mod:`~shearband.inference.parameters`) with ``x_scale = "jac"``.  The Jacobian is
forward differences of step ``method.diff_step`` in ``z`` (backward where the step
would leave the bounds), all columns in one call of the model: one batch of parameter
sets, which the layer model runs as one sweep, in parallel.  ``method.max_iterations``
bounds the model's evaluations at trial points (each followed, when accepted, by a
Jacobian); reaching it is the status ``iteration_limit`` (exit 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError
from .objective import FAILED, Objective
from .spec import Method

#: scipy's status codes that mean converged, and what each says.
CONVERGED = {1: "gtol", 2: "ftol", 3: "xtol", 4: "ftol and xtol"}


@dataclass(frozen=True)
class Optimum:
    """Where least squares stopped: internal ``z``, its Jacobian, the status and scipy's message."""

    z: np.ndarray
    jacobian: np.ndarray
    converged: bool
    status: str
    message: str
    iterations: int
    jacobians: int


class _Residuals:
    """The residual function and its forward-difference Jacobian, sharing the last evaluation."""

    def __init__(self, objective: Objective, step: float):
        self.objective = objective
        self.step = step
        self.last: tuple[bytes, np.ndarray] | None = None

    def __call__(self, z: np.ndarray) -> np.ndarray:
        key = np.asarray(z, float).tobytes()
        if self.last is not None and self.last[0] == key:
            return self.last[1]
        r = self.objective.residuals(z[None, :])[0]
        self.last = (key, r)
        return r

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        r0 = self(z)
        k = len(z)
        h = np.where(z + self.step <= 1.0, self.step, -self.step)
        Z = np.repeat(z[None, :], k, axis=0) + np.diag(h)
        R = self.objective.residuals(Z)
        return ((R - r0[None, :]) / h[:, None]).T


def fit_least_squares(objective: Objective, method: Method, z0: np.ndarray) -> Optimum:
    """Minimize the residuals from ``z0``; returns the optimum with its Jacobian."""
    f = _Residuals(objective, method.diff_step)
    if np.any(f(z0) == FAILED):
        reasons = "; ".join(objective.model.failures) or "no value"
        raise InputError(
            f"the model cannot be evaluated at the start values: {reasons}",
            key="parameters",
            source=objective.spec.source,
        )
    result = least_squares(
        f,
        z0,
        jac=f.jacobian,
        bounds=(0.0, 1.0),
        method="trf",
        x_scale="jac",
        ftol=method.tolerance,
        xtol=method.tolerance,
        gtol=method.tolerance,
        max_nfev=method.max_iterations,
    )
    converged = result.status in CONVERGED
    status = "converged" if converged else ("iteration_limit" if result.status == 0 else "failed")
    message = str(result.message)
    if result.status == 0:
        message = (
            f"stopped on the iteration limit (method.max_iterations = {method.max_iterations} model evaluations) "
            "before converging; raise it or start closer"
        )
    return Optimum(
        z=np.asarray(result.x, float),
        jacobian=np.asarray(result.jac, float),
        converged=converged,
        status=status,
        message=message,
        iterations=int(result.nfev),
        jacobians=int(result.njev or 0),
    )
