"""Reading case input: TOML files, ``--set`` overrides, and which of them an error names.

``--set section.key=VALUE`` overrides (:func:`parse_override`) are applied
before validation; a problem in an overridden value names ``--set`` as its
source (:func:`locate`).
"""

from __future__ import annotations

import copy
import os
import re
import stat
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..errors import InputError, one_line
from .messages import clean_name, describe, show
from .schema import MAX_CASE_BYTES, MAX_NESTING, parse_value

#: Source named by errors in ``--set`` overrides.
SET_SOURCE = "--set"
#: The UTF-8 byte-order mark some editors write first (skipped).
BOM = "\ufeff"


def read_toml(path: str | Path) -> dict:
    """Parse a TOML case file; one InputError for unreadable, too large or bad syntax.

    At most :data:`~shearband.case.schema.MAX_CASE_BYTES` + 1 bytes are read,
    so a huge file or an endless one (``/dev/zero``) is refused at once,
    before any parsing; a directory, FIFO, socket or block device is refused
    before it is read (a FIFO would wait for a writer forever), and an empty
    name is named as ``''``.  A UTF-8 byte-order mark at the start is skipped.
    """
    source = str(path)
    if not source:
        raise InputError("no such file (the case file's name is empty)", source="''")
    try:
        raw = _read_bounded(path, source)
    except OSError as err:
        raise InputError(f"cannot read case file: {one_line(err.strerror or str(err))}", source=source) from None
    if len(raw) > MAX_CASE_BYTES:
        raise InputError(
            f"cannot read case file: larger than {MAX_CASE_BYTES / 1e6:g} MB "
            f"({MAX_CASE_BYTES} bytes), the most a case file may hold",
            source=source,
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(
            f"cannot read case file: not UTF-8 text (bad byte at offset {err.start})", source=source
        ) from None
    text = text.removeprefix(BOM)
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise InputError(f"tables or arrays nest deeper than {MAX_NESTING} levels", source=source) from None
    except tomllib.TOMLDecodeError as err:
        message = one_line(str(err))
        if not re.search(r"\bline \d+", message):
            message += f" (line {max(1, len(text.splitlines()))})"
        raise InputError(f"TOML syntax error: {message}", source=source) from None
    check_nesting(data, source)
    return data


#: What a file of each refused kind is called (by its ``stat`` mode).
_NOT_REGULAR = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISBLK, "a block device"),
)


def _refuse_kind(mode: int, source: str) -> None:
    """Refuse a directory, FIFO, socket or block device: reading one could block or mean nothing."""
    for test, kind in _NOT_REGULAR:
        if test(mode):
            raise InputError(f"cannot read case file: it is {kind}, not a regular file", source=source)


