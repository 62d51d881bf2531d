"""Goal 2, the fixed cost of a run: its whole process minus its run loop, against importing numpy and scipy.

Side by side, best of five each: ``python -c "import numpy, scipy.integrate"``
and ``shearband run`` (whole process, wall) of the benchmark scene at N = 200 to
strain 2 and of ``cases/sand_localizing.toml`` (default size: to strain 0.2),
less the run loop's own ``summary.json`` ``run.wall_time_s``.  The kernel's
cache is warm (a first run fills it).  Verdict: at most 1.3x the import.
"""

from __future__ import annotations

import json

import harness
import pytest

ROUNDS = 5
IMPORT = "python -c import numpy, scipy.integrate"


def bench_import_numpy_scipy(benchmark, record):
    cmd = [harness.python(), "-c", "import numpy, scipy.integrate"]
    harness.child(cmd)
    numbers, _ = harness.pedantic(benchmark, lambda: harness.child(cmd), rounds=ROUNDS)
    record("fixed_cost", IMPORT, numbers)


@pytest.mark.parametrize("which", ["benchmark scene N=200 strain 2", "sand_localizing"])
def bench_run_fixed_cost(benchmark, record, full, tmp_path, which):
    if which == "sand_localizing":
        case, sets = harness.ROOT / "cases" / "sand_localizing.toml", [] if full else ["loading.strain=0.2"]
    else:
        case, sets = harness.SCENE, harness.scene_sets(200, 2.0)
    out = tmp_path / "run"
    cmd = [harness.python(), "-m", "shearband", "run", str(case), "--out", str(out), "--force", "--quiet"]
    cmd += [arg for s in sets for arg in ("--set", s)]
    harness.child(cmd)  # the kernel's cache, warm
    fixed = []

    def once():
        wall, cpu, _ = harness.child(cmd)
        loop = float(json.loads((out / "summary.json").read_text())["run"]["wall_time_s"])
        fixed.append(wall - loop)
        return wall

    numbers, _ = harness.pedantic(benchmark, once, rounds=ROUNDS)
    record("fixed_cost", f"shearband run {which}", {**numbers, "fixed_wall": min(fixed), "sets": sets})
