"""Schema of a case file: its sections, keys, types, defaults and ranges.

Each key of a case file is described by a :class:`Field`.  A field checks the
*type* of a value (:meth:`Field.coerce`: ints are fine where floats are
expected, booleans never count as numbers, lists and tables are not scalars,
``inf``/``nan`` are refused) and its *range* (:meth:`Field.check_range`).
Rules that involve more than one key (``q < q0``, ``center <= width``,
rigid loading of a too compact layer, ...) live in :mod:`shearband.case.validation`.

Every problem is raised as one :class:`~shearband.errors.InputError` whose key
is the dotted name ``section.key``; the caller adds the source (file or
``--set``).  Messages are always a single line.
"""

from __future__ import annotations

import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from ..model.kernel import AUTO_THREAD_CELLS
from ..model.layer import AUTO_THREADS, KERNELS
from ..model.loading import LOADINGS, ElasticLoading
from ..model.overburden import MAX_OVERBURDEN
from ..physics.params import MATERIALS, PARAMETER_NAMES, TAPPING
from ..solvers import registry
from ..solvers.settings import StepControl, Sweeps, Tolerances
from .messages import clean_name, describe, is_bool, show, suggest

#: Time steppers a case may name in ``numerics.stepper`` (any backend).
KNOWN_STEPPERS: tuple[str, ...] = registry.steppers()
#: Solver back ends (``numerics.backend``).
BACKENDS: tuple[str, ...] = registry.backends()
#: Loading modes (``loading.mode``).
MODES: tuple[str, ...] = tuple(LOADINGS)
#: Table I entries that ``[material]`` may override.
MATERIAL_KEYS: tuple[str, ...] = tuple(n for n in PARAMETER_NAMES if n not in ("rho", "theta"))
#: Table I entries that ``[tapping]`` may override.
TAPPING_KEYS: tuple[str, ...] = ("rho", "theta")
#: Most cells a layer may have (a run's arrays grow with N; beyond this they do not fit).
MAX_CELLS = 10**6
#: Most frames a run may write (the frame list and history are held in memory).
MAX_FRAMES = 10**5
#: Most cell values (frames x cells) a run may write to its frames.
MAX_OUTPUT_VALUES = 10**9
#: Most steps a fixed ``numerics.dt`` may imply (strain / q / dt).
MAX_STEPS = 10**7
#: Slowest nominal rate q_b (``loading.q``, or the q a ``loading.omega`` gives), in 1/tau.  Below it a
#: run's clock no longer resolves its steps: at q_b = 1e-30 the time t = strain/q_b reached 1.3e27
#: tau, where a step of 7e10 tau no longer advanced t; q_b = 1e-15 (t = 2e13 tau, strain 0.02)
#: still ran but took 31 000 steps through 959 stick-slip episodes, q_b = 1e-18 did not finish in
#: 300 s.  1e-12 (a wall turn in centuries, t = 1e12 tau at strain 1) runs in about 400 steps.
MIN_RATE = 1e-12
#: Longest run, in tau: the time t = strain/q_b at its end (through every segment of a schedule).
#: The clock is one double and resolves steps above about 2.2e-16 t (2e-3 tau here); runs were
#: measured to t = 2e13 (stick-slip at q_b = 1e-15) and 1e15 (steady flow at q_b = 1e-3), while
#: strain 1e300 at q_b = 1e-3 overflowed at its first step.
MAX_TIME = 1e13
#: What a rate below MIN_RATE is told.
RATE_HINT = (
    f"accepted: {MIN_RATE:g} <= q < q0; slower, t = strain/q_b outgrows the steps the clock "
    "resolves in double precision"
)
#: Largest initial stress s/p (the yield stress s0 is of order 1; far above it the rates overflow).
MAX_STRESS = 1e3
#: Shortest and longest length (layer width, seed width; diffusion length up to the longest), in
#: grain diameters: far beyond them the grid's dy^2, ell^2/dy^2 or the seed's w^2 over- or underflows.
MIN_LENGTH, MAX_LENGTH = 1e-6, 1e6
#: What a length out of range is told.
LENGTH_HINT = f"accepted: {MIN_LENGTH:g} to {MAX_LENGTH:g} grain diameters"
#: Deepest nesting of tables and arrays in a case file or --set value.
MAX_NESTING = 32
#: Largest case file read (bytes): a case is a few kB; anything larger is refused before parsing.
MAX_CASE_BYTES = 10**6
#: What ``numerics.kernel = "numpy"`` (an evaluation that no longer exists) is told.
KERNEL_HINT = (
    "the numpy evaluation was removed: the compiled kernel gives its numbers to rounding; "
    'drop the key or say "compiled"'
)
#: What a ``numerics.threads`` below 1 is told.
THREADS_HINT = f'"auto": one thread below {AUTO_THREAD_CELLS} cells, from there on the idle cores numba may use'
#: The stepper used when ``numerics.stepper`` is absent (per back end).
DEFAULT_STEPPER: dict[str, str] = {b: registry.default_stepper(b) for b in BACKENDS}


