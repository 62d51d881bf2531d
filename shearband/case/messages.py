"""One-line messages for bad input: safe names, short values, "did you mean" hints."""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import one_line


def clean_name(name: object) -> str:
    """A section or key name safe to print (escapes non-printable characters)."""
    text = str(name)
    return text if text.isprintable() else repr(text)[1:-1]


def show(value: Any, limit: int = 60) -> str:
    """A short one-line rendering of a value, TOML-like (``true``, ``'abc'``)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = repr(value)
    else:
        text = repr(value)
    text = one_line(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_bool(value: Any) -> bool:
    """True for Python and numpy booleans (which must not count as numbers)."""
    return isinstance(value, (bool, np.bool_))


def describe(value: Any) -> str:
    """What kind of value this is, for 'must be a number, got ...' messages."""
    if value is None:
        return "None"
    if is_bool(value):
        return f"a boolean ({show(bool(value))})"
    if isinstance(value, int):
        return f"an integer ({show(value)})"
    if isinstance(value, float):
        return f"a float ({show(value)})"
    if isinstance(value, str):
        return f"a string ({show(value)})"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, Mapping):
        return "a table"
    return f"a {type(value).__name__} ({show(value)})"


def suggest(name: str, candidates: list[str] | tuple[str, ...]) -> str | None:
    """The nearest of ``candidates`` to ``name`` (``difflib``), if any is close."""
    matches = difflib.get_close_matches(str(name), list(candidates), n=1, cutoff=0.6)
    return matches[0] if matches else None
