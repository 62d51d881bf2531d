"""Goal 1, the first run: the README's first command on an empty kernel cache against a warm one.

Each run is the whole ``shearband run cases/sand_localizing.toml`` process
(default size: to strain 0.2; ``--full``: the case as shipped), its compiled
kernel cached under ``NUMBA_CACHE_DIR``: a fresh empty directory for the cold
run, the directory the cold run filled for the warm ones.  Verdict: the cold
run costs at most 3 s more than the warm one, and says in a line on stderr
that it compiles (the warm one does not).
"""

from __future__ import annotations

import os

import harness

CASE = harness.ROOT / "cases" / "sand_localizing.toml"


def says_compiling(stderr: str) -> bool:
    return any("compil" in line.lower() for line in stderr.splitlines())


def bench_first_run(benchmark, record, full, tmp_path):
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    sets = [] if full else ["--set", "loading.strain=0.2"]

    def run(k: int) -> tuple[float, float, str]:
        cmd = [harness.python(), "-m", "shearband", "run", str(CASE), "--out", str(tmp_path / f"run{k}"), *sets]
        return harness.child([*cmd, "--force"], env=env)

    cold_wall, cold_cpu, cold_err = run(0)  # the cache directory is empty: the kernel compiles
    calls = iter(range(1, 100))
    numbers, outs = harness.pedantic(benchmark, lambda: run(next(calls)), rounds=3)
    record(
        "first_run",
        "run",
        {
            "command": f"shearband run {CASE.name} {' '.join(sets)}".strip(),
            "cold_wall": cold_wall,
            "cold_cpu": cold_cpu,
            "warm_wall": numbers["wall"],
            "warm_cpu": min(out[1] for out in outs),
            "cold_says_so": says_compiling(cold_err),
            "warm_says_so": any(says_compiling(out[2]) for out in outs),
        },
    )
