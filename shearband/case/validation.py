"""Case files: read, validate and resolve a run's settings into a :class:`Case`.

A case is a TOML file with the sections ``[material]``, ``[tapping]``,
``[layer]``, ``[loading]`` (required: ``strain`` and ``q`` or ``omega``),
``[experiment]``, ``[initial]``, ``[transport]``, ``[numerics]`` and
``[output]``; the keys, defaults and ranges are in
:mod:`shearband.case.schema`.  Everything is checked before anything runs:
each problem is one :class:`~shearband.errors.InputError` whose text is
``"<file>: <section>.<key>: <what is wrong>"``.

``--set section.key=VALUE`` overrides (:func:`parse_override`) are applied
before validation; a problem in an overridden value names ``--set`` as its
source.  A file with a ``[sweep]`` section (dotted keys mapped to lists of
values) is a parameter sweep: :func:`shearband.sweep.plan.load_sweep_plan` expands it into validated
cases, :func:`load_case` refuses it.

Setting ``loading.q`` (by ``--set``, :meth:`Case.updated` or a sweep) drops a
``loading.omega`` and the ``[experiment]`` section, and setting
``loading.omega`` drops ``loading.q``: the two are alternatives, so the new
one replaces the old.  Both written in the same file is an error.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import CrossKeyError, InputError, ParameterError
from ..model.overburden import MAX_OVERBURDEN
from ..model.schedule import Schedule
from ..physics.params import Parameters, make_parameters
from ..solvers import registry
from .limits import check_duration, check_rigid, check_size, check_steps, frame_count
from .messages import clean_name, describe, show
from .reading import (
    SET_SOURCE,
    apply_changes,
    locate,
    overridden,
    parse_override,
    read_toml,
)
from .schedule import build_schedule, schedule_raw
from .schema import (
    DEFAULT_STEPPER,
    KNOWN_STEPPERS,
    MATERIAL_KEYS,
    MAX_FRAMES,
    MIN_RATE,
    REQUIRED,
    SCHEMA,
    TAPPING_KEYS,
    unknown_key_message,
    unknown_section_message,
)
from .specs import (
    ExperimentSpec,
    InitialSpec,
    LayerSpec,
    LoadingSpec,
    NumericsSpec,
    OutputSpec,
    TransportSpec,
)

__all__ = [
    "KNOWN_STEPPERS",
    "LayerSpec",
    "LoadingSpec",
    "ExperimentSpec",
    "InitialSpec",
    "TransportSpec",
    "NumericsSpec",
    "OutputSpec",
    "Case",
    "load_case",
    "case_from_dict",
    "parse_override",
    "apply_changes",
]


@dataclass(frozen=True)
class Case:
    """A validated, fully resolved case.

    ``raw`` is the resolved case as a plain JSON-ready dict (defaults filled
    in, ``loading.q`` resolved, material and tapping values resolved, plus
    ``loading.q_source`` and, with omega, ``experiment.tau``).  ``data`` is
    the input as given (after overrides), which :meth:`updated` edits.
    """

    params: Parameters
    layer: LayerSpec
    loading: LoadingSpec
    initial: InitialSpec
    transport: TransportSpec
    numerics: NumericsSpec
    output: OutputSpec
    source: str
    raw: dict = field(compare=False, repr=False)
    experiment: ExperimentSpec | None = None
    data: dict = field(default_factory=dict, compare=False, repr=False)
    #: the run's segments (rate and tapping schedules; one segment without them)
    schedule: Schedule | None = None

    @property
    def is_uniform(self) -> bool:
        """No seed and no noise: the initial layer is uniform."""
        return self.initial.perturbation == 0.0 and self.initial.noise == 0.0

    @property
    def effective_cells(self) -> int:
        """Cells actually integrated: 1 for a uniform unresolved layer, else N."""
        uniform = self.is_uniform and not self.layer.resolve and self.layer.overburden == 0.0
        return 1 if uniform else self.layer.cells

    @property
    def q_source(self) -> str:
        """``"q"`` if q_b was given, ``"omega"`` if converted from omega."""
        return self.loading.q_source

    @property
    def tau(self) -> float | None:
        """The experiment's time unit (s) when q came from omega, else None."""
        return self.experiment.tau if self.experiment is not None else None

    def fingerprint(self) -> str:
        """sha256 (hex) of the canonical JSON of :attr:`raw`.

        The checkpoint intervals and the wall-time limit are left out: they
        change when the run is saved or stopped, not what it computes, so a
        resume may change them.
        """
        raw = copy.deepcopy(self.raw)
        for key in ("checkpoint_every", "checkpoint_wall"):
            raw.get("output", {}).pop(key, None)
        raw.get("numerics", {}).pop("max_wall", None)
        text = json.dumps(raw, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def updated(self, changes: Mapping[str, Any]) -> Case:
        """A re-validated copy with dotted keys changed (None removes a key)."""
        data = apply_changes(self.data, changes)
        try:
            return validate(data, self.source)
        except InputError as err:
            raise locate(err, self.source, frozenset(changes), f"{self.source} (updated)") from None


def load_case(path: str | Path, overrides: Iterable[str] = ()) -> Case:
    """Read, override (``--set`` strings) and validate the case file ``path``."""
    source = str(path)
    data, changed = overridden(read_toml(path), overrides)
    if "sweep" in data:
        raise locate(
            InputError("this case defines a [sweep]: use `shearband sweep` to run it", key="sweep"),
            source,
            changed,
            SET_SOURCE,
        )
    try:
        return validate(data, source)
    except InputError as err:
        raise locate(err, source, changed, SET_SOURCE) from None


def case_from_dict(data: Mapping, source: str = "<dict>") -> Case:
    """Validate a case given as a dict of sections (as parsed from TOML)."""
    if isinstance(data, Mapping) and "sweep" in data:
        raise InputError(
            "this case defines a [sweep]; expand it with shearband.sweep.plan.load_sweep_plan",
            key="sweep",
            source=source,
        )
    try:
        return validate(data, source)
    except InputError as err:
        raise locate(err, source, frozenset(), source) from None


# --------------------------------------------------------------------------- validation


def _sections(data: Any) -> dict[str, dict[str, Any]]:
    """Structure check: known sections holding tables of known keys."""
    if not isinstance(data, Mapping):
        raise InputError(f"a case must be a table of sections, got {describe(data)}")
    for name, table in data.items():
        if name == "sweep":
            raise InputError("a [sweep] is not allowed here", key="sweep")
        if name not in SCHEMA:
            raise InputError(unknown_section_message(name), key=clean_name(name))
        if not isinstance(table, Mapping):
            raise InputError(f"must be a section [{name}], got {describe(table)}", key=name)
        for key in table:
            if key not in SCHEMA[name]:
                raise InputError(unknown_key_message(name, key), key=f"{name}.{clean_name(key)}")
    if "loading" not in data:
        raise InputError("missing required section [loading] (it needs strain and q or omega)", key="loading")
    values: dict[str, dict[str, Any]] = {}
    for name, fields in SCHEMA.items():
        given = data.get(name, {})
        values[name] = {}
        for key, spec in fields.items():
            dotted = f"{name}.{key}"
            if key in given:
                value = spec.coerce(given[key], dotted)
                spec.check_range(value, dotted)
            elif spec.default is REQUIRED:
                raise InputError("missing required key", key=dotted)
            else:
                value = spec.default
            values[name][key] = value
    return values


def _parameters(values: dict[str, dict[str, Any]]) -> Parameters:
    overrides = {k: values["material"][k] for k in MATERIAL_KEYS if values["material"][k] is not None}
    overrides.update({k: values["tapping"][k] for k in TAPPING_KEYS if values["tapping"][k] is not None})
    material, tapping = values["material"]["preset"], values["tapping"]["preset"]
    try:
        return make_parameters(material, tapping, overrides)
    except ParameterError as err:
        name = err.key or ""
        if name in ("material", "tapping"):
            key = f"{name}.preset"
        elif name in TAPPING_KEYS:
            key = f"tapping.{name}"
        else:
            key = f"material.{name}"
        if name in overrides and not _valid_alone(material, tapping, name, overrides[name]):
            raise ParameterError(err.message, key=key) from None
        # a rule between parameters (theta < chihat0, ...): it reads every one of them
        raise CrossKeyError(err.message, key=key, involved=(key, "material", "tapping")) from None


def _valid_alone(material: str, tapping: str, name: str, value: Any) -> bool:
    """Whether the presets with only ``name = value`` changed are valid parameters."""
    try:
        make_parameters(material, tapping, {name: value})
    except ParameterError:
        return False
    return True


def _loading(
    values: dict[str, dict[str, Any]], given: Mapping, params: Parameters
) -> tuple[LoadingSpec, ExperimentSpec | None]:
    lv = values["loading"]
    q, omega = lv["q"], lv["omega"]
    experiment_given = dict(given.get("experiment", {}))
    if q is not None and omega is not None:
        raise InputError("give either loading.q or loading.omega, not both", key="loading.q")
    if q is None and omega is None:
        raise InputError(
            "missing: give loading.q (nominal rate q_b) or loading.omega (rotation rate, rad/s)", key="loading.q"
        )
    experiment = None
    if omega is None:
        converting = [k for k in experiment_given if k in OMEGA_ONLY or "gravity" not in experiment_given]
        if converting:
            raise InputError(
                "[experiment] keys only apply with loading.omega (they convert a "
                "rotation rate to q) or experiment.gravity; remove them or give omega instead of q",
                key=f"experiment.{converting[0]}",
            )
        if experiment_given:  # the grains' weight: G from experiment.gravity
            experiment = ExperimentSpec(**values["experiment"])
        if not q < params.q0:
            raise CrossKeyError(
                f"must be < q0 = {params.q0:g}, got {show(q)}",
                key="loading.q",
                involved=("loading.q", "material.q0", "material.preset"),
            )
        source = "q"
    else:
        experiment = ExperimentSpec(**values["experiment"])
        q = experiment.q_from_omega(omega)
        if not MIN_RATE <= q < params.q0:
            if q >= params.q0:
                bound = f"must be < q0 = {params.q0:g} (material.q0: at and above it eq:vft has no chihat)"
            else:
                bound = (
                    f"must be >= {MIN_RATE:g} (slower, t = strain/q_b outgrows the steps the clock "
                    "resolves in double precision)"
                )
            raise CrossKeyError(
                f"gives q = tau*cell_radius*omega/band_height = {q:.4g} (tau = {experiment.tau:.4g} s), which {bound}",
                key="loading.omega",
                involved=("loading.omega", "experiment", "material.q0", "material.preset"),
            )
        source = "omega"
    loading = LoadingSpec(
        q=q, mode=lv["mode"], mu=lv["mu"], s_initial=lv["s_initial"], strain=lv["strain"], omega=omega, q_source=source
    )
    return loading, experiment


#: The [experiment] keys that only convert a rotation rate (refused with loading.q).
OMEGA_ONLY = ("cell_radius", "band_height")


def _overburden(layer: LayerSpec, given: Mapping, experiment: ExperimentSpec | None) -> LayerSpec:
    """The layer with its overburden ``G`` resolved: ``layer.overburden``, or
    ``phi rho_G g L a / p`` from ``experiment.gravity`` (refused together), else 0."""
    experiment_given = given.get("experiment", {})
    if "packing_fraction" in experiment_given and "gravity" not in experiment_given:
        raise InputError(
            "only applies with experiment.gravity (the weight of the grains)", key="experiment.packing_fraction"
        )
    if experiment is None or experiment.gravity is None:
        return replace(layer, overburden=layer.overburden or 0.0)
    if layer.overburden is not None:
        raise CrossKeyError(
            "give either layer.overburden or experiment.gravity, not both",
            key="layer.overburden",
            involved=("layer.overburden", "experiment.gravity"),
        )
    g = experiment.overburden(layer.width)
    if not g <= MAX_OVERBURDEN:
        raise CrossKeyError(
            f"gives the overburden G = packing_fraction*grain_density*gravity*layer.width*"
            f"grain_size/pressure = {g:.4g}, more than {MAX_OVERBURDEN:g}",
            key="experiment.gravity",
            involved=("experiment", "layer.width"),
        )
    return replace(layer, overburden=g)


def _initial(values: dict[str, dict[str, Any]], layer: LayerSpec) -> InitialSpec:
    initial = InitialSpec(**values["initial"])
    if not initial.chi + initial.perturbation < 1.0:
        raise CrossKeyError(
            f"chi + perturbation = {initial.chi + initial.perturbation:g} must be < 1",
            key="initial.perturbation",
            involved=("initial.chi", "initial.perturbation"),
        )
    if not initial.chi + initial.perturbation + initial.noise < 1.0:
        raise CrossKeyError(
            f"chi + perturbation + noise = {initial.chi + initial.perturbation + initial.noise:g} must be < 1",
            key="initial.noise",
            involved=("initial.chi", "initial.perturbation", "initial.noise"),
        )
    if not initial.center <= layer.width:
        raise CrossKeyError(
            f"must lie in the layer, 0 <= center <= layer.width = {layer.width:g}, got {show(initial.center)}",
            key="initial.center",
            involved=("initial.center", "layer.width"),
        )
    return initial


def _numerics(values: dict[str, dict[str, Any]], loading: LoadingSpec) -> NumericsSpec:
    nv = dict(values["numerics"])
    nv.pop("stop_when_steady", None)  # resolved into the case's schedule
    backend, stepper = nv["backend"], nv["stepper"]
    if stepper is not None and stepper not in registry.steppers(backend):
        raise InputError(
            f"the {backend} backend supports stepper = "
            f"{', '.join(repr(s) for s in registry.steppers(backend))}, "
            f"got {show(stepper)}",
            key="numerics.stepper",
        )
    nv["stepper"] = stepper or DEFAULT_STEPPER[backend]
    scheme = registry.entry(backend, nv["stepper"])
    missing = scheme.missing()
    if missing is not None:  # the backend's (all its steppers need it) or the stepper's own
        whole = registry.entry(backend, DEFAULT_STEPPER[backend]).requires == scheme.requires
        who = f"the {backend} backend" if whole else f"stepper {scheme.name!r}"
        raise InputError(f"{who} needs {missing}", key="numerics.backend" if whole else "numerics.stepper")
    if loading.mode not in scheme.loadings:
        others = [s for s in registry.steppers(backend) if loading.mode in registry.entry(backend, s).loadings]
        raise CrossKeyError(
            f"stepper {scheme.name!r} does not support loading.mode = {loading.mode!r} (use {' or '.join(others[:2])})",
            key="numerics.stepper",
            involved=("numerics.stepper", "numerics.backend", "loading.mode"),
        )
    if not scheme.fixed_step and nv["dt"] is not None:
        raise CrossKeyError(
            f"stepper {scheme.name!r} chooses its own steps: a fixed numerics.dt does not apply "
            "(use numerics.dt_initial, or another stepper)",
            key="numerics.dt",
            involved=("numerics.dt", "numerics.stepper", "numerics.backend"),
        )
    if nv["dt"] is not None and nv["dt_initial"] is not None:
        raise CrossKeyError(
            "contradicts numerics.dt (a fixed step is not adapted): give only one",
            key="numerics.dt_initial",
            involved=("numerics.dt_initial", "numerics.dt"),
        )
    if nv["dt_max"] is not None and nv["dt_max"] < nv["dt_min"]:
        raise CrossKeyError(
            f"must be >= numerics.dt_min = {nv['dt_min']:g}, got {show(nv['dt_max'])}",
            key="numerics.dt_max",
            involved=("numerics.dt_max", "numerics.dt_min"),
        )
    if nv["dt_initial"] is not None:
        if nv["dt_initial"] < nv["dt_min"]:
            raise CrossKeyError(
                f"must be >= numerics.dt_min = {nv['dt_min']:g}, got {show(nv['dt_initial'])}",
                key="numerics.dt_initial",
                involved=("numerics.dt_initial", "numerics.dt_min"),
            )
        if nv["dt_max"] is not None and nv["dt_initial"] > nv["dt_max"]:
            raise CrossKeyError(
                f"must be <= numerics.dt_max = {nv['dt_max']:g}, got {show(nv['dt_initial'])}",
                key="numerics.dt_initial",
                involved=("numerics.dt_initial", "numerics.dt_max"),
            )
    return NumericsSpec(**nv)


def _output(values: dict[str, dict[str, Any]], loading: LoadingSpec) -> OutputSpec:
    ov = values["output"]
    every = ov["every"] if ov["every"] is not None else loading.strain / 50.0
    if every > loading.strain:
        raise CrossKeyError(
            f"must be <= loading.strain = {loading.strain:g}, got {show(every)}",
            key="output.every",
            involved=("output.every", "loading.strain"),
        )
    checkpoint_every = ov["checkpoint_every"] if ov["checkpoint_every"] is not None else every
    strains = tuple(sorted(set(ov["strains"])))
    if strains and strains[-1] > loading.strain:
        raise CrossKeyError(
            f"must be <= loading.strain = {loading.strain:g}, got {show(strains[-1])}",
            key="output.strains",
            involved=("output.strains", "loading.strain"),
        )
    frames = frame_count(loading.strain, every, len(strains))
    if frames > MAX_FRAMES:
        raise CrossKeyError(
            f"loading.strain / output.every = {loading.strain / every:.3g} frames is more than "
            f"a run may write ({MAX_FRAMES:.0e}); raise output.every",
            key="output.every",
            involved=("output.every", "loading.strain", "output.strains"),
        )
    return OutputSpec(
        every=every,
        checkpoint_every=checkpoint_every,
        checkpoint_wall=ov["checkpoint_wall"],
        strains=strains,
        vtk=ov["vtk"],
    )


def validate(data: Any, source: str = "<dict>") -> Case:
    """Check and resolve a case dict; raises InputError (source set by caller)."""
    values = _sections(data)
    params = _parameters(values)
    layer = LayerSpec(**values["layer"])
    loading, experiment = _loading(values, data, params)
    layer = _overburden(layer, data, experiment)
    initial = _initial(values, layer)
    transport = TransportSpec(**values["transport"])
    numerics = _numerics(values, loading)
    output = _output(values, loading)
    check_size(layer, output, loading)
    check_rigid(loading, params, layer, initial)
    schedule = build_schedule(values, loading, params, experiment)
    check_duration(schedule)
    check_steps(numerics, schedule)
    raw: dict[str, Any] = {
        "material": {
            "preset": params.material,
            **{k: getattr(params, k) for k in MATERIAL_KEYS},
            "misalignment": params.misalignment,
        },
        "tapping": {"preset": params.tapping, "rho": params.rho, "theta": params.theta},
        "layer": {k: v for k, v in asdict(layer).items() if k != "overburden" or v != 0.0},
        "loading": asdict(loading),
        "initial": asdict(initial),
        "transport": asdict(transport),
        "numerics": asdict(numerics),
        "output": {k: v for k, v in asdict(output).items() if k != "vtk" or not v},  # (the default: unsaid)
    }
    if experiment is not None:
        raw["experiment"] = {**asdict(experiment), "tau": experiment.tau}
    if (scheduled := schedule_raw(schedule)) is not None:
        raw["schedule"] = scheduled
    return Case(
        params=params,
        layer=layer,
        loading=loading,
        initial=initial,
        transport=transport,
        numerics=numerics,
        output=output,
        source=source,
        raw=raw,
        experiment=experiment,
        data=copy.deepcopy(dict(data)),
        schedule=schedule,
    )
