"""Cost of one evaluation of the layer's rate and Jacobian: the compiled kernel against numpy.

::

    python postprocess/benchmark_kernel.py --out DIR [--cells 200 800 3200 12800] [--repeats 30]
                                           [--round 0.005] [--clock wall|cpu] [--first-call]
                                           [--format png|pdf|svg]

On a banded state of the benchmark scene's material (sand, no tapping,
elastic mu = 100, q_b = 1e-3, L = 50; ``chi = 0.08 + 0.12 exp(-(y - 25)^2 / 8)``
at ``s = 0.46``, every cell flowing, q over two decades), for each N, measured
side by side in this one process, the evaluations alternately, best of
``--repeats`` rounds (each round times enough calls to last about ``--round``
seconds; many short rounds, so that on a shared machine the best of them is a
quiet one), on the wall clock (``--clock wall``, the default: the threaded
variant spends CPU time on more than one thread) or the calling thread's CPU
clock (``--clock cpu``: the cost of a one-thread evaluation itself, which
other processes on a loaded machine do not add to):

* ``numpy, rate with derivatives``: the numpy rate as it was before the value-only
  rate (the source and rheology with their derivatives, then ``F``);
* ``numpy rate``: :meth:`LayerModel.rate` with ``kernel="numpy"`` (values only);
* ``numpy rate_and_jacobian``: ``F`` and the bordered Jacobian, numpy;
* ``compiled rate`` and ``compiled rate_and_jacobian``, ``1 thread`` and
  ``threads``: the same with the numba kernel (``kernel="compiled"``,
  compiled before the timing starts), its cell pass fixed on one thread or
  on numba's threads (a run picks the cheaper as it goes:
  :mod:`shearband.model.threads`).

With ``--first-call``, first: fresh processes time importing numba and the
first rate + Jacobian of a compiled model at N = 200 (the chihat table
built before), once with an empty ``NUMBA_CACHE_DIR`` (the kernel is
compiled, as on a machine's first run) and best of three with the kernel's
cache (what every later process pays).

Prints a table (microseconds per evaluation, and numpy / compiled ratios),
the load (``os.getloadavg``) before and after, and verdict lines (the
cheaper variant, and one thread alone) for the goal "rate plus Jacobian at N = 200 within 0.1 ms, at N = 3200 within 10x
its N = 200 cost"; writes ``DIR/benchmark_kernel.csv`` and
``DIR/benchmark_kernel.<format>``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import timeit
from collections.abc import Callable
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

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.params import make_parameters

WIDTH, Q_B, MU, STRESS = 50.0, 1e-3, 100.0, 0.46
#: (column, label): what is timed, in the table's order
EVALUATIONS = (
    ("numpy_rate_with_derivatives", "numpy, rate with derivatives (before)"),
    ("numpy_rate", "numpy rate"),
    ("numpy_rate_and_jacobian", "numpy rate_and_jacobian"),
    ("compiled_rate", "compiled rate, 1 thread"),
    ("compiled_rate_and_jacobian", "compiled rate_and_jacobian, 1 thread"),
    ("compiled_rate_threads", "compiled rate, threads"),
    ("compiled_rate_and_jacobian_threads", "compiled rate_and_jacobian, threads"),
)
#: the goal: rate + Jacobian at N = 200 within this (s), at N = 3200 within this many times that
GOAL_200, GOAL_GROWTH = 1e-4, 10.0


def banded_state(grid: Grid) -> np.ndarray:
    y = grid.centres
    return np.append(0.08 + 0.12 * np.exp(-((y - 0.5 * grid.width) ** 2) / 8.0), STRESS)


def evaluations(cells: int) -> dict[str, Callable[[], object]]:
    """The five evaluations at N = ``cells``, each a call without arguments."""
    p = make_parameters("sand", "off")
    grid = Grid(WIDTH, cells)
    models = {k: LayerModel(p, grid, ElasticLoading(Q_B, MU), kernel=k) for k in ("numpy", "compiled")}
    assert models["compiled"].kernel == "compiled", "numba is missing: nothing to compare"
    models["threads"] = LayerModel(p, grid, ElasticLoading(Q_B, MU), kernel="compiled")
    for key, variant in (("compiled", 0), ("threads", 1)):  # the variant fixed, not chosen
        models[key].threads = {False: Always(variant), True: Always(variant)}
    u = banded_state(grid)
    ref = models["numpy"]

    def rate_with_derivatives() -> object:  # the rate before the value-only path
        chi, s = ref.split(u)
        src = ref.source_terms(s, chi)
        return ref._assemble(u, 0.0, src.value, src.local.q)[0]

    np.testing.assert_allclose(rate_with_derivatives(), ref.rate(u, 0.0), rtol=1e-13, atol=0.0)
    return {
        "numpy_rate_with_derivatives": rate_with_derivatives,
        "numpy_rate": lambda: ref.rate(u, 0.0),
        "numpy_rate_and_jacobian": lambda: ref.rate_and_jacobian(u, 0.0),
        "compiled_rate": lambda: models["compiled"].rate(u, 0.0),
        "compiled_rate_and_jacobian": lambda: models["compiled"].rate_and_jacobian(u, 0.0),
        "compiled_rate_threads": lambda: models["threads"].rate(u, 0.0),
        "compiled_rate_and_jacobian_threads": lambda: models["threads"].rate_and_jacobian(u, 0.0),
    }


class Always:
    """A chooser (``LayerModel.threads``) that always runs one variant: 0 one thread, 1 numba's threads."""

    def __init__(self, variant: int) -> None:
        self.variant = variant

    def pick(self) -> int:
        return self.variant

    def record(self, variant: int, seconds: float) -> None:
        pass


CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}
_clock = CLOCKS["wall"]


def per_call(f: Callable[[], object], number: int) -> float:
    return timeit.Timer(f, timer=_clock).timeit(number=number) / number


def measure(cells: int, repeats: int, round_s: float) -> dict[str, float]:
    """Seconds per evaluation, best of ``repeats`` alternating rounds of about ``round_s`` each."""
    funcs = evaluations(cells)
    numbers = {}
    for key, f in funcs.items():  # warm up (and compile), then size each round
        f()
        numbers[key] = max(1, int(round_s / max(min(per_call(f, 3) for _ in range(3)), 1e-7)))
    best = {key: np.inf for key in funcs}
    for _ in range(repeats):
        for key, f in funcs.items():
            best[key] = min(best[key], per_call(f, numbers[key]))
    return best


#: A fresh process: the seconds to import numba, then to make a compiled model and evaluate it once.
FIRST_CALL = """
import time
start = time.perf_counter()
import numba
imported = time.perf_counter()
import numpy as np
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.params import make_parameters
from shearband.physics.chihat_table import chihat_table
p = make_parameters("sand", "off")
chihat_table(p)
m = LayerModel(p, Grid(50.0, 200), ElasticLoading(1e-3, 100.0))
ready = time.perf_counter()
m.rate_and_jacobian(np.append(np.full(200, 0.1), 0.3), 0.0)
print(imported - start, time.perf_counter() - ready)
"""


