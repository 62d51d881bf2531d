"""Data made by the model itself: what recovery and coverage checks fit, and the worked example.

:func:`synthesize` evaluates a fit's model at given "true" parameter values at its
data sets' rates (the same path a fit evaluates: nothing is computed twice) and adds
Gaussian noise of standard deviation ``fraction`` times the data set's span (max - min
of the true values; the observable's magnitude where the span is 0): a relative
measure that means the same for a thickness change read from the lowest rate, whose
values start at 0, and for ``V/V0`` near 1.  :func:`write_csv` writes a data file in
the format :func:`~shearband.inference.data.read_data` reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_write_text
from .homogeneous import HomogeneousModel
from .models import Model
from .observables import CONTROL_UNIT
from .spec import FitSpec


def write_csv(
    path: str | Path,
    control: str,
    x: Sequence[float],
    observable: str,
    unit: str,
    y: Sequence[float],
    sigma: Sequence[float],
    comment: str = "",
) -> None:
    """A data file: ``control [unit], observable [unit], sigma [unit]`` and one row per point."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines.append(f"{control} [{CONTROL_UNIT[control]}],{observable} [{unit}],sigma [{unit}]")
    lines.extend(f"{a!r},{b!r},{c!r}" for a, b, c in zip(map(float, x), map(float, y), map(float, sigma)))
    atomic_write_text(path, "\n".join(lines) + "\n")


def truth_values(spec: FitSpec, truth: Mapping[str, float], model: Model | None = None) -> list[np.ndarray]:
    """The model at ``truth`` (a value per free parameter's key) for each data set, mapped as its data."""
    model = model if model is not None else HomogeneousModel(spec)
    v = np.array([[truth[p.key] for p in spec.parameters]])
    prediction = model.predict(v)[0]
    if not np.all(np.isfinite(prediction)):
        raise ValueError(f"the model has no value at {dict(truth)}: {model.failures}")
    offsets = np.cumsum([0, *(len(d.table) for d in spec.datasets)])
    return [prediction[offsets[i] : offsets[i + 1]] for i in range(len(spec.datasets))]


def noise_scale(values: np.ndarray, fraction: float) -> float:
    """``fraction`` of the span of ``values`` (of their magnitude if they are all equal)."""
    span = float(np.max(values) - np.min(values))
    return fraction * (span if span > 0.0 else float(np.max(np.abs(values))))


def synthesize(
    spec: FitSpec,
    truth: Mapping[str, float],
    fraction: float,
    rng: np.random.Generator,
    model: Model | None = None,
    exact: Sequence[np.ndarray] | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(y, sigma)`` per data set: the model at ``truth`` plus noise (see the module docstring).

    A relative data set's reference row stays exactly 0 (it is read relative to itself).
    ``exact`` reuses values already computed by :func:`truth_values`.
    """
    exact = exact if exact is not None else truth_values(spec, truth, model)
    out = []
    for d, values in zip(spec.datasets, exact):
        sigma = np.full(len(values), noise_scale(values, fraction))
        y = values + sigma * rng.standard_normal(len(values))
        if d.reference is not None:
            y[d.table.x == d.table.x[d.reference]] = 0.0
        out.append((y, sigma))
    return out
