"""What a fit returns, and ``fit.json`` (docs/fitting.md, "What a fit writes").

``status`` is ``converged``, ``iteration_limit`` (least squares stopped on
``method.max_iterations``), ``not_converged`` (a chain whose R-hat or effective
sample size misses its bound) or ``failed``; :attr:`FitResult.exit_code` is 0 for
``converged`` and 3 otherwise.  Unconstrained parameters (``constrained: false``)
are reported with ``interval_95`` null and a warning naming them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from .mcmc import Posterior
from .spec import FitSpec
from .stats import Uncertainty


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@dataclass
class FitResult:
    """A fit's answer (see the module docstring); ``fit.json`` is :meth:`as_json`."""

    spec: FitSpec
    status: str
    message: str
    best: np.ndarray
    uncertainty: Uncertainty
    predictions: np.ndarray
    chi_square: float
    iterations: int
    jacobians: int
    wall_time: float
    counters: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    posterior: Posterior | None = None
    out_dir: Path | None = None
    directories: list[str | None] | None = None
    #: one record per least-squares start (``method.starts``)
    starts: list[dict] = field(default_factory=list)

    @property
    def dof(self) -> int:
        return self.spec.dof

    @property
    def reduced_chi_square(self) -> float:
        return self.chi_square / self.dof if self.dof > 0 else math.nan

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def exit_code(self) -> int:
        return 0 if self.converged else 3

    @property
    def values(self) -> dict[str, float]:
        """The best values by key."""
        return {p.key: float(v) for p, v in zip(self.spec.parameters, self.best)}

    @property
    def standard_errors(self) -> dict[str, float]:
        return {p.key: float(e) for p, e in zip(self.spec.parameters, self.uncertainty.standard_error)}

    @property
    def unconstrained(self) -> tuple[str, ...]:
        return self.uncertainty.unconstrained

    def as_json(self) -> dict[str, Any]:
        spec = self.spec
        u = self.uncertainty
        parameters = {}
        for i, p in enumerate(spec.parameters):
            constrained = p.key not in u.unconstrained
            entry: dict[str, Any] = {
                "value": self.best[i],
                "standard_error": u.standard_error[i],
                "interval_95": list(u.interval[i]) if constrained else None,
                "constrained": constrained,
                "start": p.start,
                "bounds": [p.low, p.high],
                "scale": p.scale,
                "prior": None if p.prior is None else {p.prior.kind: [p.prior.mu, p.prior.sigma]},
                "data": list(p.data) or [d.name for d in spec.datasets],
            }
            if self.posterior is not None:
                post = self.posterior
                entry["posterior"] = {
                    "median": post.median[i],
                    "mean": post.mean[i],
                    "sd": post.sd[i],
                    "interval_95": list(post.interval[i]),
                    "rhat": post.rhat[i],
                    "ess": post.ess[i],
                    "autocorrelation_time": post.tau[i],
                }
            parameters[p.key] = entry
        data = []
        offsets = np.cumsum([0, *(len(d.table) for d in spec.datasets)])
        for i, d in enumerate(spec.datasets):
            pred = self.predictions[offsets[i] : offsets[i + 1]]
            r = ((pred - d.table.y) / d.table.sigma)[d.counted]
            data.append(
                {
                    "name": d.name,
                    "file": d.table.path,
                    "control": d.table.control,
                    "observable": d.table.observable,
                    "unit": d.table.unit,
                    "rows": len(d.table),
                    "counted": int(d.counted.sum()),
                    "relative_to": d.relative_to,
                    "set": d.changes,
                    "chi_square": float(np.sum(r**2)),
                }
            )
        out: dict[str, Any] = {
            "written_by": "shearband",
            "version": __version__,
            "fit_file": spec.source,
            "model": spec.model,
            "method": spec.method.name,
            "status": self.status,
            "message": self.message,
            "converged": self.converged,
            "parameters": parameters,
            "correlation": {"parameters": [p.key for p in spec.parameters], "matrix": u.correlation},
            "chi_square": self.chi_square,
            "points": spec.points,
            "free_parameters": len(spec.parameters),
            "dof": self.dof,
            "reduced_chi_square": self.reduced_chi_square,
            "evaluations": self.counters.get("evaluations"),
            "iterations": self.iterations,
            "jacobians": self.jacobians,
            "wall_time": self.wall_time,
            "warnings": self.warnings,
            "unconstrained": list(u.unconstrained),
            "model_counters": self.counters,
            "starts": self.starts,
            "data": data,
        }
        if self.posterior is not None:
            post = self.posterior
            out["mcmc"] = {
                "walkers": spec.method.walkers,
                "steps": spec.method.steps,
                "burn": spec.method.burn,
                "thin": spec.method.thin,
                "seed": spec.method.seed,
                "samples": len(post.samples),
                "acceptance_fraction": post.acceptance,
                "diagnostics": post.diagnostics,
                "converged": post.converged,
                "message": post.message,
                "evaluations": post.evaluations,
                "correlation": post.correlation,
            }
        return finite(out)
