"""Cost of chihat(q): the per-call Newton inversion against the cached table.

::

    python postprocess/benchmark_chihat.py --out DIR [--cells 200 3200 12800] [--repeats 3]

Measured side by side in this one process, the two ways alternately, best
of ``--repeats``:

* the table's build (``_build_table`` with its cache cleared);
* per call, for N cells with rates log-uniform in [1e-12, 1] (a layer with
  a band), ``reciprocal_chihat_flow`` (what the source calls: w = 1/chihat and
  dw/dln q) with the Newton iteration in place of the table, and as shipped
  (the table), and the whole ``chi_source`` both ways;
* the localizing case (the benchmark scene, ``cases/benchmark_scene.toml``:
  sand, no tapping, elastic mu = 100, s_initial = 0, q_b = 1e-3, chi = 0.08
  with a seed 0.02 at y = 25 of width 2, L = 50; here N = 200, strain 2, a
  frame every 0.1) run in memory with ``Simulation``,
  with the Newton iteration and with the table, alternately; their steps,
  Newton iterations and final stress are printed too (the two agree to
  round-off).

"Newton" is :func:`shearband.physics.vft_inversion._exact_excess` (the iteration behind
``chihat_exact``) put in place of the table lookup for the duration of a
measurement.  Prints the times and the ratios Newton / table, and writes
``DIR/benchmark_chihat.csv`` and ``DIR/benchmark_chihat.<format>`` (``--format png|pdf|svg``).
"""

from __future__ import annotations

import argparse
import time
import timeit
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    add_format_argument,
    benchmark_case,
    save_figure_as,
    setup_matplotlib,
    ticks_at,
    timed_run,
    write_table,
)

from shearband.physics import chihat_table, vft
from shearband.physics.params import make_parameters
from shearband.physics.source import chi_source
from shearband.run.simulation import Simulation

SAND = make_parameters("sand", "off")
#: the run of the localizing case: the benchmark scene on N = 200 to strain 2
CASE_CELLS, CASE_STRAIN = 200, 2.0


@contextmanager
def newton_inversion() -> Iterator[None]:
    """Invert eq:vft by Newton's method on every call, as before the table."""
    table_excess = vft._excess
    vft._excess = vft._exact_excess
    try:
        yield
    finally:
        vft._excess = table_excess


def per_call(f: Callable[[], object], repeats: int) -> float:
    """Best time of one call of ``f`` over ``repeats`` rounds of timeit's autorange."""
    timer = timeit.Timer(f)
    best = np.inf
    for _ in range(repeats):
        number, total = timer.autorange()
        best = min(best, total / number)
    return best


def build_time(repeats: int) -> tuple[float, chihat_table.ChihatTable]:
    best = np.inf
    for _ in range(repeats):
        chihat_table._build_table.cache_clear()
        start = time.perf_counter()
        table = chihat_table.chihat_table(SAND)
        best = min(best, time.perf_counter() - start)
    return best, table


def case_run() -> dict[str, float]:
    """Wall time, steps, iterations and final stress of one run of the localizing case."""
    frames, state, wall = timed_run(Simulation(benchmark_case(CASE_CELLS, CASE_STRAIN)))
    return {
        "wall": wall,
        "steps": state.steps,
        "iterations": state.newton_iterations,
        "stress": frames[-1].stress,
        "frames": len(frames),
    }


