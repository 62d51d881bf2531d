"""Cost per step and the step controller: O(N) per accepted step, and the regrowth cap after a rejection.

**Per step** (``scaling``): the default numerics on the benchmark scene to
strain 0.05 (the band forms) at N = 200 .. 3200 (``--full``: to 12800), in
memory; wall time per accepted step.  Linear cost is a slope of log(time per
step) against log N of about 1 or less over N >= 800.

**Regrowth cap** (``controller``): rodas4p on the scene at N = 200 to strain 2
(``--full``: also N = 3200 to strain 1) at rtol 1e-2, 3e-3 and 1e-3, with the
controller as shipped and with its regrowth cap off
(``StepControl.regrowth_cap = None``): accepted steps, rejected attempts and
the wall time, side by side.
"""

from __future__ import annotations

from dataclasses import replace

import harness
import pytest

from shearband.run.simulation import Simulation


def pytest_generate_tests(metafunc):
    full = bool(metafunc.config.getoption("--full"))
    if "step_cells" in metafunc.fixturenames:
        cells = [200, 400, 800, 1600, 3200] + ([6400, 12800] if full else [])
        metafunc.parametrize("step_cells", cells, ids=[f"N{n}" for n in cells])
    if "control_scene" in metafunc.fixturenames:
        scenes = [(200, 2.0)] + ([(3200, 1.0)] if full else [])
        metafunc.parametrize("control_scene", scenes, ids=[f"N{n}-strain{e:g}" for n, e in scenes])


def run(case, change: dict[str, object] | None = None) -> dict[str, float]:
    sim = Simulation(case)
    if change:
        sim.integrator.control = replace(sim.integrator.control, **change)
    states = []
    sim.run_in_memory(states.append)
    return {"steps": states[-1].steps, "rejected": states[-1].rejected}


def bench_time_per_step(benchmark, record, scene, step_cells):
    Simulation(scene(20, 0.1)).run_in_memory()
    case = scene(step_cells, 0.05, every=0.01)
    counts = []
    numbers, _ = harness.pedantic(benchmark, lambda: counts.append(run(case)), rounds=3 if step_cells <= 800 else 1)
    steps = counts[0]["steps"]
    record("scaling", f"N={step_cells}", {**numbers, "steps": steps, "per_step": numbers["wall"] / steps})


@pytest.mark.parametrize("variant", ["cap", "no cap"])
@pytest.mark.parametrize("rtol", [1e-2, 3e-3, 1e-3])
def bench_regrowth_cap(benchmark, record, scene, control_scene, rtol, variant):
    cells, strain = control_scene
    case = scene(cells, strain, {"stepper": "rodas4p", "rtol": rtol, "atol": 1e-4 * rtol})
    change = {"regrowth_cap": None} if variant == "no cap" else None
    counts = []
    numbers, _ = harness.pedantic(benchmark, lambda: counts.append(run(case, change)), rounds=1)
    record("controller", f"N={cells},strain={strain:g} rtol={rtol:g} {variant}", {**numbers, **counts[0]})
