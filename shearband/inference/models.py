"""What a model predicts for a data set: the shared part of the homogeneous and layer models.

A model turns parameter values ``V`` (one row per parameter set, one column per
free parameter) into predictions ``(m, n)`` for all ``n`` rows of all data sets, in
the data's units, already mapped (``relative_to = "lowest"``: minus the model's
value at the data set's lowest rate, as the rheometer study reads the layer,
docs/studies.md "What the rheometer reads").  A parameter set the model cannot
evaluate (no stable steady state, a run that stopped) is a row of NaN, and
:attr:`Model.failures` says why.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..case.specs import ExperimentSpec
from ..case.validation import Case
from .observables import length_factor
from .spec import DataSet, FitSpec


def experiment_of(case: Case) -> ExperimentSpec:
    """The case's ``[experiment]`` constants (its defaults where the case gives none)."""
    if case.experiment is not None:
        return case.experiment
    resolved = case.updated({"loading.omega": 1.0, "loading.schedule": None}).experiment
    assert resolved is not None  # a case driven by omega always has one
    return resolved


def grain_size_mm(case: Case) -> float:
    return 1e3 * experiment_of(case).grain_size


def unit_factor(d: DataSet, native_mm: bool) -> float:
    """The factor from the model's native value to the data's unit: a length the model gives in
    mm (``native_mm``) or in grain diameters; 1 for a dimensionless observable."""
    if d.table.unit == "1":
        return 1.0
    a = grain_size_mm(d.case)
    mm = 1.0 if native_mm else a
    return mm * length_factor(d.table.unit, a)


def relative(values: np.ndarray, d: DataSet) -> np.ndarray:
    """The mapping of a data set: its values minus the value at the reference row."""
    if d.reference is None:
        return values
    return values - values[..., d.reference : d.reference + 1]


class Model:
    """The common part: the data sets, the parameters' case changes, counters."""

    kind = "model"

    def __init__(self, spec: FitSpec):
        self.spec = spec
        self.datasets = spec.datasets
        self.parameters = spec.parameters
        #: parameter sets evaluated (each: every data set at every rate)
        self.evaluations = 0
        #: why parameter sets failed (a few examples, with the count)
        self.failures: dict[str, int] = {}
        self.offsets = np.cumsum([0, *(len(d.table) for d in spec.datasets)])

    @property
    def rows(self) -> int:
        return int(self.offsets[-1])

    def changes(self, v: Sequence[float] | np.ndarray, d: DataSet) -> dict[str, float]:
        """The case keys a parameter set changes in data set ``d``."""
        return {p.key: float(x) for p, x in zip(self.parameters, v) if p.applies_to(d.name)}

    def fail(self, reason: str) -> None:
        self.failures[reason] = self.failures.get(reason, 0) + 1

    def predict(self, V: np.ndarray) -> np.ndarray:
        """Predictions ``(m, rows)`` for the parameter sets ``V`` ``(m, k)``."""
        raise NotImplementedError

    def curve(self, v: Sequence[float] | np.ndarray, index: int, x: np.ndarray) -> np.ndarray | None:
        """The model at the control values ``x`` of data set ``index`` (for the figure), or None
        if the model has no cheap curve (the layer: its points are its runs)."""
        return None

    def counters(self) -> dict[str, Any]:
        return {"evaluations": self.evaluations}