class _Required:
    """Marker default of a key that must be given."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Field:
    """One key of a section: its type, default and allowed range.

    ``kind`` is ``"float"``, ``"int"``, ``"bool"``, ``"str"``, ``"floats"``
    (a list of numbers, each checked like a ``"float"``) or ``"tables"`` (a
    list of tables: a schedule, see :mod:`shearband.case.schedule`).  ``default``
    is the value used when the key is absent: ``None`` means "no value" (the
    key is optional and resolved elsewhere), :data:`REQUIRED` that the key
    must be given.  ``gt``/``ge``/``lt``/``le`` are bounds; ``choices`` the
    allowed strings; ``units`` and ``doc`` what ``shearband keys`` says of the key.
    """

    kind: str
    default: Any = None
    choices: tuple[str, ...] = ()
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    #: said after a range error (the accepted range and why), if any
    hint: str = ""
    #: the unit of the value (CF/UDUNITS-style as :mod:`shearband.io.units`; "1": dimensionless,
    #: "": text or a choice), and what the key means, in a line (``shearband keys``, the JSON Schema)
    units: str = ""
    doc: str = ""

    def coerce(self, value: Any, key: str) -> Any:
        """``value`` checked for type (ints become floats for float keys)."""
        if self.kind == "tables":  # a list of tables (a schedule), checked entry by entry elsewhere
            if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
                raise InputError(f"must be a list of tables {{ strain = ..., ... }}, got {describe(value)}", key=key)
            return tuple(dict(v) for v in value)
        if self.kind == "floats":
            if not isinstance(value, list):
                raise InputError(f"must be a list of numbers, got {describe(value)}", key=key)
            item = Field("float", gt=self.gt, ge=self.ge, lt=self.lt, le=self.le)
            return tuple(item.coerce(v, key) for v in value)
        if isinstance(value, (list, Mapping)):
            raise InputError(f"must be a single value, got {describe(value)}", key=key)
        if self.kind == "float":
            if is_bool(value) or not isinstance(value, numbers.Real):
                raise InputError(f"must be a number, got {describe(value)}", key=key)
            try:
                number = float(value)
            except OverflowError:
                number = math.inf
            if not math.isfinite(number):
                raise InputError(f"must be a finite number, got {show(value)}", key=key)
            return number
        if self.kind == "int":
            if isinstance(value, str) and value in self.choices:  # a named value beside the integers
                return value
            if is_bool(value) or not isinstance(value, numbers.Integral):
                named = "".join(f"{c!r} or " for c in self.choices)
                raise InputError(f"must be {named}an integer, got {describe(value)}", key=key)
            return int(value)
        if self.kind == "bool":
            if not is_bool(value):
                raise InputError(f"must be true or false, got {describe(value)}", key=key)
            return bool(value)
        if not isinstance(value, str):
            raise InputError(f"must be a string, got {describe(value)}", key=key)
        if self.choices and value not in self.choices:
            options = ", ".join(repr(c) for c in self.choices)
            near = suggest(value, self.choices)
            hint = f" ({self.hint})" if self.hint else f" (did you mean {near!r}?)" if near else ""
            raise InputError(f"must be one of {options}, got {show(value)}{hint}", key=key)
        return value

    def check_range(self, value: Any, key: str) -> None:
        """Raise if a (coerced, not None) numeric ``value`` is out of range."""
        if value is None or self.kind not in ("float", "int", "floats") or isinstance(value, str):
            return
        if self.kind == "floats":
            for v in value:
                Field("float", gt=self.gt, ge=self.ge, lt=self.lt, le=self.le).check_range(v, key)
            return
        for bound, ok, sign in (
            (self.gt, lambda v, b: v > b, ">"),
            (self.ge, lambda v, b: v >= b, ">="),
            (self.lt, lambda v, b: v < b, "<"),
            (self.le, lambda v, b: v <= b, "<="),
        ):
            if bound is not None and not ok(value, bound):
                hint = f" ({self.hint})" if self.hint else ""
                raise InputError(f"must be {sign} {bound:g}, got {show(value)}{hint}", key=key)


def _f(default: Any = None, **kw: Any) -> Field:
    return Field("float", default, **kw)


def _i(default: Any = None, **kw: Any) -> Field:
    return Field("int", default, **kw)


#: Units and meaning of the Table I entries ``[material]`` and ``[tapping]`` may override
#: (docs/model.md, "Parameters"; stresses over p, volumes in grain volumes, rates in 1/tau).
TABLE_I: dict[str, tuple[str, str]] = {
    "s0": ("1", "minimum flow stress s0/p"),
    "C0": ("1", "STZ transition rate C0"),
    "xi0": ("1", "maximum frictional noise (eq:xi)"),
    "beta": ("1", "frictional noise parameter (eq:xi)"),
    "chihat0": ("1", "steady compactivity chihat as q -> 0 (eq:vft)"),
    "chihat1": ("1", "VFT parameter chihat1 (eq:vft)"),
    "chihatA": ("1", "VFT parameter chihatA (eq:vft)"),
    "A": ("1", "VFT activation A (eq:vft)"),
    "q0": ("1", "VFT critical rate q0 (eq:vft); every rate q < q0"),
    "eps0": ("1", "plastic core volume per STZ"),
    "epsZ": ("1", "excess volume per STZ"),
    "eps1": ("1", "volume expansion coefficient (eq:V4)"),
    "eps_a": ("1", "misalignment defect volume (eq:V4)"),
    "rho": ("1/tau", "tapping strength rho (0: no tapping)"),
    "theta": ("1", "tapping compactivity theta"),
}
_LENGTH, _RATE, _NONE = "grain_diameter", "1/tau", "1"


#: Sections and keys of a case file, in the order they are checked.
SCHEMA: dict[str, dict[str, Field]] = {
    "material": {
        "preset": Field("str", "sand", choices=tuple(MATERIALS), doc="Table I material"),
        **{name: _f(None, units=TABLE_I[name][0], doc=TABLE_I[name][1]) for name in MATERIAL_KEYS},
    },
    "tapping": {
        "preset": Field("str", "off", choices=tuple(TAPPING), doc="tapping state (Table I)"),
        "rho": _f(None, units=TABLE_I["rho"][0], doc=TABLE_I["rho"][1]),
        "theta": _f(None, units=TABLE_I["theta"][0], doc=TABLE_I["theta"][1]),
        "schedule": Field("tables", (), doc="[{ strain, preset/rho/theta }]: the tapping from a strain on"),
    },
    "layer": {
        "width": _f(100.0, ge=MIN_LENGTH, le=MAX_LENGTH, hint=LENGTH_HINT, units=_LENGTH, doc="layer width L"),
        "cells": _i(400, ge=3, le=MAX_CELLS, units=_NONE, doc="number of cells N"),
        "resolve": Field("bool", False, doc="integrate a uniform layer on all cells"),
        "overburden": _f(
            None,
            ge=0.0,
            le=MAX_OVERBURDEN,
            hint=f"accepted: 0 to {MAX_OVERBURDEN:g}",
            units=_NONE,
            doc="overburden G: p(y) = p_w [1 + G (L - y)/L], growing below the moving wall y = L",
        ),
    },
    "loading": {
        "q": _f(None, ge=MIN_RATE, hint=RATE_HINT, units=_RATE, doc="nominal strain rate q_b (below q0)"),
        "omega": _f(None, gt=0.0, units="rad/s", doc="rotation rate of the cell (instead of q; needs [experiment])"),
        "mode": Field("str", "elastic", choices=MODES, doc="wall drive"),
        "mu": _f(ElasticLoading.mu, gt=0.0, units=_NONE, doc="elastic modulus of the drive over p"),
        "s_initial": _f(0.0, ge=0.0, le=MAX_STRESS, units=_NONE, doc="initial stress s/p"),
        "strain": _f(REQUIRED, gt=0.0, units=_NONE, doc="nominal strain q_b t the run goes to"),
        "schedule": Field("tables", (), doc="[{ strain, q or omega }]: the rate from a strain on"),
    },
    "experiment": {
        "grain_size": _f(350e-6, gt=0.0, units="m", doc="grain diameter a"),
        "grain_density": _f(1600.0, gt=0.0, units="kg/m^3", doc="grain density rho_G"),
        "pressure": _f(7e3, gt=0.0, units="Pa", doc="pressure p on the moving wall"),
        "cell_radius": _f(9.5e-3, gt=0.0, units="m", doc="radius of the cell (omega to q_b)"),
        "band_height": _f(1e-3, gt=0.0, units="m", doc="height of the sheared band in the cell (omega to q_b)"),
        "gravity": _f(None, ge=0.0, le=1e4, units="m/s^2", doc="gravity of the overburden: G = phi rho_G g L a / p"),
        "packing_fraction": _f(0.6, gt=0.0, lt=1.0, units=_NONE, doc="packing fraction phi (the overburden's weight)"),
    },
    "initial": {
        "chi": _f(0.1, gt=0.0, lt=1.0, units=_NONE, doc="initial compactivity chi_i"),
        "perturbation": _f(0.0, ge=0.0, units=_NONE, doc="Gaussian seed amplitude dchi"),
        "center": _f(0.0, ge=0.0, units=_LENGTH, doc="seed centre y_c (0 <= y_c <= layer.width)"),
        "width": _f(2.0, ge=MIN_LENGTH, le=MAX_LENGTH, hint=LENGTH_HINT, units=_LENGTH, doc="seed width w"),
        "noise": _f(0.0, ge=0.0, units=_NONE, doc="random perturbation amplitude"),
        "seed": _i(0, ge=0, units=_NONE, doc="random seed of the noise"),
    },
    "transport": {
        "c0": _f(1.0, gt=0.0, units=_NONE, doc="diffusion prefactor c0"),
        "ell": _f(
            1.0,
            gt=0.0,
            le=MAX_LENGTH,
            hint=f"accepted: up to {MAX_LENGTH:g} grain diameters",
            units=_LENGTH,
            doc="diffusion length ell (diffusivity ell^2 |q|)",
        ),
    },
    "numerics": {
        "backend": Field("str", "native", choices=BACKENDS, doc="solver back end"),
        "stepper": Field("str", None, choices=KNOWN_STEPPERS, doc="time stepper"),
        "kernel": Field(
            "str", "compiled", choices=KERNELS, hint=KERNEL_HINT, doc="native rate and Jacobian: the compiled kernel"
        ),
        "threads": _i(
            AUTO_THREADS,
            ge=1,
            choices=(AUTO_THREADS,),
            hint=THREADS_HINT,
            units=_NONE,
            doc=(
                f"threads of the kernel's cell pass: auto is one below {AUTO_THREAD_CELLS} cells, from there on "
                "numba's threads whose cores are idle at set-up (a sweep worker's share at most); "
                "a number is clipped to numba's threads; summary.json run.threads says how many ran"
            ),
        ),
        "rtol": _f(Tolerances.rtol, gt=0.0, lt=1.0, units=_NONE, doc="relative local error tolerance per step"),
        "atol": _f(Tolerances.atol, gt=0.0, units=_NONE, doc="absolute local error tolerance per step"),
        "dt": _f(None, gt=0.0, units="tau", doc="fixed step (no adaptation)"),
        "dt_initial": _f(None, gt=0.0, units="tau", doc="first step"),
        "dt_min": _f(StepControl.dt_min, gt=0.0, units="tau", doc="smallest step before the run stops"),
        "dt_max": _f(None, gt=0.0, units="tau", doc="largest step"),
        "newton_tol": _f(Tolerances.newton_tol, gt=0.0, units=_NONE, doc="Newton iteration tolerance"),
        "max_newton": _i(Tolerances.max_newton, ge=1, units=_NONE, doc="Newton iterations per step at most"),
        "max_sweeps": _i(Sweeps.max_sweeps, ge=1, units=_NONE, doc="FiPy sweeps per step at most (fipy only)"),
        "sweep_tol": _f(Sweeps.sweep_tol, gt=0.0, units=_NONE, doc="FiPy sweep residual tolerance (fipy only)"),
        # fipy only: adaptive sweeps stop at this fraction of the error tolerance; 0: at sweep_tol, newton_tol
        "sweep_fraction": _f(
            Sweeps.sweep_fraction,
            ge=0.0,
            lt=1.0,
            units=_NONE,
            doc="FiPy sweeps stop at this fraction of the error tolerance (fipy only; 0: at sweep_tol)",
        ),
        "max_retries": _i(StepControl.max_retries, ge=0, le=1000, units=_NONE, doc="retries of a failed step"),
        "max_wall": _f(None, gt=0.0, units="s", doc="wall-clock seconds per run or resume (no limit by default)"),
        "stop_when_steady": Field("bool", False, doc="end a segment (the run) once it has settled"),
    },
    "output": {
        "every": _f(None, gt=0.0, units=_NONE, doc="strain between frames (default loading.strain/50)"),
        "checkpoint_every": _f(None, gt=0.0, units=_NONE, doc="strain between checkpoints (default output.every)"),
        "checkpoint_wall": _f(600.0, gt=0.0, units="s", doc="wall-clock seconds between checkpoints"),
        "strains": Field("floats", (), gt=0.0, units=_NONE, doc="extra frames at exactly these strains"),
        "vtk": Field(
            "bool",
            True,
            units=_NONE,
            doc="write the VTU/PVD frames and kymograph.vtr for ParaView (false: `shearband export RUN --vtk` later)",
        ),
    },
}


def unknown_section_message(name: str, extra: tuple[str, ...] = ()) -> str:
    """'unknown section ...' with the nearest valid section suggested."""
    known = list(SCHEMA) + list(extra)
    near = suggest(name, known)
    hint = f"did you mean {near!r}?" if near else f"valid sections: {', '.join(known)}"
    return f"unknown section {clean_name(name)!r} ({hint})"


def unknown_key_message(section: str, key: str) -> str:
    """'unknown key ...' with the nearest key of ``section`` suggested.

    A key that exists in another section (``theta`` in ``[material]``) is
    pointed to that section instead.
    """
    keys = list(SCHEMA[section])
    near = suggest(key, keys)
    homes = [s for s, fields in SCHEMA.items() if key in fields and s != section]
    if key in SCHEMA:
        hint = f"[{key}] is a section: start it with a [{key}] header"
    elif homes:
        hint = f"it belongs in [{homes[0]}]"
    elif near:
        hint = f"did you mean {near!r}?"
    else:
        hint = f"valid keys of [{section}]: {', '.join(keys)}"
    return f"unknown key {clean_name(key)!r} ({hint})"


def check_dotted(dotted: str, key_prefix: str = "") -> tuple[str, str]:
    """Split a dotted ``section.key`` naming a schema key, or raise."""
    section, dot, key = dotted.partition(".")
    where = key_prefix + clean_name(dotted)
    if not dot or not section or not key:
        raise InputError("expected a dotted name section.key", key=where)
    if section not in SCHEMA:
        raise InputError(unknown_section_message(section), key=where)
    if key not in SCHEMA[section]:
        raise InputError(unknown_key_message(section, key), key=where)
    return section, key


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value if ``text`` is one, else the bare string."""
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise InputError(f"tables or arrays nest deeper than {MAX_NESTING} levels", source="--set") from None
    if set(parsed) != {"v"}:
        return text
    return parsed["v"]
