"""``shearband fit``: a fit file in, the parameters its data imply (with uncertainties) out.

:func:`run_fit` reads and checks the fit file and its data (nothing is written on
bad input), fits by least squares from the start values, estimates the covariance
at the optimum, samples the posterior from there (``method.name = "mcmc"``), judges
what the data leave unconstrained, and writes the fit's files into ``out_dir``
(:mod:`~shearband.inference.output`).  A layer fit needs ``out_dir``: its points are
run directories there.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2 as chi2_distribution
from scipy.stats import qmc

from ..errors import InputError
from ..run.lock import RunLock
from ..run.ownership import remove_if_bare
from ..sweep.result import SweepReporter
from .homogeneous import HomogeneousModel
from .layer import LayerModel
from .least_squares import Optimum, fit_least_squares
from .mcmc import sample
from .models import Model
from .objective import Objective
from .output import check_fit_directory, prepare_fit_directory, write_outputs
from .parameters import internals
from .result import FitResult
from .spec import FitSpec, load_fit
from .stats import covariance, least_squares_uncertainty

#: A chi-square above this quantile of its distribution is warned of.
IMPROBABLE = 0.999
#: Points of the figure's curve per data set (homogeneous model).
CURVE_POINTS = 80


def run_fit(
    source: str | Path | FitSpec,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    resume: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    reporter: SweepReporter | None = None,
) -> FitResult:
    """Fit, and write the fit's files into ``out_dir`` (none with ``out_dir=None``).

    Raises :class:`~shearband.errors.InputError` for a bad fit file, bad data or an
    unusable directory (nothing written); a fit that stops on its iteration limit
    or whose chain has not converged returns with ``status`` saying so
    (``exit_code`` 3).
    """
    spec = source if isinstance(source, FitSpec) else load_fit(source)
    if workers < 1:
        raise InputError(f"must be >= 1, got {workers}", key="--workers")
    out = Path(out_dir) if out_dir is not None else None
    if out is None:
        if spec.model == "layer":
            raise InputError("a layer fit runs its points into a directory: give --out DIR", key="--out")
        if force or resume:
            raise InputError("--force and --resume apply to an output directory", key="--out")
        return _fit(spec, HomogeneousModel(spec), None)
    check_fit_directory(out, force, resume)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with RunLock(out):
            check_fit_directory(out, force, resume)
            prepare_fit_directory(out, force)
            if spec.model == "layer":
                model: Model = LayerModel(spec, out, workers=workers, scheduler=scheduler, reporter=reporter)
            else:
                model = HomogeneousModel(spec)
            return _fit(spec, model, out)
    finally:
        if created:
            remove_if_bare(out)


def _best_of_starts(objective: Objective, spec: FitSpec, z0: np.ndarray) -> tuple[Optimum, float, list[dict]]:
    """Least squares from the start values and from ``method.starts - 1`` more (scrambled Halton
    points in the bounds, seeded by ``method.seed``); the optimum of lowest chi-square among the
    converged ones (or among all if none converged), its chi-square, and a record per start."""
    zs = [z0]
    if spec.method.starts > 1:
        halton = qmc.Halton(len(z0), scramble=True, seed=spec.method.seed)
        zs += list(halton.random(spec.method.starts - 1))
    records: list[dict] = []
    found: list[tuple[Optimum, float]] = []
    for i, z in enumerate(zs):
        values = [float(p.value(zi)) for p, zi in zip(spec.parameters, z)]
        try:
            optimum = fit_least_squares(objective, spec.method, np.asarray(z, float))
        except InputError as err:
            if i == 0:
                raise
            records.append({"start": values, "converged": False, "chi_square": None, "status": err.message})
            continue
        predictions = objective.predictions(optimum.z[None, :])
        chi2 = float(objective.chi_square(predictions)[0])
        found.append((optimum, chi2))
        records.append(
            {
                "start": values,
                "value": [float(p.value(zi)) for p, zi in zip(spec.parameters, optimum.z)],
                "converged": optimum.converged,
                "chi_square": chi2,
                "status": optimum.status,
            }
        )
    converged = [f for f in found if f[0].converged] or found
    optimum, chi2 = min(converged, key=lambda f: f[1])
    return optimum, chi2, records


def _fit(spec: FitSpec, model: Model, out: Path | None) -> FitResult:
    started = time.perf_counter()
    objective = Objective(spec, model)
    parameters = spec.parameters
    z0 = internals(parameters, np.array([p.start for p in parameters]))
    optimum, chi2, starts = _best_of_starts(objective, spec, z0)
    best = np.array([float(p.value(z)) for p, z in zip(parameters, optimum.z)])
    predictions = objective.predictions(optimum.z[None, :])[0]
    dof = spec.dof
    scale = chi2 / dof if dof > 0 else 1.0
    uncertainty = least_squares_uncertainty(optimum.jacobian, optimum.z, best, parameters, scale, dof)
    status, message = optimum.status, optimum.message
    warnings = list(uncertainty.warnings)
    if dof > 0 and chi2 > float(chi2_distribution.ppf(IMPROBABLE, dof)):
        warnings.append(
            f"reduced chi-square {chi2 / dof:.3g} is improbable for {dof} degrees of freedom (p < {1 - IMPROBABLE:g}): "
            "the model does not describe the data within their uncertainties, or the fit stopped in a local "
            "minimum (try another start)"
        )
    if dof == 0:
        warnings.append("as many free parameters as data points: no degrees of freedom, no scatter to scale by")
    posterior = None
    if spec.method.name == "mcmc" and optimum.converged:
        cov_z, _ = covariance(optimum.jacobian, np.ones(len(parameters)), 1.0)
        posterior = sample(objective, spec.method, optimum.z, cov_z)
        if not posterior.converged:
            status = "not_converged"
        message = f"least squares: {message}; mcmc: {posterior.message}"
    if model.failures:
        warnings.append(
            "the model could not be evaluated at some trial parameters (least squares stepped back): "
            + "; ".join(f"{reason} ({n}x)" for reason, n in model.failures.items())
        )
    directories = None
    if isinstance(model, LayerModel):
        directories = model.directories(best)
        if model.unsettled:
            warnings.append(
                f"{len(model.unsettled)} runs did not settle by loading.strain (their final values were used): "
                + ", ".join(sorted(model.unsettled)[:5])
                + (" ..." if len(model.unsettled) > 5 else "")
            )
    if len(starts) > 1:
        chosen = min(range(len(starts)), key=lambda i: starts[i]["chi_square"] if starts[i]["converged"] else np.inf)
        distinct = sorted({float(f"{s['chi_square']:.4g}") for s in starts if s["converged"]})
        if len(distinct) > 1:
            warnings.append(
                f"the {len(starts)} starts ended at {len(distinct)} different optima (chi-squares "
                + ", ".join(f"{c:.4g}" for c in distinct[:6])
                + f"); the best is reported (start {chosen})"
            )
    result = FitResult(
        spec=spec,
        status=status,
        message=message,
        best=best,
        uncertainty=uncertainty,
        predictions=predictions,
        chi_square=chi2,
        iterations=optimum.iterations,
        jacobians=optimum.jacobians,
        wall_time=0.0,
        counters=model.counters(),
        warnings=warnings,
        posterior=posterior,
        out_dir=out,
        directories=directories,
        starts=starts,
    )
    result.wall_time = time.perf_counter() - started
    if out is not None:
        curves = []
        for index, d in enumerate(spec.datasets):
            x = np.geomspace(d.table.x.min(), d.table.x.max(), CURVE_POINTS)
            y = model.curve(best, index, x) if d.table.x.min() < d.table.x.max() else None
            curves.append(None if y is None else (x, y))
        write_outputs(result, out, curves)
    return result
