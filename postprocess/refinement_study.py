"""Band observables under refinement, in space and in tolerance.

    python postprocess/refinement_study.py --out DIR

For the localizing sand case, the band width W, band chi and stress at the
strains 0.01, 0.02, 0.05 are measured

* as N doubles from 100 to 6400 at a tight tolerance (rtol 1e-7), and
* as rtol tightens from 1e-2 to 1e-7 at N = 6400,

each against the finest run (N = 12800, rtol 1e-8).  Prints both tables, the
observed orders ``log2(e_N / e_2N)``, the coarsest N and loosest rtol that
give the band width to 1 %, and writes ``DIR/refinement.csv`` and
``DIR/refinement.<format>`` (``--format png|pdf|svg``).  The runs go
through the public interface (``shearband.run_case``, in memory).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from _common import DOUBLE_COLUMN, add_format_argument, save_figure, setup_matplotlib, ticks_at

import shearband

ROOT = Path(__file__).resolve().parents[1]
#: the README's localizing sand case, and the strains of the band's life at which it is compared
CASE = ROOT / "cases" / "sand_localizing.toml"
STUDY_STRAINS = (0.01, 0.02, 0.05)


def measure(changes: dict[str, float]) -> dict[str, object]:
    """The case with ``changes`` (frames at :data:`STUDY_STRAINS`): W, band chi and stress there."""
    sets = [f"loading.strain={max(STUDY_STRAINS)!r}", f"output.strains={list(STUDY_STRAINS)!r}"]
    case = shearband.load_case(CASE, sets + [f"{k}={v!r}" for k, v in changes.items()])
    run = shearband.run_case(case)
    picked = [int(np.argmin(np.abs(run.strain - e))) for e in STUDY_STRAINS]
    h = run.history
    return {
        "cells": case.layer.cells,
        "rtol": case.numerics.rtol,
        "band_width": h["band_width"][picked],
        "band_chi": h["band_chi"][picked],
        "stress": h["stress"][picked],
    }


CELLS = [100, 200, 400, 800, 1600, 3200, 6400]
RTOLS = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a / b - 1.0)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    best = measure({"layer.cells": 12800, "numerics.rtol": 1e-8, "numerics.atol": 1e-12})
    print(f"finest: N=12800 rtol=1e-8, W at strains {STUDY_STRAINS} = {np.round(best['band_width'], 5)}")
    rows = []
    for kind, values in (("cells", CELLS), ("rtol", RTOLS)):
        for value in values:
            changes = (
                {"layer.cells": value, "numerics.rtol": 1e-7, "numerics.atol": 1e-11}
                if kind == "cells"
                else {"layer.cells": 6400, "numerics.rtol": value, "numerics.atol": value * 1e-4}
            )
            run = measure(changes)
            row = {
                "refined": kind,
                "cells": run["cells"],
                "rtol": run["rtol"],
                "band_width_error": rel(run["band_width"], best["band_width"]),
                "band_chi_error": float(np.max(np.abs(run["band_chi"] - best["band_chi"]))),
                "stress_error": rel(run["stress"], best["stress"]),
                **{f"W_{e}": w for e, w in zip(STUDY_STRAINS, run["band_width"])},
            }
            rows.append(row)
            print(
                f"{kind:5s} N={row['cells']:5d} rtol={row['rtol']:.0e}  W={np.round(run['band_width'], 4)}  "
                f"dW/W={row['band_width_error']:.2e}  d(band chi)={row['band_chi_error']:.2e}  "
                f"ds/s={row['stress_error']:.2e}",
                flush=True,
            )
    space = [r for r in rows if r["refined"] == "cells"]
    err = np.array([r["band_width_error"] for r in space])
    orders = np.log2(err[:-1] / err[1:])
    print("observed orders of the band width in N:", np.round(orders, 2))
    fit = np.polyfit(np.log(CELLS), np.log(err), 1)[0]
    print(f"fitted slope of log(error) against log(N): {fit:.2f}")
    for kind in ("cells", "rtol"):
        ok = [r for r in rows if r["refined"] == kind and r["band_width_error"] <= 0.01]
        if ok:
            pick = ok[0]
            print(f"band width to 1 %: first {kind} value that reaches it: N={pick['cells']}, rtol={pick['rtol']:.0e}")
    with open(args.out / "refinement.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plt = setup_matplotlib()
    fig, (a, b) = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.7), layout="constrained")
    for key, label in (
        ("band_width_error", "band width (rel.)"),
        ("band_chi_error", "band chi (abs.)"),
        ("stress_error", "stress (rel.)"),
    ):
        a.loglog(CELLS, [max(r[key], 1e-16) for r in space], "o-", label=label)
        b.loglog(RTOLS, [max(r[key], 1e-16) for r in rows if r["refined"] == "rtol"], "o-", label=label)
    a.loglog(CELLS, err[0] * (np.array(CELLS) / CELLS[0]) ** -2.0, "k:", label="slope -2")
    ticks_at(a.xaxis, CELLS)
    a.set_xlabel("cells N (rtol 1e-7)")
    b.set_xlabel("rtol (N = 6400)")
    a.set_ylabel("max error at strains\n0.01, 0.02, 0.05 (dimensionless)")
    for ax in (a, b):
        ax.axhline(0.01, color="grey", lw=0.8, ls="--", label="1 %")
    b.legend(*a.get_legend_handles_labels(), loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    save_figure(fig, args.out / "refinement", args.format)


if __name__ == "__main__":
    main()
