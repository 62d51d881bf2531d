"""Property test of the CLI: random ``--set`` values through ``check`` and ``run`` of a tiny case.

Every numeric key of the schema gets ordinary values, extremes (1e-300,
1e300, -0.0, 0, negatives, integers beyond 64 bits) and values of the wrong
type (strings, booleans, arrays, dates, nan/inf).  Whatever the value, the
CLI keeps the README's promises (see :func:`property_helpers.attack`): exit
0, 2 or 3 only; one stderr line on 2; no NaN/inf in the outputs of a 0;
``summary.json`` after a 3.  All in the slow tier: 150 examples, 2000 in the long
variant, and every numeric key at every boundary value.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from property_helpers import BOUNDARY_VALUES, NUMERIC_KEYS, TINY_CASE, attack, output_problems, overrides


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("property")
    (directory / "tiny.toml").write_text(TINY_CASE)
    return directory


def _problems(workspace: Path, sets: list[str]) -> list[str]:
    out = Path(tempfile.mkdtemp(dir=workspace)) / "run"
    try:
        return attack(workspace / "tiny.toml", out, sets)
    finally:
        shutil.rmtree(out.parent, ignore_errors=True)


def _attack(workspace: Path, sets: list[str]) -> None:
    problems = _problems(workspace, sets)
    assert not problems, f"--set {' --set '.join(sets)}:\n" + "\n".join(problems)


def test_the_tiny_case_runs_clean(workspace: Path) -> None:
    """The base of the property: with no override the tiny case finishes and its outputs are finite."""
    assert not _problems(workspace, [])
    assert {"layer.cells", "material.A", "tapping.rho", "numerics.dt", "output.strains"} <= dict(NUMERIC_KEYS).keys()


def test_a_refused_value_keeps_the_promises(workspace: Path) -> None:
    """A value ``check`` refuses: one line, exit 2 from both commands, nothing created."""
    assert not _problems(workspace, ["layer.cells=-1"])


def test_the_output_scan_sees_output_problems_values(workspace: Path) -> None:
    """The scan of a finished run's outputs is able to fail: a NaN in history.csv or summary.json is seen."""
    run = workspace / "scanned"
    assert not attack(workspace / "tiny.toml", run, []) and not output_problems(run)
    history = run / "history.csv"
    history.write_text(history.read_text().replace("\n0,0.0,", "\n0,nan,", 1))
    assert any(p.startswith("history.csv row 0: time = nan") for p in output_problems(run)), output_problems(run)
    summary = run / "summary.json"
    summary.write_text(summary.read_text().replace('"time": 20.0', '"time": Infinity', 1))
    assert any(p.startswith("summary.json: Infinity") for p in output_problems(run)), output_problems(run)


_SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


# No shrinking by default: a hang found costs its watchdog once, not once per shrink step.
@pytest.mark.slow
@settings(max_examples=150, phases=(Phase.explicit, Phase.generate), **_SETTINGS)
@given(sets=overrides)
def test_random_overrides_keep_the_promises(workspace: Path, sets: list[str]) -> None:
    _attack(workspace, sets)


@pytest.mark.slow
@settings(max_examples=2000, **_SETTINGS)
@given(sets=overrides)
def test_random_overrides_keep_the_promises_many(workspace: Path, sets: list[str]) -> None:
    _attack(workspace, sets)


@pytest.mark.slow
@pytest.mark.parametrize("key", [k for k, _ in NUMERIC_KEYS])
def test_every_numeric_key_at_its_boundaries(workspace: Path, key: str) -> None:
    """Each numeric key alone at each boundary value: every broken promise, all listed at once."""
    found = [f"--set {key}={value}: {p}" for value in BOUNDARY_VALUES for p in _problems(workspace, [f"{key}={value}"])]
    assert not found, "\n".join(found)
