"""Kymograph of one run: log10 q and chi over position y and nominal strain, band edges marked.

    shearband sweep cases/sweeps/band_life.toml --out runs/band_life
    python postprocess/kymograph.py runs/band_life --point tapping.preset=off --out figures/band_life
    python postprocess/kymograph.py RUN_DIR --out DIR [--format png|pdf|svg]

Reads the run's ``fields.nc`` (xarray) and ``summary.json``.  White lines:
the half-maximum contour of |q| (the band's edges, ``docs/model.md`` "Band
observables") at the frames with a band; cyan dashed and dotted lines: the
band's start and end strain, found on every accepted step.  A sweep's point
is found through its ``points.json`` (``--point KEY=VALUE``).  Writes
``kymograph_<run>.<format>`` and prints the band's width at a few strains.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import DOUBLE_COLUMN, Run, add_format_argument, run_directory, save_figure, setup_matplotlib


def half_maximum(q: np.ndarray, band: np.ndarray) -> np.ndarray:
    """``(|q| - min) / (max - min)`` per frame (its 0.5 contour: the band's edges); NaN without a band."""
    a = np.abs(q)
    low, high = a.min(axis=1, keepdims=True), a.max(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = (a - low) / (high - low)
    rel[~band] = np.nan
    return rel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run directory, or a sweep directory with --point")
    parser.add_argument("--point", metavar="KEY=VALUE[,KEY=VALUE]", help="the sweep point, by its swept values")
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    path = run_directory(args.run, args.point)
    run = Run(path)
    h, y = run.history, run.y
    strains, band = h["strain"], h["band"].astype(bool)
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.9), sharey=True, layout="constrained")
    extent = (strains[0], strains[-1], 0.0, run.length)
    floor = np.log10(run.q_b) - 6.0
    logq = np.fmax(run.field("log10_q"), floor)  # NaN (q = 0) and the jammed cells at the floor
    edges = half_maximum(run.field("q"), band)
    panels = (
        (logq, r"$\log_{10} q$ ($q$ in 1/$\tau$)", "magma"),
        (run.field("chi"), r"compactivity $\chi$", "viridis"),
    )
    for ax, (data, title, cmap) in zip(axes, panels):
        im = ax.imshow(data.T, origin="lower", aspect="auto", extent=extent, cmap=cmap, interpolation="nearest")
        fig.colorbar(im, ax=ax, label=title, location="top", shrink=0.9)
        if band.sum() > 1:
            ax.contour(strains, y, edges.T, levels=[0.5], colors="white", linewidths=1.0)
        ax.plot([], [], color="white", lw=1.0, label="band edges (half maximum of q)")
        for key, text, style in (("band_start_strain", "band starts", "--"), ("band_end_strain", "band ends", ":")):
            if run.band.get(key) is not None:
                ax.axvline(run.band[key], color="cyan", ls=style, lw=1.2, label=text)
        ax.set_xlabel(r"nominal strain $q_b t$")
        ax.grid(False)
    axes[0].set_ylabel("position y (grain diameters)")
    fig.suptitle(f"{run.material}, {run.label('q_b', 'tapping')}, L = {run.length:g}")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3, facecolor="0.75", frameon=True)
    print(f"{path}: band from strain {run.band.get('band_start_strain')} to {run.band.get('band_end_strain')}")
    for e in (0.01, 0.05, 0.1, 0.2):
        k = int(np.argmin(np.abs(strains - e)))
        print(f"  strain {strains[k]:.3f}: W/L = {h['band_width'][k] / run.length:.3f} (nan: no band)")
    save_figure(fig, args.out / f"kymograph_{path.name}", args.format)


if __name__ == "__main__":
    main()
