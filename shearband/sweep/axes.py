"""The axes of a sweep: a list of values or a range, checked before any value is made.

An axis is checked for its shape first (:func:`make_axis`: in time linear in a
list, constant in a range), so that the points can be counted from the axis
lengths before anything is expanded; its values (:meth:`Axis.values`) are
then made and checked for duplicates in one pass, by what they mean
(``20`` and ``20.0`` are one number).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..case.messages import clean_name, describe, is_bool, show
from ..case.schema import SCHEMA, check_dotted
from ..errors import InputError

#: The kinds of range an axis may be given as.
RANGE_KINDS = ("log", "lin")


def label_value(value: Any) -> str:
    """A value as a point's label shows it (``0.001``, ``true``, ``on``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return clean_name(value)


def is_number(value: Any) -> bool:
    """An int or a float, not a boolean."""
    return isinstance(value, (int, float)) and not is_bool(value)


def _round(value: float) -> float:
    return float(f"{value:.12g}")


@dataclass(frozen=True)
class Range:
    """A range table ``{log = [first, last, n]}`` or ``{lin = ...}``, checked, not yet made."""

    kind: str
    first: int | float
    last: int | float
    count: int

    def values(self, integer: bool, where: str) -> list[int | float]:
        """The ``count`` values; ``integer``: the key takes integers (each value must be whole)."""
        if self.count == 1:
            values: list[int | float] = [self.first]
        else:
            space = np.geomspace if self.kind == "log" else np.linspace
            inner = [_round(float(v)) for v in space(float(self.first), float(self.last), self.count)[1:-1]]
            values = [self.first, *inner, self.last]
        whole = [float(v).is_integer() for v in values]
        if integer:
            if not all(whole):
                odd = values[whole.index(False)]
                raise InputError(
                    f"{self.kind} = [{show(self.first)}, {show(self.last)}, {self.count}] "
                    f"gives {show(odd)}, not an integer",
                    key=where,
                )
            return [int(v) for v in values]
        if isinstance(self.first, int) and isinstance(self.last, int) and all(whole):
            return [int(v) for v in values]
        return [float(v) for v in values]


def range_spec(spec: Mapping, where: str) -> Range:
    """Check a range table (without making its values)."""
    kinds = list(spec)
    if len(kinds) != 1 or kinds[0] not in RANGE_KINDS:
        given = ", ".join(clean_name(k) for k in kinds) or "none"
        raise InputError(
            f"a range is a table with one key, log = [first, last, n] or lin = [first, last, n] (got keys: {given})",
            key=where,
        )
    kind = kinds[0]
    args = spec[kind]
    if isinstance(args, list) and not args:
        raise InputError(f"is an empty range: give {kind} = [first, last, n]", key=where)
    if not isinstance(args, list) or len(args) != 3:
        raise InputError(f"{kind} must be [first, last, n], got {show(args)}", key=where)
    first, last, count = args
    if not (is_number(first) and is_number(last)) or not all(map(math.isfinite, (first, last))):
        raise InputError(f"{kind} = [first, last, n] needs finite numbers first and last, got {show(args)}", key=where)
    if not isinstance(count, int) or is_bool(count):
        raise InputError(f"{kind} = [first, last, n] needs an integer n, got {describe(count)}", key=where)
    if count < 1:
        raise InputError(f"{kind} = [first, last, n] needs n >= 1, got {count}", key=where)
    if kind == "log" and not (first > 0 and last > 0):
        raise InputError(f"log = [first, last, n] needs first > 0 and last > 0, got {show(args)}", key=where)
    if count == 1 and first != last:
        raise InputError(
            f"{kind} = [{show(first)}, {show(last)}, 1] is one value: give n >= 2 or first == last", key=where
        )
    return Range(kind, first, last, count)


@dataclass(frozen=True)
class Axis:
    """One swept key as given: a list of values or a range (its values made on demand)."""

    key: str
    given: list[Any] | Range
    integer: bool

    @property
    def where(self) -> str:
        return f"sweep.{clean_name(self.key)}"

    @property
    def length(self) -> int:
        return self.given.count if isinstance(self.given, Range) else len(self.given)

    def values(self) -> list[Any]:
        given = self.given
        values = given.values(self.integer, self.where) if isinstance(given, Range) else given
        _check_distinct(values, self.where)
        return values


def make_axis(dotted: str, options: Any) -> Axis:
    """Check one axis's key and shape (in time linear in a list, constant in a range)."""
    where = f"sweep.{clean_name(dotted)}"
    section, key = check_dotted(dotted, "sweep.")
    integer = SCHEMA[section][key].kind == "int"
    if isinstance(options, Mapping):
        return Axis(dotted, range_spec(options, where), integer)
    if not isinstance(options, list) or not options:
        raise InputError(
            "must be a non-empty list of values or a range "
            f"({{ log = [first, last, n] }} or {{ lin = [first, last, n] }}), "
            f"got {describe(options)}",
            key=where,
        )
    for value in options:
        if isinstance(value, (list, Mapping)):
            raise InputError(f"values must be single values, got {describe(value)}", key=where)
    return Axis(dotted, options, integer)


def _canonical(value: Any) -> tuple[str, Any]:
    """What a value means, for telling duplicates apart: ``20`` and ``20.0`` are one number."""
    if is_bool(value):
        return ("bool", bool(value))
    if is_number(value):
        try:
            return ("number", float(value))
        except OverflowError:
            return ("number", value)
    if isinstance(value, str):
        return ("text", value)
    return ("other", repr(value))


def _check_distinct(values: list[Any], where: str) -> None:
    """Refuse a value given twice on one axis (one pass, by the values' meaning)."""
    seen: dict[tuple[str, Any], Any] = {}
    for value in values:
        meaning = _canonical(value)
        if meaning in seen:
            a, b = label_value(seen[meaning]), label_value(value)
            spelled = "" if a == b else f" (as {a} and {b})"
            raise InputError(f"value {b} is listed twice{spelled}", key=where)
        seen[meaning] = value
