"""The benchmarks' harness on pytest-benchmark: the scene as a fixture, records, verdicts, the results file.

Options: ``--full`` (the goals' full sizes; the default is minutes), ``--baseline PATH``
(a checkout of older code for the baseline benchmark), ``--results DIR`` (where the
results file goes; default ``benchmarks/results``), ``--no-results`` (write none).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

BENCHMARKS = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCHMARKS))  # harness and peers, for the benchmark modules

import harness  # noqa: E402

import shearband  # noqa: E402

RECORDS = pytest.StashKey[dict[str, dict[str, Any]]]()
LOAD = pytest.StashKey[list[float]]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("shearband benchmarks")
    group.addoption("--full", action="store_true", help="the goals' full sizes (default: a few minutes in all)")
    group.addoption("--baseline", type=Path, default=None, help="a checkout of older code (baseline benchmark)")
    group.addoption("--results", type=Path, default=harness.RESULTS, help="directory of the results file")
    group.addoption("--no-results", action="store_true", help="write no results file")


def pytest_configure(config: pytest.Config) -> None:
    config.stash[RECORDS] = {}
    config.stash[LOAD] = harness.load()


@pytest.fixture(scope="session")
def full(request: pytest.FixtureRequest) -> bool:
    """True with ``--full``: the sizes the goals name; False: the short default."""
    return bool(request.config.getoption("--full"))


@pytest.fixture(scope="session")
def scene():
    """The benchmark scene, ``cases/benchmark_scene.toml``, with a benchmark's cells, strain and numerics."""

    def make(cells: int, strain: float, numerics: dict[str, Any] | None = None, every: float | None = None):
        return shearband.load_case(harness.SCENE, harness.scene_sets(cells, strain, numerics, every))

    return make


@pytest.fixture(scope="session")
def record(request: pytest.FixtureRequest):
    """``record(goal, key, numbers)``: what a benchmark measured, for its goal's verdict and the results file."""
    records = request.config.stash[RECORDS]

    def add(goal: str, key: str, numbers: dict[str, Any]) -> None:
        if goal not in harness.GOALS:
            raise KeyError(f"unknown goal {goal!r}")
        records.setdefault(goal, {})[key] = numbers

    return add


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    measurements = config.stash[RECORDS]
    if not measurements:
        return
    terminalreporter.section("verdicts (ratios measured side by side in this run)")
    for verdict in harness.verdicts(measurements).values():
        terminalreporter.write_line(verdict.line)
    load = config.stash[LOAD]
    terminalreporter.write_line(f"load {load} before, {harness.load()} after, on {harness.machine()['cores']} cores")
    if not config.getoption("--no-results"):
        data = harness.results(
            ["python", "-m", "pytest", *config.invocation_params.args],
            "full" if config.getoption("--full") else "default",
            measurements,
            load,
            harness.load(),
        )
        path = harness.write_results(data, config.getoption("--results"))
        terminalreporter.write_line(f"wrote {path}")