def _read_bounded(path: str | Path, source: str) -> bytes:
    """At most ``MAX_CASE_BYTES + 1`` bytes of ``path``, never blocking.

    The kind of file is checked before it is opened (a FIFO's open would wait
    for a writer) and again on the opened descriptor (the name may have
    changed in between).  The open is non-blocking, so a character device
    gives what it has at once: ``/dev/zero`` is cut at the limit, a terminal
    with nothing typed is an error, not a wait.
    """
    _refuse_kind(os.stat(path).st_mode, source)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        _refuse_kind(os.fstat(fd).st_mode, source)
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_CASE_BYTES:
            chunk = os.read(fd, MAX_CASE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def nesting_depth(value: Any) -> int:
    """How deep tables and arrays nest in ``value`` (a scalar: 0), without recursion."""
    deepest = 0
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        children: Iterable[Any]
        if isinstance(item, Mapping):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_NESTING + 1:
            break
        stack.extend((child, depth + 1) for child in children)
    return deepest


def check_nesting(data: Any, source: str, key: str | None = None, top: int = 0) -> None:
    """Refuse input whose tables and arrays nest deeper than :data:`MAX_NESTING` levels."""
    if nesting_depth(data) > MAX_NESTING + top:
        raise InputError(f"tables or arrays nest deeper than {MAX_NESTING} levels", key=key, source=source)


def parse_override(text: str) -> tuple[str, str, object]:
    """Parse ``section.key=VALUE`` into ``(section, key, value)``.

    VALUE is read as a TOML value (``1e-3``, ``"rigid"``, ``true``,
    ``[1, 2]``); a bare word that is no TOML value is taken as a string.
    """
    if "=" not in text:
        raise InputError(f"expected section.key=VALUE, got {show(text)}", source=SET_SOURCE)
    left, _, right = text.partition("=")
    dotted = left.strip()
    section, dot, key = dotted.partition(".")
    section, key = section.strip(), key.strip()
    if not dot or not section or not key:
        raise InputError(f"expected section.key=VALUE (e.g. loading.q=1e-3), got {show(text)}", source=SET_SOURCE)
    value_text = right.strip()
    if not value_text:
        raise InputError("missing value after '='", key=f"{clean_name(section)}.{clean_name(key)}", source=SET_SOURCE)
    dotted = f"{clean_name(section)}.{clean_name(key)}"
    try:
        value = parse_value(value_text)
    except InputError as err:
        raise InputError(err.message, key=dotted, source=SET_SOURCE) from None
    check_nesting(value, SET_SOURCE, f"{clean_name(section)}.{clean_name(key)}")
    return section, key, value


def flatten(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """A [sweep] table with nested tables flattened to dotted keys."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def apply_changes(data: Mapping, changes: Mapping[str, Any]) -> dict:
    """A copy of case ``data`` with dotted keys set (None removes a key).

    Setting ``loading.q`` removes ``loading.omega`` and ``[experiment]``
    (unless also set; with ``experiment.gravity`` only the keys that convert
    omega); setting ``loading.omega`` removes ``loading.q``.
    """
    out = copy.deepcopy(dict(data))
    if isinstance(out.get("sweep"), Mapping):
        out["sweep"] = flatten(out["sweep"])
    keys = set(changes)
    loading = out.get("loading")
    if changes.get("loading.q") is not None:
        if isinstance(loading, dict) and "loading.omega" not in keys:
            loading.pop("omega", None)
        experiment = out.get("experiment")
        if any(k.startswith("experiment.") for k in keys):
            experiment = None  # set together with q: kept as given
        if isinstance(experiment, dict) and "gravity" in experiment:  # keep the grains' weight
            for key in ("cell_radius", "band_height"):
                experiment.pop(key, None)
        elif experiment is not None:
            out.pop("experiment", None)
    if changes.get("loading.omega") is not None and isinstance(loading, dict) and "loading.q" not in keys:
        loading.pop("q", None)
    for dotted, value in changes.items():
        section, dot, key = dotted.partition(".")
        if not dot or not section or not key:
            raise InputError("expected a dotted name section.key", key=clean_name(dotted))
        table = out.setdefault(section, {})
        if not isinstance(table, dict):
            raise InputError(
                f"cannot set {clean_name(key)!r}: [{clean_name(section)}] is {describe(table)}, not a table",
                key=clean_name(section),
            )
        if value is None:
            table.pop(key, None)
        else:
            table[key] = value
    return out


def overridden(data: Mapping, overrides: Iterable[str]) -> tuple[dict, frozenset[str]]:
    changes: dict[str, Any] = {}
    for text in overrides:
        section, key, value = parse_override(text)
        changes[f"{section}.{key}"] = value
    try:
        return apply_changes(data, changes), frozenset(changes)
    except InputError as err:
        raise locate(err, SET_SOURCE, frozenset(), SET_SOURCE) from None


def _printed(dotted: str) -> str:
    """A changed ``section.key`` as errors print it (each part through :func:`clean_name`)."""
    section, dot, key = dotted.partition(".")
    return f"{clean_name(section)}{dot}{clean_name(key)}"


def _changes(key: str, changed: frozenset[str]) -> bool:
    return _changed_key(key, changed) is not None


def _changed_key(key: str, changed: frozenset[str]) -> str | None:
    """The changed key that ``key`` names (``key`` itself, a key of a section ``key``, or the
    table ``key`` is an entry of: ``loading.schedule`` for ``loading.schedule[2].q``), or None."""
    if not key:
        return None
    printed = sorted(_printed(c) for c in changed)
    if key in printed or any(key.startswith(c + "[") for c in printed):
        return key
    return next((c for c in printed if c.startswith(key + ".")), None)


def locate(err: InputError, source: str, changed: frozenset[str], changed_source: str) -> InputError:
    """``err`` attributed to ``changed_source`` if its key was changed, else ``source``.

    A rule between keys (:class:`~shearband.errors.CrossKeyError`) is
    attributed to ``changed_source`` when any key it involves was changed, and
    then names that key, and the rule's own key (from ``source``) before the
    message, which is about that key: ``--set: loading.strain: output.every
    (from case.toml): must be <= loading.strain = ...``.
    """
    located = type(err).__new__(type(err))
    located.__dict__.update(err.__dict__)
    key = err.key or ""
    hit = _changes(key, changed)
    if not hit:
        involved = [c for k in getattr(err, "involved", ()) if (c := _changed_key(k, changed)) is not None]
        if involved:
            hit = True
            located.key = involved[0]
            if key:
                located.message = f"{key} (from {source}): {err.message}"
    located.source = changed_source if hit else source
    located.args = (str(located),)
    return located
