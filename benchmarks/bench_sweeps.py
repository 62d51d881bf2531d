"""Whole studies: goal 5 (the rheometer sweep against the scipy script) and the shipped sweeps' wall times.

**Goal 5** (``rheometer``): ``cases/sweeps/rheometer.toml`` as ``shearband
sweep --workers 2`` (one whole process, start-up included) against the same
points run by ``peers/scipy_mol.py`` (scipy's BDF, rtol 1e-5, the same
settling rule: steady or the strain cap) on a pool of 2 processes, side by
side.  Default size: sand, tapping off, omega = 0.1, 1, 10 rad/s, strain cap
3; ``--full``: the 36 points to strain 20.  Accuracy: each point's settled
(or final) band width and dilation against the same point run by shearband at
rtol 1e-7 (rodas4p), relative, with floors of one cell and 0.01 grain
diameters.  Verdict: scipy_mol / shearband at least 10, both within 0.3 %.

**Studies** (``studies``, the timing lines of docs/studies.md): each shipped
sweep as one whole ``shearband sweep --workers 2 --quiet`` process, start-up
included; default: ``band_life`` and ``deformation_map`` with
``--set layer.cells=50`` (the figure's run); ``--full``: every sweep of
``cases/sweeps/`` as shipped.
"""

from __future__ import annotations

import csv
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import harness
import pytest
from peers import scipy_mol

import shearband

RHEOMETER = harness.ROOT / "cases" / "sweeps" / "rheometer.toml"
SMALL = ['sweep.material.preset=["sand"]', 'sweep.tapping.preset=["off"]', "sweep.loading.omega=[0.1, 1.0, 10.0]"]
SCIPY_RTOL = 1e-5


def rheometer_sets(full: bool) -> list[str]:
    return [] if full else [*SMALL, "loading.strain=3.0"]


def settled_values(summary: dict) -> tuple[float, float]:
    """The settled (or final) band width and dilation of a point's summary (W = L without a band)."""
    seg = summary["segments"]["by_segment"][0]
    width = seg["band_width"] if seg["settled"] else seg["final_band_width"]
    dilation = seg["dilation"] if seg["settled"] else seg["final_dilation"]
    return (float(width) if width is not None else math.nan), float(dilation)


def error(value: tuple[float, float], reference: tuple[float, float], dy: float) -> float:
    w, d = value
    w_ref, d_ref = reference
    return max(abs(w - w_ref) / max(abs(w_ref), dy), abs(d - d_ref) / max(abs(d_ref), 0.01))


def scipy_point(args: tuple[str, list[str], int]) -> tuple[float, float]:
    path, sets, index = args
    case = shearband.load_sweep(path, sets).points[index].case
    out = scipy_mol.settle(case, SCIPY_RTOL)
    return out["band_width"], out["dilation"]


@pytest.fixture(scope="module")
def rheometer_reference(full, tmp_path_factory):
    """Every point's settled W and dilation at rtol 1e-7 (rodas4p), by point index."""
    out = tmp_path_factory.mktemp("reference") / "sweep"
    sets = rheometer_sets(full) + ['numerics.stepper="rodas4p"', "numerics.rtol=1e-7", "numerics.atol=1e-11"]
    shearband.run_sweep(RHEOMETER, out, overrides=sets, workers=2)
    points = json.loads((out / "points.json").read_text())["points"]
    return [settled_values(json.loads((out / p["directory"] / "summary.json").read_text())) for p in points]


def bench_rheometer_shearband(benchmark, record, full, tmp_path, rheometer_reference):
    sets = rheometer_sets(full)
    out = tmp_path / "sweep"
    cmd = [harness.python(), "-m", "shearband", "sweep", str(RHEOMETER), "--out", str(out), "--workers", "2"]
    cmd += ["--quiet", "--force", *[arg for s in sets for arg in ("--set", s)]]
    numbers, _ = harness.pedantic(benchmark, lambda: harness.child(cmd), rounds=1)
    points = json.loads((out / "points.json").read_text())["points"]
    plan = shearband.load_sweep(RHEOMETER, sets)
    dy = plan.points[0].case.layer.width / plan.points[0].case.layer.cells
    values = [settled_values(json.loads((out / p["directory"] / "summary.json").read_text())) for p in points]
    worst = max(error(v, r, dy) for v, r in zip(values, rheometer_reference))
    record("rheometer", "shearband sweep", {**numbers, "points": len(points), "worst_error": worst, "sets": sets})


def bench_rheometer_scipy(benchmark, record, full, rheometer_reference):
    sets = rheometer_sets(full)
    plan = shearband.load_sweep(RHEOMETER, sets)
    jobs = [(str(RHEOMETER), sets, k) for k in range(len(plan.points))]
    dy = plan.points[0].case.layer.width / plan.points[0].case.layer.cells

    def pool() -> list[tuple[float, float]]:
        with ProcessPoolExecutor(2) as executor:
            return list(executor.map(scipy_point, jobs))

    numbers, outs = harness.pedantic(benchmark, pool, rounds=1)
    worst = max(error(v, r, dy) for v, r in zip(outs[0], rheometer_reference))
    record("rheometer", "scipy_mol", {**numbers, "points": len(jobs), "worst_error": worst, "rtol": SCIPY_RTOL})


def studies(full: bool) -> list[tuple[str, list[str]]]:
    if full:
        return [(p.stem, []) for p in sorted((harness.ROOT / "cases" / "sweeps").glob("*.toml"))]
    return [("band_life", []), ("deformation_map", ["layer.cells=50"])]


def pytest_generate_tests(metafunc):
    if "study" in metafunc.fixturenames:
        chosen = studies(bool(metafunc.config.getoption("--full")))
        metafunc.parametrize("study", chosen, ids=[name for name, _ in chosen])


def bench_study(benchmark, record, tmp_path, study):
    name, sets = study
    out = tmp_path / name
    cmd = [harness.python(), "-m", "shearband", "sweep", str(harness.ROOT / "cases" / "sweeps" / f"{name}.toml")]
    cmd += ["--out", str(out), "--workers", "2", "--quiet", "--force", *[a for s in sets for a in ("--set", s)]]
    numbers, _ = harness.pedantic(benchmark, lambda: harness.child(cmd), rounds=1)
    with open(Path(out) / "sweep.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    per_point = {r["directory"]: float(r["wall_time"]) for r in rows if r.get("wall_time")}
    record(
        "studies",
        name,
        {
            **numbers,
            "workers": 2,
            "sets": sets,
            "points": len(per_point),
            "point_wall_min": min(per_point.values()),
            "point_wall_max": max(per_point.values()),
        },
    )
