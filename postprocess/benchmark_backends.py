"""Wall time of the solver back ends against the number of cells N.

::

    python postprocess/benchmark_backends.py --out DIR [--cells 100 400 1600 6400] [--strain S]

Runs the README's localizing sand case (``cases/sand_localizing.toml``) up to
a nominal strain ``S`` (default 0.02: the band forms and starts to widen) at
each N, with each back end side by side in this one process:

* ``native`` with its default stepper (adaptive),
* ``native`` with ``backward_euler`` (adaptive),
* ``fipy`` with its default stepper (adaptive; FiPy sweeps instead of Newton).

Each run is ``Simulation(case).run_in_memory()`` timed with
``time.perf_counter`` (no files are written: the fsync of the output would
dominate and is not the solver).  Small N are repeated and the best time is
kept (3 repeats for N <= 400, 2 for N <= 1600, else 1); FiPy, at ~10-30 ms a
sweep, runs once per N (``--fipy-repeats``), and can be capped to fewer N or a
shorter strain (``--fipy-cells``, ``--fipy-strain``).  Every back end first
does one short untimed run, so imports and caches are warm.

Writes ``DIR/benchmark_backends.csv`` (``backend, stepper, cells, steps,
wall_time, time_per_step``, then ``rejected, iterations, repeats, strain``;
``iterations`` counts Newton iterations or FiPy sweeps) and
``DIR/benchmark_backends.<format>`` (log-log time per run and per step against N,
with the fitted slopes), and prints the table and the slopes.  The time per
step of the native back end must grow at most like N (slope <= ~1: each
Newton iteration is one O(N) bordered tridiagonal solve); a slope above
``--max-slope`` (1.25) is reported and the script exits with status 1.

``--blas-threads K`` reruns the script with ``OPENBLAS_NUM_THREADS`` (and
``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``) set to K.  OpenBLAS threads a dot
product of more than 10000 entries; the bordered solve takes two such dots
per Newton iteration, and on a busy machine each threaded dot can wait for a
scheduler slice (measured here: 3.4-8 ms instead of 4 us at N = 25600), which
makes N > 10000 look superlinear.  ``--blas-threads 1`` measures the algorithm.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    LOCALIZING_CASE,
    add_format_argument,
    nice_log_ticks,
    save_figure_as,
    setup_matplotlib,
    slope,
    ticks_at,
    timed_run,
)

from shearband.case.validation import load_case
from shearband.run.simulation import Simulation
from shearband.solvers.registry import default_stepper

#: (backend, stepper) in the order they are run and shown.
BACKENDS = [("native", default_stepper("native")), ("native", "backward_euler"), ("fipy", default_stepper("fipy"))]
NATIVE = f"native {BACKENDS[0][1]}"
COLUMNS = [
    "backend",
    "stepper",
    "cells",
    "steps",
    "wall_time",
    "time_per_step",
    "rejected",
    "iterations",
    "repeats",
    "strain",
]


@dataclass
class Timing:
    backend: str
    stepper: str
    cells: int
    steps: int
    wall_time: float
    rejected: int
    iterations: int
    repeats: int
    strain: float

    @property
    def label(self) -> str:
        return f"{self.backend} {self.stepper}"

    @property
    def time_per_step(self) -> float:
        return self.wall_time / self.steps

    def row(self) -> dict[str, object]:
        return {
            "backend": self.backend,
            "stepper": self.stepper,
            "cells": self.cells,
            "steps": self.steps,
            "wall_time": f"{self.wall_time:.6g}",
            "time_per_step": f"{self.time_per_step:.6g}",
            "rejected": self.rejected,
            "iterations": self.iterations,
            "repeats": self.repeats,
            "strain": f"{self.strain:g}",
        }


def make_case(backend: str, stepper: str, cells: int, strain: float):
    return load_case(
        LOCALIZING_CASE,
        [
            f"layer.cells={cells}",
            f"loading.strain={strain}",
            f"output.every={strain}",
            f"numerics.backend={backend}",
            f"numerics.stepper={stepper}",
        ],
    )


def time_once(backend: str, stepper: str, cells: int, strain: float) -> tuple[float, int, int, int]:
    """Wall time of one run and its accepted steps, rejected steps and iterations."""
    _, state, wall = timed_run(Simulation(make_case(backend, stepper, cells, strain)))
    return wall, state.steps, state.rejected, state.newton_iterations


def default_repeats(cells: int) -> int:
    return 3 if cells <= 400 else 2 if cells <= 1600 else 1


def measure(backend: str, stepper: str, cells: int, strain: float, repeats: int) -> Timing:
    """Best wall time of ``repeats`` identical runs (the step counts are identical too)."""
    best = None
    for _ in range(repeats):
        wall, steps, rejected, iterations = time_once(backend, stepper, cells, strain)
        if best is None or wall < best[0]:
            best = (wall, steps, rejected, iterations)
    wall, steps, rejected, iterations = best
    return Timing(backend, stepper, cells, steps, wall, rejected, iterations, repeats, strain)


def fits(timings: list[Timing]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for label in dict.fromkeys(t.label for t in timings):
        rows = sorted((t for t in timings if t.label == label), key=lambda t: t.cells)
        n = [t.cells for t in rows]
        out[label] = {
            "run": slope(n, [t.wall_time for t in rows]),
            "step": slope(n, [t.time_per_step for t in rows]),
            "step_top": slope(n[-2:], [t.time_per_step for t in rows[-2:]]),
        }
    return out


def table(timings: list[Timing]) -> str:
    head = (
        f"{'backend':8} {'stepper':15} {'cells':>6} {'steps':>6} {'rejected':>8} {'iters':>6} "
        f"{'repeats':>7} {'wall_time [s]':>14} {'per step [ms]':>14}"
    )
    lines = [head, "-" * len(head)]
    for t in timings:
        lines.append(
            f"{t.backend:8} {t.stepper:15} {t.cells:6d} {t.steps:6d} {t.rejected:8d} {t.iterations:6d} "
            f"{t.repeats:7d} {t.wall_time:14.4f} {1e3 * t.time_per_step:14.3f}"
        )
    return "\n".join(lines)


def plot(timings: list[Timing], slopes: dict[str, dict[str, float]], path: Path) -> None:
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.8), layout="constrained")
    for label, marker in zip(slopes, "osd^v"):
        rows = sorted((t for t in timings if t.label == label), key=lambda t: t.cells)
        n = np.array([t.cells for t in rows], float)
        axes[0].loglog(
            n, [t.wall_time for t in rows], marker=marker, label=f"{label} (slope {slopes[label]['run']:.2f})"
        )
        axes[1].loglog(
            n, [t.time_per_step for t in rows], marker=marker, label=f"{label} (slope {slopes[label]['step']:.2f})"
        )
    all_n = np.array(sorted({t.cells for t in timings}), float)
    for ax, key in ((axes[0], "wall_time"), (axes[1], "time_per_step")):
        native = [getattr(t, key) for t in timings if t.label == NATIVE and t.cells == all_n[-1]]
        if native:  # an O(N) guide through the largest native run
            ax.loglog(all_n, native[0] * all_n / all_n[-1], "k:", lw=1, label="O(N)")
        ax.set_xlabel("cells N")
        ticks_at(ax.xaxis, all_n)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=1)
    axes[0].set_ylabel("wall time per run (s)")
    axes[1].set_ylabel("wall time per step (s)")
    axes[0].set_title("(a) per run", loc="left")
    axes[1].set_title("(b) per accepted step", loc="left")
    for ax in axes:
        nice_log_ticks(ax.yaxis)
    strain = timings[0].strain
    fig.suptitle(f"shearband back ends: {LOCALIZING_CASE.name} to strain {strain:g}")
    save_figure_as(fig, path, quiet=True)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--cells", type=int, nargs="+", default=[100, 400, 1600, 6400], metavar="N")
    parser.add_argument("--strain", type=float, default=0.02, help="nominal strain of each run (default 0.02)")
    parser.add_argument("--fipy-cells", type=int, nargs="+", metavar="N", help="N for fipy (default: --cells)")
    parser.add_argument("--fipy-strain", type=float, help="strain for fipy (default: --strain)")
    parser.add_argument("--fipy-repeats", type=int, default=1, help="repeats of each fipy run (default 1)")
    parser.add_argument("--no-fipy", action="store_true", help="leave the fipy back end out")
    parser.add_argument(
        "--max-slope", type=float, default=1.25, help="fail if the native time per step grows faster than N^max_slope"
    )
    parser.add_argument(
        "--blas-threads",
        type=int,
        metavar="K",
        help="rerun with OPENBLAS/OMP/MKL_NUM_THREADS = K (see the module docstring)",
    )
    add_format_argument(parser)
    args = parser.parse_args(argv)

    if args.blas_threads is not None and os.environ.get("OPENBLAS_NUM_THREADS") != str(args.blas_threads):
        env = dict(os.environ)
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env[name] = str(args.blas_threads)
        script_args = sys.argv[1:] if argv is None else list(argv)
        os.execve(sys.executable, [sys.executable, str(Path(__file__).resolve()), *script_args], env)
    if "OPENBLAS_NUM_THREADS" in os.environ:
        print(f"BLAS threads: OPENBLAS_NUM_THREADS = {os.environ['OPENBLAS_NUM_THREADS']}")

    backends = list(BACKENDS)
    if args.no_fipy:
        backends = [b for b in backends if b[0] != "fipy"]
        print("fipy: left out (--no-fipy)")
    elif importlib.util.find_spec("fipy") is None:
        backends = [b for b in backends if b[0] != "fipy"]
        print("fipy: not installed; skipped")
    fipy_cells = args.fipy_cells or args.cells
    fipy_strain = args.fipy_strain or args.strain
    if any(b[0] == "fipy" for b in backends):
        capped = "" if (fipy_cells == args.cells and fipy_strain == args.strain) else " (capped)"
        print(
            f"fipy: N = {fipy_cells}, strain {fipy_strain:g}, {args.fipy_repeats} run(s) per N{capped}; "
            f"FiPy is slow (~10-30 ms a sweep, several sweeps a step)"
        )

    timings: list[Timing] = []
    start = time.perf_counter()
    for backend, stepper in backends:
        is_fipy = backend == "fipy"
        strain = fipy_strain if is_fipy else args.strain
        cells = fipy_cells if is_fipy else args.cells
        time_once(backend, stepper, min(cells), strain / 20.0)  # warm-up, untimed
        for n in sorted(cells):
            repeats = args.fipy_repeats if is_fipy else default_repeats(n)
            t = measure(backend, stepper, n, strain, repeats)
            timings.append(t)
            print(
                f"  {t.label:23} N = {n:5d}: {t.steps:4d} steps, {t.wall_time:8.3f} s "
                f"({1e3 * t.time_per_step:.3f} ms/step, best of {repeats})",
                flush=True,
            )
    total = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "benchmark_backends.csv"
    with open(csv_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(t.row() for t in timings)
    slopes = fits(timings)
    png_path = args.out / f"benchmark_backends.{args.format}"
    plot(timings, slopes, png_path)

    print()
    print(table(timings))
    print()
    print("fitted slopes d log(time) / d log(N) over all N (last column: between the two largest N):")
    for label, s in slopes.items():
        print(f"  {label:23} per run {s['run']:5.2f}   per step {s['step']:5.2f}   per step, top {s['step_top']:5.2f}")
    native = slopes.get(NATIVE)
    code = 0
    if native is not None:
        verdict = (
            "O(N) per step: ok"
            if native["step"] <= args.max_slope
            else f"GROWS FASTER THAN O(N) (slope > {args.max_slope})"
        )
        print(
            f"native back end ({BACKENDS[0][1]}): time per step ~ N^{native['step']:.2f}, "
            f"time per run ~ N^{native['run']:.2f}"
            f" -> {verdict}"
        )
        code = 0 if native["step"] <= args.max_slope else 1
    print(f"wrote {csv_path} and {png_path} ({total:.0f} s of runs)")
    return code


if __name__ == "__main__":
    sys.exit(main())
