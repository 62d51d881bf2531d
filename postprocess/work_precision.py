"""Work-precision chart: time-integration error against wall time, one line per method and grid.

    python postprocess/work_precision.py --out DIR [--quick] [--cells 200 800] [--strain 1.2] [--format png]
    python postprocess/work_precision.py --out DIR --cases [--rtols 1e-4 1e-3 3e-3 1e-2]

The localizing benchmark scene, ``cases/benchmark_scene.toml`` (sand, no
tapping, L = 50, elastic loading mu = 100, a frame every strain 0.1), is
run to ``--strain`` (default 1.2: through the runaway of the outer layer at
strain 0.8 - 1.2, where W grows from 16 to 41 at N = 200) on each grid N by
every method over a ladder of rtol (atol = 1e-4 rtol), side by side in this
process.  The error of a run is the largest relative error of the
participation width ``W = (sum |q| dy)^2 / sum q^2 dy`` over all frames
against the time-converged run on the same grid (native rodas4p at rtol
1e-9 for N <= 400, 1e-8 above), so only the time integration is measured.
Methods: native bdf2, native rodas4p (the default), native ros34pw2 (the
four-stage Rosenbrock-W), native scipy_bdf
(scipy's BDF with the analytic Jacobian) and the plain method-of-lines
script ``postprocess/scipy_mol.py`` (``solve_ivp(method="BDF")`` with a
finite-difference sparse Jacobian), the reference line.  Writes

* ``DIR/work_precision.csv``: method, cells, rtol, error (W), wall_time, steps (scipy_mol: rate evaluations);
* ``DIR/work_precision.png`` (``--format``): error against wall time, one
  line per method and grid, each point labelled by its rtol.

``--cases``: the other question the default tolerance must answer: every
shipped case (``cases/*.toml``) run as written but for its rtol, set to
each of ``--rtols``, against the case refined (twice the cells, rtol a tenth
of the smallest of ``--rtols``).  For each case and rtol it prints and
writes (``DIR/cases_rtol.csv``) the wall time, the accepted and rejected
steps and the largest relative
deviation over the frames of the band width, the stress and the mean
compactivity (what ``tests/test_cases.py`` holds to 1 %), then per rtol the
worst case.

Took under 5 minutes in full (N = 200 and 800; the N = 800 scipy_mol runs,
30-40 s each, dominate) on the 2-core development machine, with another
job running.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from _common import add_format_argument, run_native, setup_matplotlib
from scipy_mol import scipy_run

#: method -> rtol ladder (full; --quick takes the first three)
LADDERS = {
    "bdf2": [1e-3, 1e-4, 1e-5, 1e-6],
    "rodas4p": [1e-2, 1e-3, 1e-4, 1e-5, 1e-6],
    "ros34pw2": [1e-2, 1e-3, 1e-4, 1e-5, 1e-6],
    "scipy_bdf": [1e-3, 1e-4, 1e-5, 1e-6, 1e-7],
    "scipy_mol (FD Jacobian)": [1e-4, 1e-5, 1e-6],
}
#: the finite-difference Jacobian costs N+1 rate evaluations (the dense stress row): short ladder above N = 400
SCIPY_MOL_LARGE = [1e-4, 1e-5]


def relative_error(run: dict, ref: dict) -> float:
    """Largest relative W error over the frames (strain > 0)."""
    w = np.array(run["W"][1:])
    w_ref = np.array(ref["W"][1 : len(run["W"])])
    return float(np.max(np.abs(w / w_ref - 1.0)))


def one(method: str, cells: int, strain: float, rtol: float) -> dict:
    if method.startswith("scipy_mol"):
        return scipy_run(cells, strain, rtol)
    return run_native(cells, strain, {"stepper": method, "rtol": rtol, "atol": 1e-4 * rtol})


def study(cells_list: list[int], strain: float, quick: bool) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for cells in cells_list:
        ref_rtol = 1e-9 if cells <= 400 else 1e-8
        ref = run_native(cells, strain, {"stepper": "rodas4p", "rtol": ref_rtol, "atol": 1e-4 * ref_rtol})
        print(
            f"N = {cells}: reference rodas4p rtol {ref_rtol:g}: {ref['wall_time']:.1f} s, "
            f"{ref['steps']} steps; W at the frames: " + " ".join(f"{w:.3f}" for w in ref["W"][1:]),
            flush=True,
        )
        for method, ladder in LADDERS.items():
            if method.startswith("scipy_mol") and cells > 400:
                ladder = SCIPY_MOL_LARGE
            for rtol in ladder[:3] if quick else ladder:
                try:
                    run = one(method, cells, strain, rtol)
                except Exception as err:  # a failed rung is a point of the chart, not the end of it
                    print(f"{method:24s} N={cells:5d} rtol={rtol:.0e}  failed: {err}", flush=True)
                    continue
                error = relative_error(run, ref)
                row = {
                    "method": method,
                    "cells": cells,
                    "rtol": rtol,
                    "error": error,
                    "wall_time": run["wall_time"],
                    "steps": run.get("steps", run.get("nfev")),
                }
                rows.append(row)
                print(
                    f"{method:24s} N={cells:5d} rtol={rtol:.0e}  W err={error:.2e}  {run['wall_time']:8.3f} s",
                    flush=True,
                )
    return rows


def plot(rows: list[dict[str, object]], out: Path, strain: float, fmt: str = "png") -> None:
    from _common import DOUBLE_COLUMN, save_figure

    plt = setup_matplotlib()
    fig, ax = plt.subplots(figsize=(DOUBLE_COLUMN, 4.2))
    markers = {c: m for c, m in zip(sorted({r["cells"] for r in rows}), "os^D")}
    for k, method in enumerate(LADDERS):
        for cells, marker in markers.items():
            mine = [r for r in rows if r["method"] == method and r["cells"] == cells]
            if not mine:
                continue
            style = "--" if method.startswith("scipy_mol") else "-"
            color = "k" if method.startswith("scipy_mol") else f"C{k}"
            ax.loglog(
                [r["wall_time"] for r in mine],
                [max(r["error"], 1e-9) for r in mine],
                ls=style,
                marker=marker,
                color=color,
                label=f"{method}, N = {cells}",
            )
            for r in mine:
                ax.annotate(
                    f"{r['rtol']:.0e}".replace("e-0", "e-"),
                    (r["wall_time"], max(r["error"], 1e-9)),
                    fontsize=7,
                    color=color,
                    xytext=(4, 3),
                    textcoords="offset points",
                )
    ax.axhline(0.003, color="grey", lw=0.8, ls=":")
    ax.axhline(0.01, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("wall time per run [s]")
    ax.set_ylabel("max relative error of W over the frames")
    ax.set_title(f"Localizing sand layer to strain {strain:g}: error against cost (labels: rtol; lines: 1 % and 0.3 %)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, out / "work_precision", fmt)


def cases_study(rtols: list[float], out: Path) -> None:
    """Every shipped case at each rtol against the case refined (2N, min(rtols)/10): see the module doc."""
    import time

    from _common import CASES, LastState

    from shearband.case.validation import load_case
    from shearband.run.simulation import Simulation

    compared = ("band_width", "stress", "mean_chi")
    rows: list[dict[str, object]] = []
    for path in sorted(CASES.glob("*.toml")):
        case = load_case(path)
        reference = Simulation(
            case.updated({"layer.cells": 2 * case.layer.cells, "numerics.rtol": min(rtols) / 10})
        ).run_in_memory()
        for rtol in rtols:
            last = LastState()
            start = time.perf_counter()
            frames = Simulation(case.updated({"numerics.rtol": rtol})).run_in_memory(last)
            wall = time.perf_counter() - start
            stats = last.state.stats() if last.state is not None else {}
            row: dict[str, object] = {
                "case": path.stem,
                "rtol": rtol,
                "wall_time": wall,
                "steps": stats.get("steps"),
                "rejected_steps": stats.get("rejected_steps"),
            }
            for name in compared:
                worst = 0.0
                for f, r in zip(frames, reference):
                    a, b = f.observables.get(name, f.stress), r.observables.get(name, r.stress)
                    if abs(a - b) > 1e-12:
                        worst = max(worst, abs(a - b) / max(abs(b), 1e-300))
                row[name] = worst
            rows.append(row)
            print(
                f"{path.stem:20s} rtol {rtol:.0e}: {wall:7.2f} s, {row['steps']} steps "
                f"({row['rejected_steps']} rejected), largest deviation from the refined run: "
                + ", ".join(f"{n} {100 * float(row[n]):.3f} %" for n in compared),
                flush=True,
            )
    with open(out / "cases_rtol.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["case", "rtol", "wall_time", "steps", "rejected_steps", *compared])
        writer.writeheader()
        writer.writerows(rows)
    for rtol in rtols:
        mine = [r for r in rows if r["rtol"] == rtol]
        worst = max(mine, key=lambda r: max(float(r[n]) for n in compared))
        print(
            f"rtol {rtol:.0e}: worst case {worst['case']} at "
            f"{100 * max(float(worst[n]) for n in compared):.3f} %, all cases "
            f"{sum(float(r['wall_time']) for r in mine):.1f} s"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true", help="N = 200, three rungs per method")
    parser.add_argument("--cells", type=int, nargs="+", default=None)
    parser.add_argument("--strain", type=float, default=1.2)
    parser.add_argument("--cases", action="store_true", help="the shipped cases against their refined runs")
    parser.add_argument("--rtols", type=float, nargs="+", default=[1e-4, 1e-3, 3e-3, 1e-2])
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.cases:
        cases_study(args.rtols, args.out)
        return
    cells = args.cells or ([200] if args.quick else [200, 800])
    rows = study(cells, args.strain, args.quick)
    with open(args.out / "work_precision.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["method", "cells", "rtol", "error", "wall_time", "steps"])
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, args.out, args.strain, args.format)
    for target in (0.01, 0.003):
        for n in cells:
            good = [r for r in rows if r["error"] <= target and r["cells"] == n]
            if good:
                best = {}
                for r in good:
                    if r["method"] not in best or r["wall_time"] < best[r["method"]]["wall_time"]:
                        best[r["method"]] = r
                print(
                    f"N = {n}, fastest at <= {100 * target:g} % W error: "
                    + ", ".join(
                        f"{m} {r['wall_time']:.2f} s (rtol {r['rtol']:.0e})"
                        for m, r in sorted(best.items(), key=lambda kv: kv[1]["wall_time"])
                    )
                )


if __name__ == "__main__":
    main()