def case_runs(repeats: int) -> dict[str, dict[str, float]]:
    """The case with Newton and with the table, alternately, ``repeats`` times; best wall times."""
    runs: dict[str, dict[str, float]] = {}
    for _ in range(repeats):
        for label, ctx in (("newton", newton_inversion), ("table", _nothing)):
            with ctx():
                run = case_run()
            if label not in runs or run["wall"] < runs[label]["wall"]:
                runs[label] = run
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--cells", type=int, nargs="+", default=[200, 3200, 12800], metavar="N")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many rounds (default 3)")
    add_format_argument(parser)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20140904)

    build, table = build_time(args.repeats)
    nodes = table.nodes
    print(f"table build: {1e3 * build:.1f} ms, {nodes} nodes ({table.rows.nbytes / 1024:.0f} KiB)")

    rows = []
    for n in args.cells:
        q = 10.0 ** rng.uniform(-12.0, 0.0, n)
        s = np.full(n, 0.45)
        chi = rng.uniform(0.1, 0.3, n)
        times = {}
        for _ in range(args.repeats):  # alternate, keep the best of each
            for label, ctx in (("newton", newton_inversion), ("table", _nothing)):
                with ctx():
                    for key, f in (
                        (f"w_{label}", lambda q=q: vft.reciprocal_chihat_flow(q, SAND)),
                        (f"source_{label}", lambda s=s, chi=chi: chi_source(s, chi, SAND)),
                    ):
                        times[key] = min(times.get(key, np.inf), per_call(f, 1))
        rows.append({"cells": n, **times})
        print(
            f"N = {n:6d}: w(q) Newton {1e6 * times['w_newton']:9.1f} us, table {1e6 * times['w_table']:8.1f} us, "
            f"ratio {times['w_newton'] / times['w_table']:5.2f};  chi_source Newton "
            f"{1e6 * times['source_newton']:9.1f} us, table {1e6 * times['source_table']:8.1f} us, "
            f"ratio {times['source_newton'] / times['source_table']:5.2f}"
        )

    runs = case_runs(args.repeats)
    old, new = runs["newton"], runs["table"]
    print(
        f"localizing case (N = 200, strain 2): Newton {old['wall']:.3f} s ({old['steps']} steps, "
        f"{old['iterations']} Newton iterations), table {new['wall']:.3f} s ({new['steps']} steps, "
        f"{new['iterations']} iterations), ratio {old['wall'] / new['wall']:.2f}; final s/p "
        f"{old['stress']!r} vs {new['stress']!r} (rel. diff. {abs(new['stress'] / old['stress'] - 1):.1e})"
    )

    write_table(
        args.out / "benchmark_chihat.csv",
        rows,
        f"table build {build:.6g} s, {nodes} nodes",
        f"case wall time newton {old['wall']:.6g} s table {new['wall']:.6g} s",
    )
    plot(rows, runs, build, args.out / f"benchmark_chihat.{args.format}")
    print(f"wrote {args.out / 'benchmark_chihat.csv'} and {args.out / f'benchmark_chihat.{args.format}'}")
    return 0


@contextmanager
def _nothing() -> Iterator[None]:
    yield


def plot(rows: list[dict], runs: dict[str, dict], build: float, path: Path) -> None:
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.9), layout="constrained")
    n = np.array([r["cells"] for r in rows], float)
    ax = axes[0]
    for key, label, style in (
        ("w_newton", "w(q): Newton", "o-"),
        ("w_table", "w(q): table", "s-"),
        ("source_newton", "chi_source: Newton", "o--"),
        ("source_table", "chi_source: table", "s--"),
    ):
        ax.loglog(n, [r[key] for r in rows], style, label=label)
    ax.set_xlabel("cells N")
    ticks_at(ax.xaxis, n)
    ax.set_ylabel("time per call (s)")
    ax.set_title(f"(a) per call (table built once: {1e3 * build:.0f} ms)", loc="left")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    ax = axes[1]
    labels = ["Newton", "table"]
    walls = [runs["newton"]["wall"], runs["table"]["wall"]]
    ax.bar(labels, walls, color=["tab:blue", "tab:orange"])
    for i, w in enumerate(walls):
        ax.text(i, w, f"{w:.2f} s", ha="center", va="bottom")
    ax.set_ylim(0.0, 1.15 * max(walls))  # room for the bars' labels under the title
    ax.set_ylabel("wall time of the run (s)")
    ax.set_title(f"(b) localizing case, N = 200, strain 2 (ratio {walls[0] / walls[1]:.2f})", loc="left")
    save_figure_as(fig, path, quiet=True)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
