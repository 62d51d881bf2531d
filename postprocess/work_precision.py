"""Work-precision chart: error against wall time, one line per method.

    python postprocess/work_precision.py --out DIR [--quick]

For the localizing sand case, every backend x stepper runs a ladder of
(cells, rtol) pairs refined together, in this one process, side by side.
Each run's error is measured against a converged reference (native bdf2,
6400 cells, rtol 1e-8) at the strains 0.01, 0.02, 0.05: the maximum relative
error of the band width, and the maximum error of the chi profile (the
reference averaged onto the coarse cells).  Writes

* ``DIR/work_precision.csv``: backend, stepper, cells, rtol, error (band
  width), chi_error, band_chi_error, stress_error, wall_time, steps;
* ``DIR/work_precision.png``: band-width error against wall time;
* ``DIR/cost_vs_cells.png``: native cost per run against cells (log-log)
  with the fitted slope.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from study import errors, measure, variant  # noqa: E402

#: (backend, stepper) -> ladder of (cells, rtol)
LADDER = [(100, 1e-3), (200, 3e-4), (400, 1e-4), (800, 3e-5), (1600, 1e-5)]
METHODS = {
    ("native", "bdf2"): LADDER,
    ("native", "backward_euler"): LADDER,
    ("native", "crank_nicolson"): LADDER,
    ("native", "scipy_bdf"): LADDER,
    ("native", "rk23"): LADDER[:4],
    ("fipy", "backward_euler"): LADDER[:4],
}
REFERENCE = {"layer.cells": 6400, "numerics.rtol": 1e-8, "numerics.atol": 1e-12}


def study(quick: bool) -> list[dict[str, object]]:
    reference = measure(variant(REFERENCE))
    print(f"reference: 6400 cells, rtol 1e-8: {reference.wall_time:.2f} s, {reference.steps} steps")
    rows: list[dict[str, object]] = []
    for (backend, stepper), ladder in METHODS.items():
        for cells, rtol in ladder[:3] if quick else ladder:
            case = variant({"layer.cells": cells, "numerics.rtol": rtol, "numerics.atol": rtol * 1e-4,
                            "numerics.backend": backend, "numerics.stepper": stepper})
            run = measure(case, repeats=2 if cells <= 400 and backend == "native" else 1)
            row = {"backend": backend, "stepper": stepper, "cells": cells, "rtol": rtol,
                   **errors(run, reference), "wall_time": run.wall_time, "steps": run.steps}
            row["error"] = row.pop("band_width_error")
            rows.append(row)
            print(f"{backend:6s} {stepper:15s} N={cells:5d} rtol={rtol:.0e}  width err={row['error']:.2e}"
                  f"  chi err={row['chi_error']:.2e}  {run.wall_time:7.3f} s  {run.steps} steps", flush=True)
    return rows


def cost_vs_cells(out: Path) -> tuple[list[int], list[float], float]:
    """Native bdf2 cost per run at fixed rtol for N = 100 ... 6400."""
    cells = [100, 200, 400, 800, 1600, 3200, 6400]
    times = [measure(variant({"layer.cells": n}), repeats=3 if n <= 800 else 1).wall_time for n in cells]
    slope = float(np.polyfit(np.log(cells), np.log(times), 1)[0])
    return cells, times, slope


def plot(rows: list[dict[str, object]], cost: tuple[list[int], list[float], float], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for (backend, stepper) in METHODS:
        mine = [r for r in rows if r["backend"] == backend and r["stepper"] == stepper]
        if mine:
            ax.loglog([r["wall_time"] for r in mine], [max(r["error"], 1e-12) for r in mine], "o-",
                      label=f"{backend} / {stepper}")
    ax.axhline(0.01, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("wall time per run [s]")
    ax.set_ylabel("max relative band-width error")
    ax.set_title("Localizing sand layer: work against precision")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "work_precision.png", dpi=150)

    cells, times, slope = cost
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.loglog(cells, times, "o-", label=f"native bdf2 (fitted slope {slope:.2f})")
    ref = np.array(cells, float)
    ax.loglog(ref, times[-1] * ref / ref[-1], "k:", label="slope 1")
    ax.set_xlabel("cells N")
    ax.set_ylabel("wall time per run [s]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "cost_vs_cells.png", dpi=150)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true", help="three rungs per method")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = study(args.quick)
    with open(args.out / "work_precision.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["backend", "stepper", "cells", "rtol", "error", "chi_error",
                                                "band_chi_error", "stress_error", "wall_time", "steps"])
        writer.writeheader()
        writer.writerows(rows)
    cost = cost_vs_cells(args.out)
    print("native bdf2 cost per run:", ", ".join(f"N={n}: {t:.3f} s" for n, t in zip(cost[0], cost[1])),
          f"fitted slope {cost[2]:.2f}")
    plot(rows, cost, args.out)
    good = [r for r in rows if r["error"] <= 0.01]
    if good:
        best = min(good, key=lambda r: r["wall_time"])
        print(f"fastest at <= 1% band-width error: {best['backend']}/{best['stepper']} N={best['cells']} "
              f"rtol={best['rtol']:.0e}: {best['wall_time']:.3f} s")
        fipy = [r for r in good if r["backend"] == "fipy"]
        if fipy:
            f = min(fipy, key=lambda r: r["wall_time"])
            print(f"fipy at <= 1%: N={f['cells']} rtol={f['rtol']:.0e}: {f['wall_time']:.3f} s")


if __name__ == "__main__":
    main()
