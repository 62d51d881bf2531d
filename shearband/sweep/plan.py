"""Sweeps: a case file with a ``[sweep]`` table expands into validated cases.

``[sweep]`` maps dotted case keys to the values a key takes; the points are
the product of the axes (first key slowest), each validated as a case of its
own and labelled like ``loading.q=0.0001,initial.chi=0.1``.  An axis is

* an explicit list, ``"initial.chi" = [0.1, 0.2]``;
* a log range, ``"loading.q" = { log = [1e-5, 1e-1, 9] }``: ``n`` values
  from ``first`` to ``last`` spaced evenly in ``log10`` (both > 0);
* a linear range, ``"initial.chi" = { lin = [0.05, 0.2, 4] }``: ``n`` values
  evenly spaced.

Ranges include both end points exactly; inner values are rounded to 12
significant digits (so labels read ``0.001``, not ``0.0010000000000000002``),
and a range between two integers whose values are all whole gives integers
(``"layer.cells" = { log = [50, 800, 5] }`` is 50, 100, 200, 400, 800).

``[sweep.extract] strains = [0.2, 0.5, 1.0]`` names the nominal strains at
which a sweep's observables are tabulated; each must lie in
``(0, loading.strain]`` at every point, and is added to every point's
``output.strains`` so that a frame falls on it exactly.

An integer key (``layer.cells``) takes a range only if every value is
whole.  The points are counted from the axis lengths before any value is
made (at most :data:`MAX_SWEEP_POINTS`), and a value given twice on an axis
(``[20, 20.0]``) or an axis given twice (``"loading.q"`` beside
``[sweep.loading] q``) is refused.

``--set sweep.<key>=VALUE`` replaces an axis (a list or a range table) and
``--set sweep.extract.strains=[...]`` the extract strains; ``--set`` of a key
that is swept is an error (override the axis instead).  Every problem is one
:class:`~shearband.errors.InputError` naming the file (or ``--set``) and the
key, ``sweep.<key>``, before anything runs.

:func:`load_sweep_plan` is the one entry point: a file (or a case given as a
dict) and its overrides in, a validated :class:`SweepPlan` out.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..case.messages import clean_name, describe, show
from ..case.reading import SET_SOURCE, apply_changes, locate, overridden, parse_override, read_toml
from ..case.validation import Case, validate
from ..errors import InputError
from .axes import RANGE_KINDS, Axis, is_number, label_value, make_axis

#: A sweep may not expand to more points than this (counted before any point is made).
MAX_SWEEP_POINTS = 10_000
#: The source named for a sweep given as a dict.
DICT_SOURCE = "<dict>"


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its place, label, the swept values and the case."""

    index: int
    label: str
    values: dict[str, Any]
    case: Case


@dataclass(frozen=True)
class SweepPlan:
    """An expanded sweep: the swept keys (in order), the points, the extract strains.

    ``extract`` is empty when the file has no ``[sweep.extract]``: the
    observables are then read at each point's final strain.
    """

    source: str
    keys: tuple[str, ...]
    points: tuple[SweepPoint, ...]
    extract: tuple[float, ...] = ()


def strains_text(strains: Iterable[float], most: int = 8) -> str:
    """Strains as a message lists them: all of a few, else the first ones, the last and the count."""
    values = [f"{e:g}" for e in strains]
    if len(values) <= most:
        return ", ".join(values)
    return f"{', '.join(values[: most - 2])}, ..., {values[-1]} ({len(values)} strains)"


# ----------------------------------------------------------------------------- the [sweep] table


