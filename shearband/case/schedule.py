"""Schedules: the drive's rate and the tapping state changed at chosen nominal strains.

A case may step the nominal rate ``q_b`` and switch the tapping on and off::

    [loading]
    q = 1e-3
    strain = 3.0
    schedule = [ { strain = 1.0, q = 1e-2 }, { strain = 2.0, q = 1e-3 } ]

    [tapping]
    preset = "off"
    schedule = [ { strain = 1.5, preset = "on" } ]

Each entry sets its quantity from its nominal strain on (``q`` or, with
``loading.omega`` and ``[experiment]``, ``omega`` in rad/s; ``preset`` and/or
``rho``, ``theta`` for the tapping: an entry without a preset starts from the
case's ``tapping.preset``).  The strains of one schedule are strictly
increasing, in ``(0, loading.strain)``.  The two schedules together cut the
run into :class:`~shearband.model.schedule.Segment` s, each with one ``q_b`` and one set of
:class:`~shearband.physics.params.Parameters`.

This module reads and checks the two schedules and builds the run's
:class:`~shearband.model.schedule.Schedule` (the segments and the mapping
between time and nominal strain live there, beside the model the run steps).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

from ..errors import CrossKeyError, InputError, ParameterError
from ..model import schedule as _model
from ..physics.params import TAPPING, Parameters, make_parameters
from .messages import clean_name, describe, show
from .schema import MATERIAL_KEYS, MIN_RATE, Field
from .specs import ExperimentSpec, LoadingSpec

#: Keys an entry of ``loading.schedule`` may hold.
LOADING_ENTRY_KEYS = ("strain", "q", "omega")
#: Keys an entry of ``tapping.schedule`` may hold.
TAPPING_ENTRY_KEYS = ("strain", "preset", "rho", "theta")
#: Most entries a schedule may hold.
MAX_ENTRIES = 1000
#: Strains within this fraction of ``output.every`` of each other are one frame (run/frames.py),
#: but for a step's: each step is a frame of its own.
FRAME_TOLERANCE = 1e-9
#: A segment must last more than this fraction of the time at its end (its end and start must be
#: two times the run's clock tells apart): steps a rounding step apart are refused.
TIME_RESOLUTION = 1e-12


def _entries(value: Any, key: str) -> tuple[dict[str, Any], ...]:
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, Mapping) for v in value):
        raise InputError(f"must be a list of tables {{ strain = ..., ... }}, got {describe(value)}", key=key)
    if len(value) > MAX_ENTRIES:
        raise InputError(f"has {len(value)} entries, more than {MAX_ENTRIES}", key=key)
    return tuple(dict(v) for v in value)


def _check_entry(entry: dict[str, Any], allowed: tuple[str, ...], key: str) -> None:
    for name in entry:
        if name not in allowed:
            raise InputError(
                f"unknown key {clean_name(name)!r} (an entry holds {', '.join(allowed)})",
                key=f"{key}.{clean_name(name)}",
            )
    if "strain" not in entry:
        raise InputError("missing required key", key=f"{key}.strain")


def _number(entry: dict[str, Any], name: str, key: str, gt: float | None = None) -> float:
    field = Field("float", gt=gt)
    value = field.coerce(entry[name], f"{key}.{name}")
    field.check_range(value, f"{key}.{name}")
    return float(value)


def _strains(entries: tuple[dict[str, Any], ...], key: str, total: float) -> list[float]:
    strains: list[float] = []
    for i, entry in enumerate(entries):
        where = f"{key}[{i}].strain"
        e = _number(entry, "strain", f"{key}[{i}]", gt=0.0)
        if not e < total:
            raise CrossKeyError(
                f"must be < loading.strain = {total:g}, got {show(e)}", key=where, involved=("loading.strain",)
            )
        if strains and not e > strains[-1]:
            raise InputError(
                f"must be > the previous entry's strain {strains[-1]:g} (sorted, no repeats), got {show(e)}", key=where
            )
        strains.append(e)
    return strains


def _rates(
    entries: tuple[dict[str, Any], ...], loading: LoadingSpec, params: Parameters, experiment: ExperimentSpec | None
) -> list[tuple[float, float | None]]:
    """``(q_b, omega)`` of each ``loading.schedule`` entry."""
    rates: list[tuple[float, float | None]] = []
    for i, entry in enumerate(entries):
        key = f"loading.schedule[{i}]"
        _check_entry(entry, LOADING_ENTRY_KEYS, key)
        if ("q" in entry) == ("omega" in entry):
            raise InputError("give q or omega (one of them)", key=f"{key}.q")
        if "q" in entry:
            q = _number(entry, "q", key, gt=0.0)
            if not MIN_RATE <= q < params.q0:
                raise CrossKeyError(
                    f"must be in [{MIN_RATE:g}, q0 = {params.q0:g}) (as loading.q), got {show(q)}",
                    key=f"{key}.q",
                    involved=("material.q0", "material.preset"),
                )
            rates.append((q, None))
            continue
        omega = _number(entry, "omega", key, gt=0.0)
        if experiment is None:
            raise CrossKeyError(
                "omega needs the experiment's conversion: give the case's rate as "
                "loading.omega (with [experiment]), or use q",
                key=f"{key}.omega",
                involved=("loading.q",),
            )
        q = experiment.q_from_omega(omega)
        if not MIN_RATE <= q < params.q0:
            raise CrossKeyError(
                f"gives q = {q:.4g}, which must be in [{MIN_RATE:g}, q0 = {params.q0:g})",
                key=f"{key}.omega",
                involved=("experiment",),
            )
        rates.append((q, omega))
    return rates


def _tapping_states(entries: tuple[dict[str, Any], ...], params: Parameters, base_preset: str) -> list[Parameters]:
    """The Parameters of each ``tapping.schedule`` entry."""
    material = {k: getattr(params, k) for k in MATERIAL_KEYS}
    states: list[Parameters] = []
    for i, entry in enumerate(entries):
        key = f"tapping.schedule[{i}]"
        _check_entry(entry, TAPPING_ENTRY_KEYS, key)
        preset = base_preset
        if "preset" in entry:
            preset = Field("str", choices=tuple(TAPPING)).coerce(entry["preset"], f"{key}.preset")
        overrides = dict(material)
        for name in ("rho", "theta"):
            if name in entry:
                overrides[name] = _number(entry, name, key)
        try:
            states.append(make_parameters(params.material, preset, overrides))
        except ParameterError as err:
            raise InputError(err.message, key=f"{key}.{err.key if err.key in ('rho', 'theta') else 'preset'}") from None
    return states


def build_schedule(
    values: dict[str, dict[str, Any]], loading: LoadingSpec, params: Parameters, experiment: ExperimentSpec | None
) -> _model.Schedule:
    """The segments of a case from its ``loading.schedule`` and ``tapping.schedule``; a segment
    too short for the run's clock (steps a rounding step apart) is refused (:func:`_check_lengths`)."""
    total = loading.strain
    rate_entries = _entries(values["loading"].get("schedule"), "loading.schedule")
    tap_entries = _entries(values["tapping"].get("schedule"), "tapping.schedule")
    rates = _rates(rate_entries, loading, params, experiment)
    taps = _tapping_states(tap_entries, params, values["tapping"]["preset"])
    rate_strains = _strains(rate_entries, "loading.schedule", total)
    tap_strains = _strains(tap_entries, "tapping.schedule", total)
    rate_at = dict(zip(rate_strains, rates, strict=True))
    tap_at = dict(zip(tap_strains, taps, strict=True))
    stop = bool(values["numerics"].get("stop_when_steady", False))
    q, omega, p = loading.q, loading.omega, params
    segments: list[_model.Segment] = []
    start, t_start = 0.0, 0.0
    changed: tuple[str, ...] = ()
    for e in sorted({*rate_at, *tap_at}):
        segments.append(_model.Segment(len(segments), start, e, t_start, q, p, changed, omega))
        t_start = t_start + (e - start) / q
        changed = tuple(name for name, at in (("q", rate_at), ("tapping", tap_at)) if e in at)
        if e in rate_at:
            q, omega = rate_at[e]
        if e in tap_at:
            p = tap_at[e]
        start = e
    segments.append(_model.Segment(len(segments), start, total, t_start, q, p, changed, omega))
    if not all(math.isfinite(s.t_start) for s in segments):
        raise InputError("the schedule's times overflow", key="loading.schedule")
    schedule = _model.Schedule(tuple(segments), stop)
    _check_lengths(schedule, rate_strains, tap_strains)
    return schedule


