"""Keep: the default numerics (and CVODE on the same rate) no slower than a baseline tree, side by side.

Needs ``--baseline PATH``, a checkout of the older code (e.g. ``git worktree
add /tmp/base b6c9021``; its kernel compiles into its own ``__pycache__`` on
the first round).  For each scene (N = 200 to strain 1 and N = 800 to 0.5;
``--full``: N = 200 to strain 2 and N = 3200 to strain 1) the integration in
memory by ``peers/integrate.py`` under each tree's code (``PYTHONPATH``),
alternately, three rounds each, the least wall time kept.  Verdict: this tree
/ baseline at most 1.05 (the noise allowed) for the default numerics; CVODE
on the project's rate (bordered GMRES, rtol 1e-5) is recorded beside it, so that
the ratio default / CVODE of each tree can be compared.
"""

from __future__ import annotations

import json
import os

import harness
import pytest

RUNNER = harness.ROOT / "benchmarks" / "peers" / "integrate.py"
METHODS = {"default": {}, "cvode bordered": {"stepper": "cvode", "rtol": 1e-5}}


def pytest_generate_tests(metafunc):
    if "base_scene" in metafunc.fixturenames:
        full = bool(metafunc.config.getoption("--full"))
        scenes = [(200, 2.0), (3200, 1.0)] if full else [(200, 1.0), (800, 0.5)]
        metafunc.parametrize("base_scene", scenes, ids=[f"N{n}-strain{e:g}" for n, e in scenes])


def integrate(tree, cells: int, strain: float, numerics: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [harness.python(), str(RUNNER), str(cells), repr(strain), json.dumps(numerics)]
    import subprocess

    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert str(tree) in out["module"], f"{out['module']} is not from {tree}"
    return out


@pytest.mark.parametrize("method", list(METHODS))
def bench_baseline(benchmark, record, request, base_scene, method):
    tree = request.config.getoption("--baseline")
    if tree is None:
        pytest.skip("give --baseline PATH (a checkout of the older code)")
    cells, strain = base_scene
    numerics = METHODS[method]
    old, new = [], []

    def pair() -> None:
        old.append(integrate(tree.resolve(), cells, strain, numerics)["wall"])
        new.append(integrate(harness.ROOT, cells, strain, numerics)["wall"])

    harness.pedantic(benchmark, pair, rounds=3)
    key = f"N={cells},strain={strain:g} {method}"
    record("baseline", key, {"old_wall": min(old), "new_wall": min(new), "baseline": str(tree)})