def _split_table(table: Mapping) -> tuple[dict[str, Any], Any]:
    """``[sweep]`` as ``{dotted key: list or range table}`` and the ``extract`` table.

    A key given both as a quoted dotted key and inside a sub-table is refused.
    """
    axes: dict[str, Any] = {}
    spelled: dict[str, str] = {}
    extract = None

    def walk(sub: Mapping, prefix: str) -> None:
        nonlocal extract
        for key, value in sub.items():
            dotted = f"{prefix}{key}"
            if not prefix and key == "extract":
                extract = value
            elif isinstance(value, Mapping) and "." not in dotted:
                walk(value, dotted + ".")  # [sweep.loading] q = [...]
            else:
                spelling = (
                    f"[sweep.{clean_name(prefix[:-1])}] {clean_name(key)}" if prefix else f'"{clean_name(dotted)}"'
                )
                if dotted in axes:
                    raise InputError(
                        f"is given twice ({spelled[dotted]} and {spelling}): give each swept key once",
                        key=f"sweep.{clean_name(dotted)}",
                    )
                axes[dotted], spelled[dotted] = value, spelling

    walk(table, "")
    return axes, extract


def _extract_strains(extract: Any) -> tuple[float, ...]:
    if extract is None:
        return ()
    if not isinstance(extract, Mapping):
        raise InputError(
            f"must be a table [sweep.extract] with strains = [...], got {describe(extract)}", key="sweep.extract"
        )
    for key in extract:
        if key != "strains":
            raise InputError("unknown key (known: strains)", key=f"sweep.extract.{clean_name(key)}")
    strains = extract.get("strains")
    where = "sweep.extract.strains"
    if not isinstance(strains, list) or not strains:
        raise InputError(f"must be a non-empty list of nominal strains, got {describe(strains)}", key=where)
    for value in strains:
        if not is_number(value) or not math.isfinite(value):
            raise InputError(f"must hold finite numbers, got {describe(value)}", key=where)
    return tuple(sorted({float(v) for v in strains}))


def _inject_strains(point_data: dict, extract: tuple[float, ...], label: str) -> dict:
    """Check the extract strains against the point's loading.strain and add them to output.strains."""
    if not extract:
        return point_data
    loading = point_data.get("loading")
    strain = loading.get("strain") if isinstance(loading, Mapping) else None
    if is_number(strain):
        assert strain is not None
        outside = [e for e in extract if not 0.0 < e <= strain]
        if outside:
            raise InputError(
                f"{show(outside[0])} is outside (0, loading.strain = {show(strain)}]"
                + (f" at sweep point {label}" if label else ""),
                key="sweep.extract.strains",
            )
    output = point_data.get("output", {})
    given = output.get("strains", []) if isinstance(output, Mapping) else []
    if isinstance(given, list) and all(is_number(v) for v in given):
        return apply_changes(point_data, {"output.strains": sorted({*map(float, given), *extract})})
    return point_data  # a bad output.strains is reported by validation


def _split_overrides(overrides: Iterable[str]) -> tuple[list[tuple[str, Any]], list[str]]:
    """``--set sweep.*`` as ``(key, value)`` pairs, and the other overrides as given."""
    sweep: list[tuple[str, Any]] = []
    rest: list[str] = []
    for text in overrides:
        section, key, value = parse_override(text)
        if section == "sweep":
            sweep.append((key, value))
        else:
            rest.append(text)
    return sweep, rest


def _apply_sweep_sets(
    axes: dict[str, Any], extract: Any, sets: list[tuple[str, Any]]
) -> tuple[dict[str, Any], Any, frozenset[str]]:
    """Replace axes (or the extract strains) by ``--set sweep.*`` values; the changed keys too."""
    changed: set[str] = set()
    for key, value in sets:
        head, _, tail = key.rpartition(".")
        if key.startswith("extract."):
            extract = {**(extract if isinstance(extract, Mapping) else {}), key[len("extract.") :]: value}
        elif head.count(".") == 1 and tail in RANGE_KINDS:
            axes = {**axes, head: {tail: value}}
            key = head
        else:
            axes = {**axes, key: value}
        changed.add(f"sweep.{key}")
    return axes, extract, frozenset(changed)


# ----------------------------------------------------------------------------- expansion


