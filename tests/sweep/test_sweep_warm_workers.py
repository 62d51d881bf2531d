"""A sweep's worker process sets up once (imports, the compiled kernel, the chihat table of each
material, the homogeneous theory) before its first point; no point of the worker builds them again.
Checked by what the worker has imported and built (counters and caches), never by timing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from sweep_helpers import BASE, run_point_counted, setup_counts, write

from shearband.sweep.backend import Backend
from shearband.sweep.plan import load_sweep_plan
from shearband.sweep.point import warm_up

pytestmark = pytest.mark.system

#: Counters that a point which builds nothing leaves as they were.
BUILT = ("chihat_tables", "kernel_signatures", "kernel_compiled", "steady_tables")


def _plan(tmp_path: Path, rates: str) -> Any:
    """Sand, two chihat1 (two chihat tables), the rates ``rates``: the product of both."""
    return load_sweep_plan(
        write(tmp_path, BASE + f'[sweep]\n"material.chihat1" = [0.02, 0.025]\n"loading.q" = {rates}\n')
    )


def _jobs(plan: Any, out: Path, stop_event: str | None = None) -> list[dict[str, Any]]:
    return [
        {"case": p.case, "directory": str(out / f"p{p.index}"), "action": "start", "stop_event": stop_event}
        for p in plan.points
    ]


def _check_warm(before: dict[str, Any], after: dict[str, Any]) -> None:
    """``before`` (a point's start) shows a warmed process; ``after`` shows the point built nothing."""
    assert "shearband.run.directory" in before["modules"] and "shearband.io.vtk" in before["modules"]
    assert before["chihat_tables"] >= 2  # one per chihat1 of the sweep
    if "kernel_signatures" in before:  # the compiled kernel is in use
        assert before["kernel_signatures"] >= 1
    new = sorted(m for m in after["modules"] - before["modules"] if m.startswith(("shearband", "numba")))
    assert new == [], new
    assert {k: after[k] for k in BUILT if k in after} == {k: before[k] for k in BUILT if k in before}


def test_warm_up_builds_what_a_first_point_would_and_a_point_after_it_builds_nothing(tmp_path: Path) -> None:
    """In this process: warm_up for the sweep, then two points, each building nothing."""
    from shearband.sweep.point import run_point

    plan = _plan(tmp_path, "[1e-4, 1e-3]")
    assert warm_up([p.case for p in plan.points]) == 2  # two materials
    for job in _jobs(plan, tmp_path / "out"):
        before = setup_counts()
        result = run_point(job)
        assert result["code"] == 0, result
        _check_warm(before, setup_counts())


def test_each_pool_worker_is_warm_before_its_first_point(tmp_path: Path) -> None:
    """Two spawned pool workers, six points: every point, a worker's first included, starts in a
    process that has set up everything and builds nothing; some worker runs two or more."""
    plan = _plan(tmp_path, "[1e-4, 1e-3, 2e-3]")
    backend = Backend(2, None, warm=[p.case for p in plan.points])
    try:
        executor = backend.new_executor()
        results = [
            f.result(timeout=600)
            for f in [executor.submit(run_point_counted, job) for job in _jobs(plan, tmp_path / "out")]
        ]
    finally:
        backend.close()
    per_worker: dict[int, int] = {}
    for before, result, after in results:
        assert result["code"] == 0, result
        assert before["pid"] == after["pid"]
        per_worker[before["pid"]] = per_worker.get(before["pid"], 0) + 1
        _check_warm(before, after)
    assert max(per_worker.values()) >= 2 and sum(per_worker.values()) == 6


def test_a_dask_worker_is_warm_before_its_first_point(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    plan = _plan(tmp_path, "[1e-3]")
    backend = Backend(1, "local", warm=[p.case for p in plan.points])
    try:
        executor = backend.new_executor()
        results = [
            executor.submit(run_point_counted, job).result(timeout=600)
            for job in _jobs(plan, tmp_path / "out", backend.stop_event)
        ]
    finally:
        backend.close()
    assert results[0][0]["pid"] == results[1][0]["pid"]
    for before, result, after in results:
        assert result["code"] == 0, result
        _check_warm(before, after)
