"""Pieces of the property test of the CLI: a tiny case, hostile ``--set`` values, the outcome checks.

:func:`attack` runs ``shearband check`` and ``shearband run`` in this process
(through :func:`shearband.cli.main`) with some ``--set`` overrides of a tiny
case and returns every broken promise of the README as one line each:

* the exit code is 0, 2 or 3;
* exit 2 is exactly one line on stderr, naming ``--set`` or the case file, and ``run`` creates nothing;
* ``run`` refuses (exit 2) what ``check`` refuses, and accepts what ``check`` accepts;
* no traceback and no Python warning on stderr;
* after exit 0 of ``run``: every output (``history.csv``, ``summary.json``,
  ``fields.pvd``, the ``.vtu`` frames) is present and holds only finite numbers,
  and the frames' ``chi`` and ``v`` (= V/V0) are positive;
* after exit 3 of ``run``: ``summary.json`` is there, readable, and does not say "finished";
* neither command takes longer than a watchdog (``run`` gets ``--max-wall``
  and must honour it, set-up included).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import signal
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

import meshio
import numpy as np
from hypothesis import strategies as st
from run_helpers import history_cell_ok

from shearband.case.schema import SCHEMA
from shearband.cli import main
from shearband.io import layout
from shearband.physics.observables import MISSING_COLUMNS

#: cases/sand_localizing.toml cut down to 16 cells and three frames (about 0.2 s to run).
TINY_CASE = """\
[material]
preset = "sand"

[tapping]
preset = "off"

[layer]
width = 100.0
cells = 16

[loading]
q = 1e-3
mode = "elastic"
mu = 300.0
strain = 0.02

[initial]
chi = 0.1
perturbation = 0.1
center = 50.0
width = 2.0

[transport]
c0 = 1.0
ell = 1.0

[numerics]
backend = "native"
stepper = "rodas4p"
rtol = 1e-4