def first_call(cache_dir: str | None) -> tuple[float, float]:
    """(import numba, first rate + Jacobian) in seconds in a fresh process; ``cache_dir``: an
    empty ``NUMBA_CACHE_DIR`` (the kernel is compiled), else the kernel's own cache."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL], env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def report_first_calls() -> None:
    first_call(None)  # the kernel's cache filled
    with tempfile.TemporaryDirectory(prefix="shearband-numba-") as empty:
        cold = first_call(empty)
    warm = min((first_call(None) for _ in range(3)), key=lambda t: t[0] + t[1])
    print(
        f"a fresh process (load {load_text()}): the first on a machine (empty cache) imports "
        f"numba in {cold[0]:.2f} s and compiles the kernel in {cold[1]:.2f} s; a later one (best of 3) "
        f"imports numba in {warm[0]:.2f} s and loads the cached kernel in {warm[1]:.2f} s"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--cells", type=int, nargs="+", default=[200, 800, 3200, 12800], metavar="N")
    parser.add_argument("--repeats", type=int, default=30, help="best of this many rounds (default 30)")
    parser.add_argument(
        "--round", type=float, default=0.005, dest="round_s", help="seconds each round lasts (default 0.005)"
    )
    parser.add_argument(
        "--clock",
        choices=list(CLOCKS),
        default="wall",
        help="the wall clock (default) or the calling thread's CPU time (which does not "
        "count the other threads: the threads columns are then meaningless)",
    )
    parser.add_argument(
        "--first-call",
        action="store_true",
        help="also time a fresh process: importing numba, compiling or loading the kernel",
    )
    add_format_argument(parser)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.first_call:
        report_first_calls()
    global _clock
    _clock = CLOCKS[args.clock]
    load_before = os.getloadavg()
    rows = [{"cells": n, **measure(n, args.repeats, args.round_s)} for n in args.cells]
    load_after = os.getloadavg()

    print(
        f"per evaluation (us, {args.clock} clock), best of {args.repeats}; {os.cpu_count()} cores, "
        f"load (1, 5, 15 min) {load_text(load_before)} before, {load_text(load_after)} after"
    )
    print(
        f"{'N':>6} "
        + " ".join(f"{label:>22.22}" for _, label in EVALUATIONS)
        + f" {'rate: numpy/compiled':>21} {'jac: numpy/compiled':>20} {'before/compiled rate':>21}"
        f" {'jac: 1 thread/threads':>21}"
    )
    for r in rows:
        print(
            f"{r['cells']:>6} "
            + " ".join(f"{1e6 * r[key]:>22.1f}" for key, _ in EVALUATIONS)
            + f" {r['numpy_rate'] / r['compiled_rate']:>21.1f}"
            f" {r['numpy_rate_and_jacobian'] / r['compiled_rate_and_jacobian']:>20.1f}"
            f" {r['numpy_rate_with_derivatives'] / r['compiled_rate']:>21.1f}"
            f" {r['compiled_rate_and_jacobian'] / r['compiled_rate_and_jacobian_threads']:>21.2f}"
        )

    write_table(
        args.out / "benchmark_kernel.csv",
        rows,
        f"seconds per evaluation ({args.clock} clock); load "
        f"{load_text(load_before)} before, {load_text(load_after)} after",
    )
    print(verdict(rows))
    plot(rows, args.out / "benchmark_kernel", args.format)
    print(f"wrote {args.out / 'benchmark_kernel.csv'}")
    return 0


def verdict(rows: list[dict]) -> str:
    """Lines for the goal on the compiled rate + Jacobian: the variant the chooser would run
    (the cheaper of one thread and threads) and one thread alone."""
    lines = []
    for label, pick in (
        (
            "cheaper of 1 thread and threads",
            lambda r: min(r["compiled_rate_and_jacobian"], r["compiled_rate_and_jacobian_threads"]),
        ),
        ("1 thread", lambda r: r["compiled_rate_and_jacobian"]),
    ):
        by_n = {r["cells"]: pick(r) for r in rows}
        if 200 not in by_n or 3200 not in by_n:
            return "goal 1 (rate + Jacobian): not judged (needs N = 200 and N = 3200)"
        small, large = by_n[200], by_n[3200]
        ok = small <= GOAL_200 and large <= GOAL_GROWTH * small
        lines.append(
            f"goal 1 (rate + Jacobian, compiled, {label}): {'MET' if ok else 'NOT MET'}: N = 200 "
            f"{1e6 * small:.1f} us (goal <= {1e6 * GOAL_200:.0f} us), N = 3200 {1e6 * large:.1f} us = "
            f"{large / small:.1f}x N = 200 (goal <= {GOAL_GROWTH:g}x)"
        )
    return "\n".join(lines)


def plot(rows: list[dict], stem: Path, fmt: str) -> None:
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.9), layout="constrained")
    n = np.array([r["cells"] for r in rows], float)
    ax = axes[0]
    styles = ("v:", "o--", "s--", "o-", "s-", "^-", "D-")
    for (key, label), style in zip(EVALUATIONS, styles):
        ax.loglog(n, [r[key] for r in rows], style, label=label)
    ax.plot([200], [GOAL_200], "k*", ms=9, label="goal at N = 200")
    ax.plot(
        [3200],
        [GOAL_GROWTH * rows[0]["compiled_rate_and_jacobian"]] if rows[0]["cells"] == 200 else [],
        "k^",
        ms=6,
        label="goal at N = 3200",
    )
    ax.set_xlabel("cells N")
    ticks_at(ax.xaxis, n)
    ax.set_ylabel("time per evaluation (s)")
    ax.set_title("(a) per evaluation", loc="left")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=1)
    ax = axes[1]
    ax.semilogx(n, [r["numpy_rate"] / r["compiled_rate"] for r in rows], "o-", label="rate")
    ax.semilogx(
        n,
        [r["numpy_rate_and_jacobian"] / r["compiled_rate_and_jacobian"] for r in rows],
        "s-",
        label="rate_and_jacobian",
    )
    ax.semilogx(
        n, [r["numpy_rate_with_derivatives"] / r["compiled_rate"] for r in rows], "v:", label="rate: before / compiled"
    )
    ax.semilogx(
        n,
        [r["numpy_rate_and_jacobian"] / r["compiled_rate_and_jacobian_threads"] for r in rows],
        "D-",
        label="rate_and_jacobian, threads",
    )
    ticks_at(ax.xaxis, n)
    ax.set_xlabel("cells N")
    ax.set_ylabel("numpy / compiled")
    ax.set_ylim(bottom=0.0)
    ax.set_title("(b) speed-up", loc="left")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=1)
    save_figure(fig, stem, fmt)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
