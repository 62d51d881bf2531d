"""A steady band under an overburden, against the yield stress of the jammed bulk.

Without tapping (``rho = 0``) a cell does not flow below its own yield
stress: ``q = 0`` exactly where ``s/P(y) < s_y(chi)`` (``P = p/p_w = 1 + G
(L - y)/L``, ``s_y`` the root of ``(s_y/s0) T(s_y, chi) = 1``,
:func:`shearband.api.yield_stress`).  Under an overburden the
local stress ``s/P`` falls with depth, so a steady band against the moving
wall ``y = L`` ends where ``s/P(y)`` meets the yield stress of the jammed bulk
below it.  With the run's steady stress ``s`` and the bulk's ``chi`` (the
first jammed cell below the band; the deep bulk gives the same to 1e-5)::

    1 + G (L - y_e)/L = s / s_y(chi_bulk)   =>   L - y_e = L (s / s_y - 1) / G

This script runs a case to a steady band (the stress changing by less than
``STEADY`` per unit strain over the last fifth of the run), and prints the
predicted lower edge ``y_e``, the run's lower edge of flow (where ``q``
extrapolated linearly from the two lowest flowing cells reaches 0; ``q``
rises linearly with ``s/P - s_y`` just above yield), their difference in
cells, and the half-maximum ``band_width``::

    .venv/bin/python postprocess/overburden_check.py [CASE] [--cells N ...]

Default: ``cases/sand_overburden.toml`` at its own cells and at twice as many.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import shearband
from shearband.api import yield_stress

ROOT = Path(__file__).resolve().parents[1]

#: Largest change of the stress per unit strain, over the last fifth of the run, of a steady band.
STEADY = 1e-4


def band_edge_check(case_path: str | Path, cells: int | None = None) -> dict[str, float]:
    """Run the case (in memory) and compare the band's lower edge with the yield prediction."""
    overrides = [f"layer.cells={cells}"] if cells is not None else []
    case = shearband.load_case(case_path, overrides)
    if case.raw["tapping"]["rho"] != 0.0 or case.layer.overburden <= 0.0:
        raise SystemExit(f"{case_path}: the check needs tapping off (rho = 0) and layer.overburden > 0")
    run = shearband.run_case(case)
    if not run.finished:
        raise SystemExit(f"{case_path}: the run did not finish: {run.status} ({run.reason})")
    strain, stress = run.strain, run.history["stress"]
    tail = strain >= 0.8 * strain[-1]
    drift = abs(stress[tail][-1] - stress[tail][0]) / max(strain[tail][-1] - strain[tail][0], 1e-300)
    L, G = case.layer.width, case.layer.overburden
    y = run.y
    dy = L / y.size
    q, chi, s = run.field("q")[-1], run.field("chi")[-1], float(stress[-1])
    flowing = np.nonzero(q > 0.0)[0]
    lowest = int(flowing[0])
    if lowest == 0 or not np.all(q[lowest:] > 0.0):
        raise SystemExit(f"{case_path}: no band against the moving wall with jammed cells below it")
    chi_bulk = float(chi[lowest - 1])
    material = {k: v for k, v in case.raw["material"].items() if k not in ("preset", "misalignment")}
    s_y = float(yield_stress(chi_bulk, case.raw["material"]["preset"], **material))
    predicted = L - L * (s / s_y - 1.0) / G
    # the run's edge: q linear in s/P - s_y just above yield, extrapolated to q = 0
    slope = (q[lowest + 1] - q[lowest]) / dy
    measured = float(y[lowest] - q[lowest] / slope)
    return {
        "cells": y.size,
        "dy": dy,
        "G": G,
        "strain": float(strain[-1]),
        "stress": s,
        "stress_drift_per_strain": drift,
        "chi_bulk": chi_bulk,
        "chi_deep": float(chi[0]),
        "s_y_bulk": s_y,
        "s_y_deep": float(yield_stress(float(chi[0]), case.raw["material"]["preset"], **material)),
        "predicted_edge": predicted,
        "measured_edge": measured,
        "edge_error_cells": (measured - predicted) / dy,
        "lowest_flowing_centre": float(y[lowest]),
        "first_jammed_centre": float(y[lowest - 1]),
        "flowing_extent": L - measured,
        "predicted_extent": L - predicted,
        "band_width": float(run.history["band_width"][-1]),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default=str(ROOT / "cases" / "sand_overburden.toml"))
    ap.add_argument("--cells", type=int, nargs="*", default=None, help="cells to run at (default: the case's N and 2N)")
    args = ap.parse_args(argv)
    base = shearband.load_case(args.case).layer.cells
    for cells in args.cells or [base, 2 * base]:
        r = band_edge_check(args.case, cells)
        print(
            f"N = {r['cells']} (dy = {r['dy']:g}), G = {r['G']:g}, strain {r['strain']:g}, "
            f"s/p_w = {r['stress']:.6f} (drift {r['stress_drift_per_strain']:.2g} per unit strain)"
        )
        print(
            f"  bulk chi = {r['chi_bulk']:.5f} (deep {r['chi_deep']:.5f}), "
            f"s_y = {r['s_y_bulk']:.7f} (deep {r['s_y_deep']:.7f})"
        )
        print(
            f"  lower edge: predicted y = {r['predicted_edge']:.4f}, run y = {r['measured_edge']:.4f} "
            f"({r['edge_error_cells']:+.3f} cells; flowing centres down to {r['lowest_flowing_centre']:g}, "
            f"jammed from {r['first_jammed_centre']:g})"
        )
        print(
            f"  flowing extent L - y_e: predicted {r['predicted_extent']:.4f}, run {r['flowing_extent']:.4f}; "
            f"half-maximum band_width {r['band_width']:.4f}"
        )
        if not r["stress_drift_per_strain"] <= STEADY:
            print(f"  not steady: the stress drifts by more than {STEADY:g} per unit strain")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
