"""Sweeps: a case file with a ``[sweep]`` table expands into validated cases.

``[sweep]`` maps dotted case keys to lists of values; the points are the
product of the lists (first key slowest), each validated as a case of its own
and labelled like ``loading.q=0.0001,initial.chi=0.1``.
"""
from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any, Iterable, Mapping

from ..errors import InputError
from .case import Case, _validate
from .reading import SET_SOURCE, apply_changes, flatten, locate, overridden, read_toml
from .messages import clean_name, describe
from .schema import check_dotted

#: A sweep may not expand to more points than this.
MAX_SWEEP_POINTS = 10_000


def _label_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return clean_name(value)


def _expand(data: Mapping, source: str, changed: frozenset[str]) -> list[tuple[str, Case]]:
    if not isinstance(data, Mapping):
        raise InputError(f"a case must be a table of sections, got {describe(data)}",
                         source=source)
    located = lambda err: locate(err, source, changed, SET_SOURCE)  # noqa: E731
    table = data.get("sweep")
    if table is None:
        raise located(InputError("no [sweep] section (use `shearband run` for a single case)",
                                 key="sweep"))
    if not isinstance(table, Mapping):
        raise located(InputError(f"must be a section [sweep], got {describe(table)}", key="sweep"))
    axes = flatten(table)
    if not axes:
        raise located(InputError("is empty: give dotted keys with lists of values", key="sweep"))
    count = 1
    for dotted, options in axes.items():
        where = f"sweep.{clean_name(dotted)}"
        try:
            check_dotted(dotted, "sweep.")
        except InputError as err:
            raise located(err) from None
        if not isinstance(options, list) or not options:
            raise located(InputError(f"must be a non-empty list of values, got {describe(options)}",
                                     key=where))
        labels = [_label_value(v) for v in options]
        for value, label in zip(options, labels):
            if isinstance(value, (list, Mapping)):
                raise located(InputError(f"values must be single values, got {describe(value)}",
                                         key=where))
            if labels.count(label) > 1:
                raise located(InputError(f"value {label} is listed twice", key=where))
        if dotted in changed:
            raise InputError(f"{dotted} is swept; override {where} instead", key=dotted,
                             source=SET_SOURCE)
        count *= len(options)
    if count > MAX_SWEEP_POINTS:
        raise located(InputError(f"expands to {count} points (at most {MAX_SWEEP_POINTS})",
                                 key="sweep"))
    base = {k: v for k, v in data.items() if k != "sweep"}
    points: list[tuple[str, Case]] = []
    for combo in itertools.product(*axes.values()):
        changes = dict(zip(axes, combo))
        label = ",".join(f"{k}={_label_value(v)}" for k, v in changes.items())
        try:
            case = _validate(apply_changes(base, changes), source)
        except InputError as err:
            key = f"sweep.{err.key}" if err.key in changes else err.key
            err = type(err)(f"at sweep point {label}: {err.message}", key=key)
            raise located(err) from None
        points.append((label, case))
    return points


def load_sweep(path: str | Path, overrides: Iterable[str] = ()) -> list[tuple[str, Case]]:
    """Read a case file with a ``[sweep]`` and return ``(label, case)`` per point.

    The sweep is the product of the listed values (first key slowest); labels
    read like ``loading.q=0.0001,initial.chi=0.1``.
    """
    data, changed = overridden(read_toml(path), overrides)
    return _expand(data, str(path), changed)


def expand_sweep(case: Mapping | str | Path) -> list[tuple[str, Case]]:
    """Expand a sweep given as a case dict (source ``<dict>``) or a file path."""
    if isinstance(case, (str, Path)):
        return load_sweep(case)
    return _expand(case, "<dict>", frozenset())