def _expand(data: Mapping, table: Any, sets: list[tuple[str, Any]], source: str, changed: frozenset[str]) -> SweepPlan:
    if not isinstance(data, Mapping):
        raise InputError(f"a case must be a table of sections, got {describe(data)}", source=source)
    if sets and not isinstance(table, Mapping):
        table = {}  # a [sweep] given wholly by --set
    given = changed

    def located(err: InputError) -> InputError:
        return locate(err, source, changed, SET_SOURCE)

    if table is None:
        raise located(InputError("no [sweep] section (use `shearband run` for a single case)", key="sweep"))
    if not isinstance(table, Mapping):
        raise located(InputError(f"must be a section [sweep], got {describe(table)}", key="sweep"))
    try:
        raw_axes, extract_table = _split_table(table)
        raw_axes, extract_table, sweep_changed = _apply_sweep_sets(raw_axes, extract_table, sets)
        changed = changed | sweep_changed
        extract = _extract_strains(extract_table)
    except InputError as err:
        raise located(err) from None
    if not raw_axes:
        raise located(InputError("is empty: give dotted keys with lists of values or ranges", key="sweep"))
    axes: list[Axis] = []
    for dotted, options in raw_axes.items():
        try:
            axes.append(make_axis(dotted, options))
        except InputError as err:
            raise located(err) from None
        if dotted in given:
            raise InputError(
                f"{dotted} is swept; override sweep.{clean_name(dotted)} instead", key=dotted, source=SET_SOURCE
            )
    count = math.prod(a.length for a in axes)  # before any value is made
    if count > MAX_SWEEP_POINTS:
        raise located(InputError(f"expands to {count} points (at most {MAX_SWEEP_POINTS})", key="sweep"))
    values: dict[str, list[Any]] = {}
    for axis in axes:
        try:
            values[axis.key] = axis.values()
        except InputError as err:
            raise located(err) from None
    base = {k: v for k, v in data.items() if k != "sweep"}
    points: list[SweepPoint] = []
    for index, combo in enumerate(itertools.product(*values.values())):
        changes = dict(zip(values, combo))
        label = ",".join(f"{k}={label_value(v)}" for k, v in changes.items())
        try:
            point_data = _inject_strains(apply_changes(base, changes), extract, label)
            case = validate(point_data, source)
        except InputError as err:
            key = f"sweep.{err.key}" if err.key in changes else err.key
            message = err.message if label in err.message else f"at sweep point {label}: {err.message}"
            raise located(_reworded(err, message, key)) from None
        points.append(SweepPoint(index=index, label=label, values=changes, case=case))
    return SweepPlan(source=source, keys=tuple(values), points=tuple(points), extract=extract)


def _reworded(err: InputError, message: str, key: str | None) -> InputError:
    """``err`` with another message and key, the rest kept (a rule's involved keys)."""
    point = copy.copy(err)
    point.message, point.key = message, key
    point.args = (str(point),)
    return point


def load_sweep_plan(source: str | Path | Mapping, overrides: Iterable[str] = ()) -> SweepPlan:
    """Expand and validate a sweep: the one way in.

    ``source`` is a case file with a ``[sweep]`` (or a case given as a dict of
    sections, named :data:`DICT_SOURCE` in messages); ``overrides`` are
    ``--set`` texts, ``sweep.*`` ones replacing axes or the extract strains.
    Raises :class:`~shearband.errors.InputError` (one line, the file and the
    key) before any point could run.
    """
    if isinstance(source, Mapping):
        name, data = DICT_SOURCE, copy.deepcopy(dict(source))
    elif isinstance(source, (str, Path)):
        name, data = str(source), read_toml(source)
    else:
        raise InputError(f"a case must be a table of sections, got {describe(source)}", source=DICT_SOURCE)
    table = data.pop("sweep", None)
    sets, rest = _split_overrides(overrides)
    data, changed = overridden(data, rest)
    return _expand(data, table, sets, name, changed)