def _check_lengths(schedule: _model.Schedule, rate_strains: list[float], tap_strains: list[float]) -> None:
    """Refuse a segment whose end the run's clock cannot tell from its start: one lasting no more
    than :data:`TIME_RESOLUTION` of the time at its end (steps a rounding step apart, or a step
    that near ``loading.strain``).  Each step is a frame, at its step's time; such a segment would
    be a frame the run cannot place."""
    keys = {e: f"tapping.schedule[{i}].strain" for i, e in enumerate(tap_strains)}
    keys.update({e: f"loading.schedule[{i}].strain" for i, e in enumerate(rate_strains)})
    ends = [s.t_start for s in schedule.segments[1:]] + [schedule.duration]
    for seg, t_end in zip(schedule.segments, ends, strict=True):
        if seg.index == 0 or t_end - seg.t_start > TIME_RESOLUTION * t_end:
            continue
        after = (
            f"the next step ({keys[seg.end]} = {show(seg.end)})"
            if seg.end in keys
            else f"loading.strain = {show(seg.end)}"
        )
        raise CrossKeyError(
            f"is {show(seg.start)}, {seg.end - seg.start:.3g} of strain before {after}: a segment "
            f"that short ({t_end - seg.t_start:.3g} tau at t = {t_end:.6g}) is not a time step of "
            "the run's clock; give the two one strain, or move them apart",
            key=keys[seg.start],
            involved=(keys.get(seg.end, "loading.strain"),),
        )


def schedule_raw(schedule: _model.Schedule) -> dict[str, Any] | None:
    """The resolved schedule for the case's ``raw`` (None without one, so the fingerprint of a
    case without a schedule is unchanged)."""
    if not schedule.stepped and not schedule.stop_when_steady:
        return None
    return {"segments": [s.describe() for s in schedule.segments], "stop_when_steady": schedule.stop_when_steady}


def __getattr__(name: str) -> Any:
    """``Schedule`` and ``Segment`` at their old path, for one release (removed in 0.3.0)."""
    if name in ("Schedule", "Segment"):
        warnings.warn(
            f"shearband.case.schedule.{name} is deprecated and will be removed in shearband 0.3.0: "
            f"import it from shearband.model.schedule",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(_model, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
