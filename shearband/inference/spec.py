"""The fit file: what is fitted to what, read and checked before anything runs.

A fit file is TOML with four sections (docs/fitting.md, "The fit file")::

    [model]
    kind = "homogeneous"              # or "layer"
    case = "rheometer_sand.toml"      # the base case: every other key at its value
    height = "band"                   # homogeneous thickness_change: "band", "layer" or mm

    [[data]]
    file = "sand_off.csv"             # CSV or netCDF, relative to the fit file
    name = "off"                      # default: the file's stem
    observable = "thickness_change"   # default: the file's one observable column
    relative_to = "lowest"            # or "none"
    set = { "tapping.preset" = "off" }

    [parameters]
    "material.xi0" = { start = 1.0, bounds = [0.5, 3.0] }
    "tapping.theta" = { start = 0.17, bounds = [0.1, 0.29], data = ["on"], prior = { normal = [0.18, 0.02] } }

    [method]
    name = "least_squares"            # or "mcmc" (homogeneous model; the [fit] extra)

Every problem is one :class:`~shearband.errors.InputError` naming the fit file
(or the data file) and the key (or row and column); case keys are checked by the
case's own validation (:meth:`shearband.case.validation.Case.updated`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..case.messages import clean_name, describe, is_bool, show, suggest
from ..case.reading import read_toml
from ..case.schema import MATERIAL_KEYS, SCHEMA, TAPPING_KEYS
from ..case.validation import Case, load_case
from ..errors import InputError
from .data import DataTable, read_data
from .observables import OBSERVABLES
from .parameters import FreeParameter, Prior

MODELS = ("homogeneous", "layer")
METHODS = ("least_squares", "mcmc")
RELATIVE = ("lowest", "none")
#: Sections whose numeric keys may be free in the layer model (numerics and output do not
#: describe the material or the experiment; the rate is the data's control).
LAYER_SECTIONS = ("material", "tapping", "layer", "loading", "experiment", "initial", "transport")
#: Keys that are never free: the control variable.
NOT_FREE = ("loading.q", "loading.omega")
#: The keys each section of a fit file takes.
KEYS: dict[str, tuple[str, ...]] = {
    "model": ("kind", "case", "height"),
    "data": ("file", "name", "observable", "relative_to", "set", "units", "columns"),
    "parameter": ("start", "bounds", "scale", "prior", "data"),
    "method": (
        "name",
        "max_iterations",
        "tolerance",
        "diff_step",
        "walkers",
        "steps",
        "burn",
        "thin",
        "seed",
        "max_rhat",
        "min_ess",
        "moves",
        "starts",
    ),
}
#: The defaults of [method] (diff_step: per model).
METHOD_DEFAULTS: dict[str, Any] = {
    "name": "least_squares",
    "max_iterations": 200,
    "walkers": 32,
    "steps": 2000,
    "burn": None,
    "thin": 1,
    "seed": 0,
    "max_rhat": 1.01,
    "min_ess": 400,
    "moves": "de",
    "starts": 1,
}
#: The finite-difference step in internal coordinates (a fraction of the bounds' span): the
#: homogeneous steady state is solved to a few ulps; a layer's settled values carry the
#: settling tolerance (1e-3 per unit strain), so its Jacobian needs a step far above it.
DIFF_STEP = {"homogeneous": 1e-6, "layer": 0.02}
#: least squares' ftol, xtol and gtol: the layer's settled values resolve steps of about 1e-4
#: of a parameter's span (a smaller tolerance spends runs on steps below what they resolve).
TOLERANCE = {"homogeneous": 1e-8, "layer": 1e-4}


@dataclass(frozen=True)
class Method:
    """``[method]`` resolved (docs/fitting.md, "The methods")."""

    name: str
    max_iterations: int
    tolerance: float
    diff_step: float
    walkers: int
    steps: int
    burn: int
    thin: int
    seed: int
    max_rhat: float
    min_ess: float
    moves: str = "de"
    starts: int = 1


@dataclass(frozen=True)
class DataSet:
    """One data set: its table, its case (the base case with ``set``), its rates and mapping."""

    name: str
    table: DataTable
    case: Case
    changes: dict[str, Any]
    relative_to: str
    #: q_b of each row (1/tau)
    q: np.ndarray
    #: the row the others are relative to (None: absolute)
    reference: int | None

    @property
    def counted(self) -> np.ndarray:
        """Rows that enter the chi-square (the reference row's residual is 0 by construction)."""
        keep = np.ones(len(self.table), bool)
        if self.reference is not None:
            keep[self.table.x == self.table.x[self.reference]] = False
        return keep


@dataclass(frozen=True)
class FitSpec:
    """A validated fit file."""

    source: str
    model: str
    case: Case
    height: str | float
    datasets: tuple[DataSet, ...]
    parameters: tuple[FreeParameter, ...]
    method: Method
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def points(self) -> int:
        """Data points that enter the chi-square."""
        return int(sum(d.counted.sum() for d in self.datasets))

    @property
    def dof(self) -> int:
        return self.points - len(self.parameters)


def _check_keys(table: Any, allowed: tuple[str, ...], where: str, source: str) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise InputError(f"must be a table, got {describe(table)}", key=where, source=source)
    for key in table:
        if key not in allowed:
            near = suggest(str(key), list(allowed))
            raise InputError(
                f"unknown key (known: {', '.join(allowed)})" + (f"; did you mean {near!r}?" if near else ""),
                key=f"{where}.{clean_name(key)}",
                source=source,
            )
    return dict(table)


def _number(value: Any, key: str, source: str, *, integer: bool = False, positive: bool = False) -> float:
    ok = not is_bool(value) and isinstance(value, int if integer else (int, float))
    if not ok or (not integer and not math.isfinite(float(value))):
        kind = "an integer" if integer else "a finite number"
        raise InputError(f"must be {kind}, got {describe(value)}", key=key, source=source)
    if positive and not value > 0:
        raise InputError(f"must be > 0, got {show(value)}", key=key, source=source)
    return value


def _method(raw: Any, model: str, source: str) -> Method:
    given = _check_keys(raw if raw is not None else {}, KEYS["method"], "method", source)
    values = {**METHOD_DEFAULTS, "diff_step": DIFF_STEP[model], "tolerance": TOLERANCE[model], **given}
    name = values["name"]
    if name not in METHODS:
        raise InputError(f"must be one of {', '.join(METHODS)}, got {show(name)}", key="method.name", source=source)
    if name == "mcmc" and model != "homogeneous":
        raise InputError(
            "mcmc samples the homogeneous model only (a layer fit takes least_squares)",
            key="method.name",
            source=source,
        )
    for key in ("max_iterations", "walkers", "steps", "thin", "min_ess", "starts"):
        _number(values[key], f"method.{key}", source, integer=key != "min_ess", positive=True)
    _number(values["seed"], "method.seed", source, integer=True)
    if values["seed"] < 0:
        raise InputError(f"must be >= 0, got {values['seed']}", key="method.seed", source=source)
    for key in ("tolerance", "diff_step"):
        _number(values[key], f"method.{key}", source, positive=True)
    if not values["diff_step"] < 0.5:
        raise InputError(
            f"must be < 0.5 (of the bounds' span), got {show(values['diff_step'])}",
            key="method.diff_step",
            source=source,
        )
    _number(values["max_rhat"], "method.max_rhat", source)
    if not values["max_rhat"] > 1.0:
        raise InputError(f"must be > 1, got {show(values['max_rhat'])}", key="method.max_rhat", source=source)
    if values["moves"] not in ("de", "stretch"):
        raise InputError(f"must be 'de' or 'stretch', got {show(values['moves'])}", key="method.moves", source=source)
    burn = values["burn"] if values["burn"] is not None else values["steps"] // 4
    _number(burn, "method.burn", source, integer=True)
    if not 0 <= burn < values["steps"]:
        raise InputError(f"must lie in [0, steps = {values['steps']}), got {burn}", key="method.burn", source=source)
    return Method(
        name=name,
        max_iterations=int(values["max_iterations"]),
        tolerance=float(values["tolerance"]),
        diff_step=float(values["diff_step"]),
        walkers=int(values["walkers"]),
        steps=int(values["steps"]),
        burn=int(burn),
        thin=int(values["thin"]),
        seed=int(values["seed"]),
        max_rhat=float(values["max_rhat"]),
        min_ess=float(values["min_ess"]),
        moves=str(values["moves"]),
        starts=int(values["starts"]),
    )


def _free_key(key: str, model: str, where: str, source: str) -> None:
    section, dot, name = key.partition(".")
    field_ = SCHEMA.get(section, {}).get(name) if dot else None
    if field_ is None or key in NOT_FREE or section not in LAYER_SECTIONS or field_.kind != "float":
        if key in NOT_FREE:
            why = "is the data's control variable, not a parameter"
        else:
            why = "is not a numeric case key (e.g. material.xi0, tapping.theta; see shearband keys)"
        raise InputError(why, key=where, source=source)
    if model == "homogeneous" and not (
        (section == "material" and name in MATERIAL_KEYS) or (section == "tapping" and name in TAPPING_KEYS)
    ):
        raise InputError(
            "does not enter the homogeneous model (its parameters are material.* and tapping.rho, tapping.theta)",
            key=where,
            source=source,
        )


def _prior(raw: Any, key: str, source: str) -> Prior | None:
    if raw is None:
        return None
    if not isinstance(raw, Mapping) or len(raw) != 1 or next(iter(raw)) not in ("normal", "lognormal"):
        raise InputError(
            "must be { normal = [mu, sigma] } or { lognormal = [mu, sigma] } (mu, sigma of ln v)",
            key=key,
            source=source,
        )
    kind, pair = next(iter(raw.items()))
    if not isinstance(pair, list) or len(pair) != 2:
        raise InputError(f"{kind} takes [mu, sigma], got {describe(pair)}", key=f"{key}.{kind}", source=source)
    mu = _number(pair[0], f"{key}.{kind}", source)
    sigma = _number(pair[1], f"{key}.{kind}", source, positive=True)
    return Prior(kind, float(mu), float(sigma))


def _parameter(key: str, raw: Any, model: str, names: tuple[str, ...], source: str) -> FreeParameter:
    where = f'parameters."{clean_name(key)}"'
    _free_key(str(key), model, where, source)
    given = _check_keys(raw, KEYS["parameter"], where, source)
    for required in ("start", "bounds"):
        if required not in given:
            raise InputError("is required", key=f"{where}.{required}", source=source)
    start = float(_number(given["start"], f"{where}.start", source))
    bounds = given["bounds"]
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise InputError(f"must be [low, high], got {describe(bounds)}", key=f"{where}.bounds", source=source)
    low, high = (float(_number(b, f"{where}.bounds", source)) for b in bounds)
    if not low < high:
        raise InputError(f"must have low < high, got [{show(low)}, {show(high)}]", key=f"{where}.bounds", source=source)
    if not low <= start <= high:
        raise InputError(
            f"must lie within bounds [{show(low)}, {show(high)}], got {show(start)}",
            key=f"{where}.start",
            source=source,
        )
    scale = given.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise InputError(f"must be 'linear' or 'log', got {show(scale)}", key=f"{where}.scale", source=source)
    if scale == "log" and not low > 0.0:
        raise InputError(f"a log scale needs low > 0, got {show(low)}", key=f"{where}.bounds", source=source)
    data = given.get("data", [])
    if not isinstance(data, list) or not all(isinstance(d, str) for d in data):
        raise InputError(f"must be a list of data set names, got {describe(data)}", key=f"{where}.data", source=source)
    for d in data:
        if d not in names:
            raise InputError(
                f"no data set {show(d)} (the data sets: {', '.join(names)})", key=f"{where}.data", source=source
            )
    prior = _prior(given.get("prior"), f"{where}.prior", source)
    if prior is not None and prior.kind == "lognormal" and not low > 0.0:
        raise InputError(f"a lognormal prior needs low > 0, got {show(low)}", key=f"{where}.bounds", source=source)
    return FreeParameter(str(key), start, low, high, scale, prior, tuple(data))


def _rates(case: Case, table: DataTable) -> np.ndarray:
    """q_b of each row through the case's own conversion (omega by ``[experiment]``), checked
    as the case checks a rate."""
    key = "loading.omega" if table.control == "omega" else "loading.q"
    q = np.empty(len(table))
    for i, x in enumerate(table.x):
        try:
            q[i] = case.updated({key: float(x), "loading.schedule": None}).loading.q
        except InputError as err:
            raise InputError(
                f"{table.rows[i]}, column {table.control}: {err.message}",
                source=table.path,
            ) from None
    return q


def _dataset(index: int, raw: Any, base: Path, case: Case, model: str, source: str) -> DataSet:
    where = f"data[{index}]"
    given = _check_keys(raw, KEYS["data"], where, source)
    if "file" not in given or not isinstance(given["file"], str) or not given["file"]:
        raise InputError("is required: the data file (CSV or netCDF)", key=f"{where}.file", source=source)
    path = Path(given["file"])
    path = path if path.is_absolute() else base / path
    if not path.is_file():
        raise InputError(f"no such data file: {path}", key=f"{where}.file", source=source)
    name = given.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise InputError(f"must be a non-empty string, got {describe(name)}", key=f"{where}.name", source=source)
    observable = given.get("observable")
    if observable is not None and observable not in OBSERVABLES:
        near = suggest(str(observable), list(OBSERVABLES))
        raise InputError(
            f"unknown observable {show(observable)} (known: {', '.join(OBSERVABLES)})"
            + (f"; did you mean {near!r}?" if near else ""),
            key=f"{where}.observable",
            source=source,
        )
    for key in ("units", "columns", "set"):
        value = given.get(key, {})
        if not isinstance(value, Mapping):
            raise InputError(f"must be a table, got {describe(value)}", key=f"{where}.{key}", source=source)
        if key != "set" and not all(isinstance(v, str) for v in value.values()):
            raise InputError("must map names to strings", key=f"{where}.{key}", source=source)
    table = read_data(path, observable, given.get("units"), given.get("columns"))
    if model not in OBSERVABLES[table.observable].models:
        raise InputError(
            f"{table.observable} is predicted by the {' and '.join(OBSERVABLES[table.observable].models)} model "
            f"only (the homogeneous theory has no band)",
            key=f"{where}.observable",
            source=source,
        )
    relative = given.get("relative_to", "none")
    if relative not in RELATIVE:
        raise InputError(
            f"must be one of {', '.join(RELATIVE)}, got {show(relative)}", key=f"{where}.relative_to", source=source
        )
    changes = dict(given.get("set", {}))
    for key in changes:
        if key in NOT_FREE:
            raise InputError(
                "is the data's control variable: the data give it", key=f"{where}.set.{key}", source=source
            )
    try:
        data_case = case.updated(changes) if changes else case
    except InputError as err:
        raise InputError(err.message, key=f"{where}.set.{err.key}", source=source) from None
    q = _rates(data_case, table)
    reference = int(np.argmin(table.x)) if relative == "lowest" else None
    return DataSet(name, table, data_case, changes, relative, q, reference)


def _check_ranges(parameter: FreeParameter, datasets: tuple[DataSet, ...], source: str) -> None:
    """Each bound and the start, set in each data set's case, must be a valid case (the documented ranges)."""
    where = f'parameters."{clean_name(parameter.key)}"'
    for d in datasets:
        if not parameter.applies_to(d.name):
            continue
        for label, value in (("bounds", parameter.low), ("bounds", parameter.high), ("start", parameter.start)):
            try:
                d.case.updated({parameter.key: value})
            except InputError as err:
                raise InputError(
                    f"{show(value)} is outside what {parameter.key} accepts: {err.message}",
                    key=f"{where}.{label}",
                    source=source,
                ) from None


def load_fit(path: str | Path) -> FitSpec:
    """Read and validate a fit file and its data; raises :class:`InputError` (nothing written)."""
    source = str(path)
    data = read_toml(path)
    for section in data:
        if section not in ("model", "data", "parameters", "method"):
            near = suggest(str(section), ["model", "data", "parameters", "method"])
            raise InputError(
                "unknown section (known: model, data, parameters, method)"
                + (f"; did you mean {near!r}?" if near else ""),
                key=clean_name(section),
                source=source,
            )
    model_raw = _check_keys(data.get("model", {}), KEYS["model"], "model", source)
    kind = model_raw.get("kind", "homogeneous")
    if kind not in MODELS:
        raise InputError(f"must be one of {', '.join(MODELS)}, got {show(kind)}", key="model.kind", source=source)
    if "case" not in model_raw or not isinstance(model_raw["case"], str):
        raise InputError("is required: the base case file (TOML)", key="model.case", source=source)
    base = Path(source).parent
    case_path = Path(model_raw["case"])
    case_path = case_path if case_path.is_absolute() else base / case_path
    case = load_case(case_path)
    if case.schedule is not None and len(case.schedule.segments) > 1:
        raise InputError(
            "the base case has a rate or tapping schedule: a fit's point is one steady rate",
            key="model.case",
            source=source,
        )
    height = model_raw.get("height", "band")
    if not (height in ("band", "layer") or (not is_bool(height) and isinstance(height, (int, float)) and height > 0)):
        raise InputError(
            "must be 'band' (experiment.band_height), 'layer' (layer.width grains) or a height in mm, "
            f"got {show(height)}",
            key="model.height",
            source=source,
        )
    raw_data = data.get("data")
    if not isinstance(raw_data, list) or not raw_data:
        raise InputError("is required: one [[data]] table per data set", key="data", source=source)
    datasets = tuple(_dataset(i, d, base, case, kind, source) for i, d in enumerate(raw_data))
    names = tuple(d.name for d in datasets)
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise InputError(f"two data sets are named {show(twice)}: give each a name", key="data", source=source)
    raw_parameters = data.get("parameters")
    if not isinstance(raw_parameters, Mapping) or not raw_parameters:
        raise InputError(
            'is required: at least one free parameter, e.g. "material.xi0" = { start = 1.0, bounds = [0.5, 3.0] }',
            key="parameters",
            source=source,
        )
    parameters = tuple(_parameter(k, v, kind, names, source) for k, v in raw_parameters.items())
    for p in parameters:
        _check_ranges(p, datasets, source)
    method = _method(data.get("method"), kind, source)
    spec = FitSpec(source, kind, case, height, datasets, parameters, method, raw=data)
    if spec.points < len(parameters) or spec.points == 0:
        counts = ", ".join(f"{d.table.path}: {int(d.counted.sum())}" for d in datasets)
        raise InputError(
            f"{spec.points} data points enter the fit ({counts}"
            f"; a relative data set's reference row counts none) for {len(parameters)} free parameters: "
            "give at least as many points as parameters",
            key="data",
            source=source,
        )
    if method.name == "mcmc":
        try:
            import emcee  # noqa: F401
        except ImportError:
            raise InputError(
                "mcmc needs emcee, the [fit] extra: pip install 'shearband[fit]'", key="method.name", source=source
            ) from None
        if method.walkers < 2 * len(parameters):
            raise InputError(
                f"must be at least twice the free parameters ({2 * len(parameters)}), got {method.walkers}",
                key="method.walkers",
                source=source,
            )
    return spec
