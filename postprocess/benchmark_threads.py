"""The kernel's cell pass on one thread, on numba's threads, and as the chooser picks: idle and busy.

::

    python postprocess/benchmark_threads.py --out DIR [--cells 200 800 3200 12800] [--rounds 30]
                                            [--format png|pdf|svg]

On the banded state of ``benchmark_kernel.py`` (the benchmark scene's
material, every cell flowing), for each N, three models side by side in this
one process, the rate and Jacobian (``LayerModel.rate_and_jacobian``)
evaluated in alternating rounds:

* ``1 thread``: the cell pass fixed on one thread;
* ``threads``: fixed on numba's threads (``NUMBA_NUM_THREADS``, by default
  the cores);
* ``chooser``: as a run has it (:mod:`shearband.model.threads`), picking by
  the wall times it measures.

Twice: with the machine as it is (``idle``), then with one busy process per
core but one started beside it (``busy``: a pure-Python loop each, the other
cores taken as on a machine shared with another job).  The cost is the
**mean** wall time per evaluation over ``--rounds`` rounds (a best-of would
hide the rounds in which a thread lost its core, which is the point here).

Prints a table (microseconds per evaluation; the chooser against the better
of the two fixed variants) with the load before and after, and one verdict
line: the chooser within 25 % of the better variant in every row; writes
``DIR/benchmark_threads.csv`` and ``DIR/benchmark_threads.<format>``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    add_format_argument,
    load_text,
    save_figure,
    setup_matplotlib,
    ticks_at,
    write_table,
)
from benchmark_kernel import MU, Q_B, WIDTH, Always, banded_state

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.params import make_parameters

VARIANTS = ("1 thread", "threads", "chooser")
#: the verdict: the chooser's mean within this factor of the better fixed variant
WITHIN = 1.25


def _spin(stop: float) -> None:
    while time.time() < stop:
        pass


def models(cells: int) -> dict[str, LayerModel]:
    p = make_parameters("sand", "off")
    grid = Grid(WIDTH, cells)
    out = {name: LayerModel(p, grid, ElasticLoading(Q_B, MU), kernel="compiled") for name in VARIANTS}
    assert out["chooser"].kernel == "compiled", "numba is missing: nothing to compare"
    for name, variant in (("1 thread", 0), ("threads", 1)):
        out[name].threads = {False: Always(variant), True: Always(variant)}
    return out


def measure(cells: int, rounds: int) -> dict[str, float]:
    """Mean seconds per evaluation of each variant, ``rounds`` alternating rounds of ~10 ms."""
    ms = models(cells)
    u = banded_state(ms["chooser"].grid)
    for m in ms.values():  # compile or load, start the threads, and warm the chooser
        for _ in range(20):
            m.rate_and_jacobian(u, 0.0)
    start = time.perf_counter()
    ms["1 thread"].rate_and_jacobian(u, 0.0)
    number = max(1, int(0.01 / max(time.perf_counter() - start, 1e-6)))
    total = dict.fromkeys(VARIANTS, 0.0)
    for _ in range(rounds):
        for name, m in ms.items():
            start = time.perf_counter()
            for _ in range(number):
                m.rate_and_jacobian(u, 0.0)
            total[name] += time.perf_counter() - start
    return {name: total[name] / (rounds * number) for name in VARIANTS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--cells", type=int, nargs="+", default=[200, 800, 3200, 12800], metavar="N")
    parser.add_argument("--rounds", type=int, default=30, help="rounds per variant (default 30)")
    add_format_argument(parser)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from shearband.model.kernel import threads

    cores = os.cpu_count() or 1
    rows = []
    load_before = os.getloadavg()
    for machine in ("idle", "busy"):
        spinners = []
        if machine == "busy":
            stop = time.time() + 3600.0
            spinners = [multiprocessing.Process(target=_spin, args=(stop,), daemon=True) for _ in range(cores - 1)]
            for proc in spinners:
                proc.start()
        try:
            for n in args.cells:
                rows.append({"machine": machine, "cells": n, **measure(n, args.rounds)})
                print(f"  {machine} N = {n} done", flush=True)
        finally:
            for proc in spinners:
                proc.terminate()
                proc.join()
    load_after = os.getloadavg()

    print(
        f"rate + Jacobian, mean wall time per evaluation (us), {args.rounds} rounds; {cores} cores, "
        f"{threads()} numba threads; load {load_text(load_before)} before, {load_text(load_after)} after "
        f"(busy: {cores - 1} spinning processes beside it)"
    )
    print(f"{'machine':>8} {'N':>6} " + " ".join(f"{v:>10}" for v in VARIANTS) + f" {'chooser / better':>17}")
    worst = 0.0
    for r in rows:
        better = min(r["1 thread"], r["threads"])
        worst = max(worst, r["chooser"] / better)
        r["chooser_over_better"] = r["chooser"] / better
        print(
            f"{r['machine']:>8} {r['cells']:>6} "
            + " ".join(f"{1e6 * r[v]:>10.1f}" for v in VARIANTS)
            + f" {r['chooser'] / better:>17.2f}"
        )
    print(
        f"chooser within {WITHIN:g}x of the better fixed variant everywhere: {'YES' if worst <= WITHIN else 'NO'} "
        f"(worst {worst:.2f}x)"
    )
    write_table(
        args.out / "benchmark_threads.csv",
        rows,
        f"mean wall seconds per evaluation; load {load_text(load_before)} before, {load_text(load_after)} after",
    )
    plot(rows, args.out / "benchmark_threads", args.format)
    print(f"wrote {args.out / 'benchmark_threads.csv'}")
    return 0


def plot(rows: list[dict], stem: Path, fmt: str) -> None:
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.7), layout="constrained", sharey=True)
    for ax, machine in zip(axes, ("idle", "busy")):
        sel = [r for r in rows if r["machine"] == machine]
        n = np.array([r["cells"] for r in sel], float)
        for v, style in zip(VARIANTS, ("o--", "s--", "^-")):
            ax.loglog(n, [r[v] for r in sel], style, label=v)
        ticks_at(ax.xaxis, n)
        ax.set_xlabel("cells N")
        ax.set_title(f"({'a' if machine == 'idle' else 'b'}) {machine} machine", loc="left")
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("mean time per rate + Jacobian (s)")
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    save_figure(fig, stem, fmt)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
