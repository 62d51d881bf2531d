"""Wall time of ``shearband sweep`` on one and two local workers and on a Dask LocalCluster.

::

    python postprocess/benchmark_sweep.py --out DIR [--rates 20] [--strain 0.5] [--cells 100]
                                          [--skip-dask]

Writes a 40-point sweep (``--rates`` log-spaced rates ``q_b`` in
``[1e-5, 1e-1]`` times tapping off/on; the localizing sand layer with
``L = 50``, ``N = --cells`` and a seeded band, up to nominal strain
``--strain``) to ``DIR/benchmark_sweep.toml`` and runs it, one configuration
after the other, as a user would:

* ``--workers 1`` (the points in turn, in one process),
* ``--workers 2`` (a pool of two spawned processes),
* ``--scheduler local --workers 2`` (a Dask LocalCluster of two worker processes).

Each configuration is ``python -m shearband sweep ... --force`` in a
subprocess, timed end to end with ``time.perf_counter`` (start-up, imports and
the cluster's start included).  The points' own wall times (``sweep.csv``)
are summed to give the work done; the speed-up is the one-worker wall time
over the configuration's, measured side by side on this machine, and the
efficiency is speed-up / workers.  Each configuration's ``sweep.csv`` must
equal the one-worker table in every column but ``wall_time`` (the same
runs), which the script checks.  The load average before and after each
configuration is recorded: other work on the machine slows the parallel
runs most.

Writes ``DIR/benchmark_sweep.csv`` and ``DIR/benchmark_sweep.<format>`` (wall time
and speed-up per configuration) and prints the table.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from pathlib import Path

from _common import ROOT, add_format_argument, save_figure_as, setup_matplotlib

from shearband.io.layout import SWEEP_TABLE

COLUMNS = [
    "config",
    "workers",
    "scheduler",
    "points",
    "finished",
    "wall_time_s",
    "point_wall_sum_s",
    "speedup",
    "efficiency",
    "same_results",
    "load_before",
    "load_after",
]
CONFIGS = [("1 worker", 1, None), ("2 workers", 2, None), ("dask local, 2 workers", 2, "local")]

CASE = """\
# The benchmark sweep of postprocess/benchmark_sweep.py.
[material]
preset = "sand"

[layer]
width = 50.0
cells = {cells}

[loading]
q = 1e-3
strain = {strain}

[initial]
chi = 0.1
perturbation = 0.1
center = 25.0
width = 2.0

[output]
every = {every}

[sweep]
"loading.q" = {{ log = [1e-5, 1e-1, {rates}] }}
"tapping.preset" = ["off", "on"]
"""


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def without_wall(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k != "wall_time"} for row in rows]


def run(sweep: Path, out: Path, workers: int, scheduler: str | None) -> tuple[float, int]:
    command = [
        sys.executable,
        "-m",
        "shearband",
        "sweep",
        str(sweep),
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--force",
    ]
    if scheduler:
        command += ["--scheduler", scheduler]
    start = time.perf_counter()
    result = subprocess.run(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - start
    if result.stderr.strip():
        print(result.stderr.strip(), file=sys.stderr)
    return elapsed, result.returncode


def plot(rows: list[dict[str, object]], path: Path) -> None:
    plt = setup_matplotlib()
    names = [str(r["config"]) for r in rows]
    fig, (left, right) = plt.subplots(1, 2, figsize=(7.0, 3.0), layout="constrained")
    left.bar(names, [float(r["wall_time_s"]) for r in rows], color="tab:blue")
    left.set_ylabel("wall time of the sweep (s)")
    right.bar(names, [float(r["speedup"]) for r in rows], color="tab:green")
    right.axhline(1.0, color="k", lw=0.8)
    right.axhline(2.0, color="k", lw=0.8, ls=":")
    right.set_ylabel("speed-up over 1 worker")
    for axis in (left, right):
        axis.tick_params(axis="x", labelrotation=30)
        plt.setp(axis.get_xticklabels(), ha="right", rotation_mode="anchor")
    points = rows[0]["points"]
    fig.suptitle(f"shearband sweep: {points} points, measured side by side")
    save_figure_as(fig, path, quiet=True)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--rates", type=int, default=20)
    parser.add_argument("--strain", type=float, default=0.5)
    parser.add_argument("--cells", type=int, default=100)
    parser.add_argument("--skip-dask", action="store_true", help="leave out the Dask LocalCluster")
    add_format_argument(parser)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    sweep = args.out / "benchmark_sweep.toml"
    sweep.write_text(CASE.format(cells=args.cells, strain=args.strain, every=args.strain / 10, rates=args.rates))
    configs = [c for c in CONFIGS if not (args.skip_dask and c[2])]
    rows: list[dict[str, object]] = []
    reference: list[dict[str, str]] | None = None
    for index, (name, workers, scheduler) in enumerate(configs):
        before = os.getloadavg()[0]
        out = args.out / f"config_{index}"
        elapsed, code = run(sweep, out, workers, scheduler)
        table = read_table(out / SWEEP_TABLE)
        finished = sum(r["status"] == "finished" for r in table)
        if reference is None:
            reference = table
        base = float(rows[0]["wall_time_s"]) if rows else elapsed
        rows.append(
            {
                "config": name,
                "workers": workers,
                "scheduler": scheduler or "",
                "points": len(table),
                "finished": finished,
                "wall_time_s": elapsed,
                "point_wall_sum_s": sum(float(r["wall_time"] or 0.0) for r in table),
                "speedup": base / elapsed,
                "efficiency": base / elapsed / workers,
                "same_results": without_wall(table) == without_wall(reference),
                "load_before": before,
                "load_after": os.getloadavg()[0],
            }
        )
        print(f"{name}: {elapsed:.1f} s (exit {code}, {finished}/{len(table)} finished)", flush=True)
    with open(args.out / "benchmark_sweep.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, args.out / f"benchmark_sweep.{args.format}")
    print(f"\n{'config':<24}{'wall (s)':>10}{'sum pts (s)':>13}{'speed-up':>10}{'effic.':>8}{'same':>6}{'load':>12}")
    for r in rows:
        print(
            f"{r['config']:<24}{r['wall_time_s']:>10.1f}{r['point_wall_sum_s']:>13.1f}"
            f"{r['speedup']:>10.2f}{r['efficiency']:>8.2f}{str(r['same_results']):>6}"
            f"{r['load_before']:>6.1f}-{r['load_after']:<5.1f}"
        )
    print(f"\nwrote {args.out / 'benchmark_sweep.csv'} and {args.out / f'benchmark_sweep.{args.format}'}")
    return 0 if all(r["same_results"] and r["finished"] == r["points"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