[output]
every = 0.01
"""

#: ``run`` is given this wall-time limit (seconds); it must stop by then, set-up included.
MAX_WALL = 3.0
#: Seconds a command may take before it counts as hung (``run``: well beyond its wall-time limit,
#: so that a loaded machine does not make a slow set-up look like a hang).
WATCHDOG_CHECK = 30.0
WATCHDOG_RUN = MAX_WALL + 30.0

#: Every numeric key of the schema, ``section.key``, with its kind ("float", "int" or "floats").
NUMERIC_KEYS: tuple[tuple[str, str], ...] = tuple(
    (f"{section}.{key}", field.kind)
    for section, fields in SCHEMA.items()
    for key, field in fields.items()
    if field.kind in ("float", "int", "floats")
)

#: Extreme numbers, as they would be typed after ``--set key=``.
EXTREMES: tuple[str, ...] = (
    "0",
    "-0.0",
    "0.0",
    "-1",
    "-1e-300",
    "1e-300",
    "5e-324",
    "2.2250738585072014e-308",
    "1e300",
    "-1e300",
    "1.7976931348623157e308",
    "1e-12",
    "1e12",
    "1e19",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "1" + "0" * 400,
    "0.9999999999999999",
    "1.0000000000000002",
)

#: The extremes every key is tried at by the exhaustive (slow) test.
BOUNDARY_VALUES: tuple[str, ...] = (
    "0",
    "-0.0",
    "-1",
    "1e-300",
    "5e-324",
    "1e-12",
    "1e-3",
    "0.5",
    "5",
    "100",
    "1e12",
    "1e19",
    "1e300",
    "1.7976931348623157e308",
    "9223372036854775807",
    "1" + "0" * 400,
    '"abc"',
    "true",
    "[1, 2]",
    "nan",
    "-inf",
    "1e999",
)

#: Values of the wrong type (strings, booleans, arrays, tables, dates, non-finite floats).
WRONG_TYPES: tuple[str, ...] = (
    '"abc"',
    "abc",
    '"1.0"',
    "true",
    "false",
    "[]",
    "[1, 2]",
    "[[1]]",
    "{}",
    "{ a = 1 }",
    "nan",
    "inf",
    "-inf",
    "+nan",
    "1e999",
    "-1e999",
    "1979-05-27",
    "07:32:00",
    "''",
    "",
    " ",
    "0x10",
    "0o17",
    "0b11",
    "1_000",
    "1e",
    "--1",
    "1,5",
    "1.5.0",
    "\u221e",
)


#: Ordinary values: what a user might try for any key.
ordinary = st.one_of(
    st.floats(min_value=1e-4, max_value=1e3).map(repr),
    st.integers(min_value=0, max_value=64).map(str),
    st.sampled_from(("0.5", "0.1", "0.01", "0.2", "2.0", "1", "3", "10", "100", "0.9")),
)
#: Extremes: tiny, huge, signed zeros, negatives, any finite float, integers beyond 64 bits.
extreme = st.one_of(
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
)
#: Values of the wrong type, and arbitrary text.
wrong = st.one_of(st.sampled_from(WRONG_TYPES), st.text(max_size=6))

#: A scalar value: the listed extremes weigh as much as ordinary values (that is where defects live).
scalar_values = st.one_of(st.sampled_from(EXTREMES), ordinary, extreme, wrong)
#: A ``floats`` key (``output.strains``) gets a list as often as a scalar.
list_values = st.lists(st.one_of(ordinary, extreme), max_size=4).map(lambda v: "[" + ", ".join(v) + "]")


def value_for(kind: str) -> st.SearchStrategy[str]:
    """Text of a value for a key of this kind."""
    if kind == "floats":
        return st.one_of(list_values, scalar_values)
    return scalar_values


#: One override ``section.key=value``.
override = st.sampled_from(NUMERIC_KEYS).flatmap(lambda item: value_for(item[1]).map(lambda text: f"{item[0]}={text}"))
#: One or two overrides (one alone most often: a second one is usually refused first).
overrides = st.one_of(st.lists(override, min_size=1, max_size=1), st.lists(override, min_size=2, max_size=2))


class Hung(BaseException):
    """Raised by the watchdog (a BaseException, so that no ``except Exception`` swallows it)."""


@contextlib.contextmanager
def watchdog(seconds: float) -> Iterator[None]:
    """Raise :class:`Hung` in this (main) thread after ``seconds`` of wall time."""

    def expire(signum, frame):
        raise Hung()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def call(argv: Sequence[str], seconds: float) -> tuple[int | None, str]:
    """``shearband ARGV`` in this process: (exit code or None if it hung, stderr)."""
    err, out = io.StringIO(), io.StringIO()
    code: int | None
    try:
        with watchdog(seconds), contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(list(argv))
    except Hung:
        code = None
    return code, err.getvalue()


def first_line(text: str) -> str:
    return text.splitlines()[0] if text.strip() else "(no stderr)"


def _strict_json(path: Path) -> object:
    def refuse(name: str) -> float:
        raise ValueError(f"{name} in {path.name}")

    return json.loads(path.read_text(), parse_constant=refuse)


#: Cell fields that are positive in any state the model describes: the compactivity and the
#: volume ratio V/V0 (eq:V4 of docs/model.md; a layer of negative volume is not a result).
POSITIVE_FIELDS = ("chi", "v")


def output_problems(run_dir: Path) -> list[str]:
    """Where a finished run's outputs are missing, disagree on the frame count, hold NaN/inf or
    leave the model's range (chi, v > 0).  Empty when all is well.
    """
    found: list[str] = []
    history = run_dir / layout.HISTORY
    summary = run_dir / layout.SUMMARY
    pvd = run_dir / layout.PVD
    for path in (history, summary, pvd):
        if not path.is_file():
            found.append(f"{path.name} missing")
    rows = entries = -1
    if history.is_file():
        with history.open(newline="") as handle:
            table = list(csv.DictReader(handle))
            rows = len(table)
            for row in table:
                bad = [k for k, v in row.items() if not history_cell_ok(k, v)]
                if bad:
                    found.append(
                        f"{layout.HISTORY} row {row.get('frame')}: {', '.join(bad)} = "
                        f"{', '.join(str(row[k]) for k in bad)}"
                    )
                    break
    for path in (summary, run_dir / layout.MANIFEST):
        if path.is_file():
            try:
                _strict_json(path)
            except ValueError as err:
                found.append(f"{path.name}: {err}")
    if pvd.is_file():
        listed = list(ET.parse(pvd).getroot().iter("DataSet"))
        entries = len(listed)
        for entry in listed:
            if not math.isfinite(float(entry.get("timestep", "nan"))):
                found.append(f"{layout.PVD}: timestep {entry.get('timestep')}")
    frames = sorted((run_dir / layout.FRAMES_DIR).glob("*.vtu"))
    if not frames:
        found.append("no frames")
    if rows >= 0 and entries >= 0 and not rows == entries == len(frames):
        found.append(f"{rows} rows in {layout.HISTORY}, {entries} entries in {layout.PVD}, {len(frames)} frame files")
    before = len(found)
    for frame in frames:
        if len(found) > before:  # the first frame that breaks a rule is enough
            break
        mesh = meshio.read(frame)
        arrays = {"points": mesh.points}
        cells = {k: np.concatenate([np.ravel(b) for b in v]) for k, v in mesh.cell_data.items()}
        if "log10_q" in cells and "q" in cells:  # (NaN where q = 0: no rate to take the log of)
            cells["log10_q"] = np.where(cells["q"] == 0.0, 0.0, cells["log10_q"])
        arrays.update({f"cell {k}": v for k, v in cells.items()})
        # the frame's scalars as point arrays: NaN only where a value may be missing (no band, no theory)
        arrays.update(
            {f"point {k}": v for k, v in mesh.point_data.items() if not (k in MISSING_COLUMNS and np.all(np.isnan(v)))}
        )
        arrays.update({f"field {k}": v for k, v in mesh.field_data.items()})
        bad = [k for k, v in arrays.items() if not np.all(np.isfinite(np.asarray(v, dtype=float)))]
        if bad:
            found.append(f"{frame.name}: non-finite {', '.join(bad)}")
        for name in POSITIVE_FIELDS:
            values = np.concatenate([np.ravel(b) for b in mesh.cell_data.get(name, [])] or [np.ones(1)])
            if not np.all(values > 0):
                found.append(f"{frame.name}: {name} = {float(values.min())!r} (must be > 0)")
    return found


def attack(case: Path, out_dir: Path, sets: Sequence[str]) -> list[str]:
    """Run ``check`` then ``run`` with these overrides; the broken promises, one line each."""
    options = [a for item in sets for a in ("--set", item)]
    problems: list[str] = []
    results: dict[str, tuple[int | None, str]] = {}
    for command, extra, seconds in (
        ("check", [], WATCHDOG_CHECK),
        ("run", ["--out", str(out_dir), "--quiet", "--max-wall", repr(MAX_WALL)], WATCHDOG_RUN),
    ):
        code, err = call([command, str(case), *options, *extra], seconds)
        results[command] = (code, err)
        where = f"{command} -> {code}: {first_line(err)}"
        if code is None:
            limit = f" (given --max-wall {MAX_WALL:g})" if command == "run" else ""
            problems.append(f"{command}: still running after {seconds:g} s{limit}")
            continue
        if code not in (0, 2, 3):
            problems.append(f"exit code not 0, 2 or 3: {where}")
        if "Traceback" in err or "Warning" in err:
            problems.append(f"traceback or warning on stderr: {where}")
        if code == 2:
            if err.count("\n") != 1 or not err.endswith("\n"):
                problems.append(f"exit 2 with {err.count(chr(10))} stderr lines: {err!r}")
            elif "--set" not in err and str(case) not in err:
                problems.append(f"exit 2 names neither --set nor the case file: {where}")
    check_code, run_code = results["check"][0], results["run"][0]
    if check_code == 2 and run_code not in (2, None):
        problems.append(f"check refuses but run -> {run_code}: {first_line(results['run'][1])}")
    if check_code == 0 and run_code == 2:
        problems.append(f"check accepts but run refuses: {first_line(results['run'][1])}")
    if run_code == 2 and out_dir.exists():
        problems.append(f"run -> 2 but {out_dir.name}/ was created")
    if run_code == 0:
        problems.extend(f"run -> 0 but {p}" for p in output_problems(out_dir))
    if run_code == 3:
        summary = out_dir / layout.SUMMARY
        if not summary.is_file():
            problems.append(f"run -> 3 without {layout.SUMMARY}: {first_line(results['run'][1])}")
        else:
            try:
                status = _strict_json(summary).get("status")  # type: ignore[union-attr]
            except (ValueError, AttributeError) as err:
                problems.append(f"run -> 3, {layout.SUMMARY} unreadable: {err}")
            else:
                if status == "finished":
                    problems.append(f"run -> 3 but {layout.SUMMARY} says finished")
        if not results["run"][1].strip():
            problems.append("run -> 3 with nothing on stderr")
    return problems
