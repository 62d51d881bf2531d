"""Goal 3, integration against integration: the default numerics beside the peers at equal accuracy.

The benchmark scene (fixture ``scene``) at N = 200 to strain 1 and N = 800 to
strain 0.5 (``--full``: N = 200 to strain 2 and N = 3200 to strain 1), each
method in this process, its rtol ladder walked from loose to tight and stopped
at the first rung with W within 0.3 % of a time-converged run on the same grid
(the cheapest setting within 0.3 %); that rung is then timed, best of three
under 2 s.  The methods, each a benchmark of its own:

* ``default``: the default numerics (no ``[numerics]``);
* ``cvode sparse``: SUNDIALS CVODE (scikit-sundae, ``numerics.stepper = "cvode"``)
  on the project's rate (the compiled kernel, the one evaluation there is) with
  its exact sparse Jacobian factored by SuperLU_MT, what a user of CVODE would
  write (not above 1600 cells: SuperLU_MT aborted the process at N = 3200,
  "Storage for U columns exceeded");
* ``cvode bordered``: CVODE on the same rate, GMRES preconditioned by the O(N)
  bordered LU (the peer above 1600 cells);
* ``scipy_mol``: the plain scipy script, ``peers/scipy_mol.py``.

Verdicts: scipy_mol / default at least 20 (wall); default / CVODE on the
project's rate at most 0.5, in wall and in CPU time.
"""

from __future__ import annotations

import harness
import pytest
from peers import scipy_mol

from shearband.run.simulation import Simulation

LADDER = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5)
METHODS: dict[str, tuple[dict[str, object], str | None, tuple[float | None, ...]]] = {
    "default": ({}, None, (1e-2, 3e-3, 1e-3, 3e-4, None)),
    "cvode sparse": ({"stepper": "cvode"}, "sparse", LADDER),
    "cvode bordered": ({"stepper": "cvode"}, "bordered", LADDER),
    "scipy_mol": ({}, None, (3e-3, 1e-3, 3e-4, 1e-4, 1e-5, 1e-6)),
}
SPARSE_MAX_CELLS = 1600
SCENES = {False: [(200, 1.0), (800, 0.5)], True: [(200, 2.0), (3200, 1.0)]}
SHORT_RUN_S = 2.0


def pytest_generate_tests(metafunc):
    if "cells_strain" in metafunc.fixturenames:
        scenes = SCENES[bool(metafunc.config.getoption("--full"))]
        metafunc.parametrize("cells_strain", scenes, ids=[f"N{n}-strain{e:g}" for n, e in scenes])


def integrate(case, linear: str | None) -> dict[str, object]:
    """One in-process run: wall and CPU time of the integration, steps, W per frame."""
    import shearband.solvers.cvode as cvode

    saved = cvode.LINEAR
    cvode.LINEAR = linear or saved
    try:
        sim = Simulation(case)
        last = []
        (frames, wall, cpu) = harness.timed(lambda: sim.run_in_memory(last.append))
    finally:
        cvode.LINEAR = saved
    dy = case.layer.width / case.layer.cells
    return {
        "wall": wall,
        "cpu": cpu,
        "steps": last[-1].steps if last else 0,
        "strain": [round(f.strain, 6) for f in frames],
        "W": [harness.participation_width(f.fields["q"], dy) for f in frames],
    }


def run_method(scene, method: str, cells: int, strain: float, rtol: float | None) -> dict[str, object]:
    numerics, linear, _ = METHODS[method]
    if method == "scipy_mol":
        out, wall, cpu = harness.timed(lambda: scipy_mol.solve(scene(cells, strain), rtol))
        return {
            "wall": wall,
            "cpu": cpu,
            "steps": out["nfev"],
            "strain": [round(r[0], 6) for r in out["rows"]],
            "W": [r[1] for r in out["rows"]],
        }
    setting = dict(numerics) if rtol is None else {**numerics, "rtol": rtol, "atol": 1e-4 * rtol}
    return integrate(scene(cells, strain, setting or None), linear)


@pytest.fixture(scope="session")
def warm(scene):
    """The compiled kernel and CVODE, each called once before anything is timed."""
    for method in ("default", "cvode bordered"):
        run_method(scene, method, 20, 0.1, None)


@pytest.fixture(scope="session")
def reference(scene, full, request):
    """Time-converged W by strain per scene (rodas4p at a tight rtol; cached in pytest's cache)."""
    done: dict[tuple[int, float], dict[float, float]] = {}

    def get(cells: int, strain: float) -> dict[float, float]:
        if cells == 3200 and strain <= 1.0:
            return {e: w for e, w in harness.CONVERGED_W_3200.items() if e <= strain}
        rtol = 1e-8 if full else 1e-7
        key = f"shearband/reference/N{cells}-strain{strain:g}-rtol{rtol:g}"
        if (cells, strain) not in done:
            cached = request.config.cache.get(key, None)
            if cached is None:
                run = integrate(scene(cells, strain, {"stepper": "rodas4p", "rtol": rtol, "atol": 1e-4 * rtol}), None)
                cached = {str(e): w for e, w in zip(run["strain"], run["W"]) if e >= 0.1 - 1e-9}
                request.config.cache.set(key, cached)
            done[cells, strain] = {float(e): w for e, w in cached.items()}
        return done[cells, strain]

    return get


@pytest.mark.parametrize("method", list(METHODS))
def bench_integration(benchmark, record, scene, warm, reference, cells_strain, method):
    cells, strain = cells_strain
    if method == "cvode sparse" and cells > SPARSE_MAX_CELLS:
        pytest.skip("SuperLU_MT aborted the process at N = 3200; cvode bordered is the peer there")
    ref = reference(cells, strain)
    ladder = []
    chosen = None
    for rtol in METHODS[method][2]:
        run = run_method(scene, method, cells, strain, rtol)
        error = harness.w_error(run["strain"], run["W"], ref)
        ladder.append({"rtol": rtol, "wall": run["wall"], "cpu": run["cpu"], "error": error})
        if error <= min(harness.TARGETS):
            chosen = (rtol, run, error)
            break
    if chosen is None:
        record("peers", f"N={cells},strain={strain:g} {method}-unmet", {"ladder": ladder})
        pytest.fail(f"{method}: no rung of {METHODS[method][2]} within 0.3 % in W")
    rtol, run, error = chosen
    rounds = 3 if run["wall"] < SHORT_RUN_S else 1
    numbers, outs = harness.pedantic(benchmark, lambda: run_method(scene, method, cells, strain, rtol), rounds)
    record(
        "peers",
        f"N={cells},strain={strain:g} {method}",
        {**numbers, "rtol": rtol, "error": error, "steps": outs[0]["steps"], "ladder": ladder},
    )
