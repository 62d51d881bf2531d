"""The default tolerance: every shipped case at a ladder of rtol against the same case refined.

    python postprocess/tolerance_study.py --out DIR [--rtols 1e-4 1e-3 3e-3 1e-2] [--cases sand_localizing ...]

Every case of ``cases/*.toml`` is run as written but for its ``numerics.rtol``,
set to each of ``--rtols``, and once refined (twice the cells, rtol a tenth
of the smallest of ``--rtols``), all in memory through ``shearband.run_case``.
For each case and rtol it prints, and writes to ``DIR/tolerance.csv``, the
largest relative deviation over the frames of the band width, the stress
and the mean compactivity from the refined run (what ``tests/test_cases.py``
holds to 1 % at the default rtol), then the worst case per rtol.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import shearband

ROOT = Path(__file__).resolve().parents[1]
COMPARED = ("band_width", "stress", "mean_chi")


def deviation(values: np.ndarray, reference: np.ndarray) -> float:
    """Largest relative deviation where both have a value (a band width exists in both)."""
    both = np.isfinite(values) & np.isfinite(reference) & (np.abs(values - reference) > 1e-12)
    if not both.any():
        return 0.0
    return float(np.max(np.abs(values[both] - reference[both]) / np.maximum(np.abs(reference[both]), 1e-300)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--rtols", type=float, nargs="+", default=[1e-4, 1e-3, 3e-3, 1e-2])
    parser.add_argument("--cases", nargs="+", default=None, help="case names (default: every cases/*.toml)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    paths = sorted((ROOT / "cases").glob("*.toml"))
    if args.cases:
        paths = [p for p in paths if p.stem in args.cases]
    rows = []
    for path in paths:
        case = shearband.load_case(path)
        refined = shearband.run_case(
            case.updated({"layer.cells": 2 * case.layer.cells, "numerics.rtol": min(args.rtols) / 10})
        )
        for rtol in args.rtols:
            run = shearband.run_case(case.updated({"numerics.rtol": rtol}))
            n = min(len(run.strain), len(refined.strain))
            row = {"case": path.stem, "rtol": rtol, "status": run.status}
            for name in COMPARED:
                row[name] = deviation(run.history[name][:n], refined.history[name][:n])
            rows.append(row)
            print(
                f"{path.stem:20s} rtol {rtol:.0e}: largest deviation from the refined run: "
                + ", ".join(f"{name} {100 * row[name]:.3f} %" for name in COMPARED),
                flush=True,
            )
    with open(args.out / "tolerance.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    for rtol in args.rtols:
        mine = [r for r in rows if r["rtol"] == rtol]
        worst = max(mine, key=lambda r: max(r[n] for n in COMPARED))
        print(f"rtol {rtol:.0e}: worst case {worst['case']} at {100 * max(worst[n] for n in COMPARED):.3f} %")


if __name__ == "__main__":
    main()
