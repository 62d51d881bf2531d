"""Kymograph of one run: log10 q and chi over position y and nominal strain, band edges marked.

    shearband sweep cases/sweeps/band_life.toml --out runs/band_life
    python postprocess/kymograph.py runs/band_life --point tapping.preset=off --out figures/band_life
    python postprocess/kymograph.py RUN_DIR --out DIR [--format png|pdf|svg]

Reads the run's ``fields.pvd`` and ``frames/*.vtu`` (meshio) and its
``summary.json``.  The band edges of each frame are those of the
half-maximum region of q (``shearband.physics.observables``), drawn while a
band exists (contrast >= 2); the band's start and end strains (from every
accepted step, ``summary.json["band"]``) are dashed lines.  A sweep's point
is found through its ``points.json`` (``--point KEY=VALUE``).  Writes
``kymograph_<run>.<format>`` and prints the band's width at a few strains.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    add_format_argument,
    load_run,
    read_frames,
    run_directory,
    save_figure,
    setup_matplotlib,
)

from shearband.physics.observables import half_maximum_region


def band_edges(y: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the outer edges (lowest left, highest right) of the band region; NaN without a band."""
    dy = float(y[1] - y[0])
    lo, hi = np.full(len(q), np.nan), np.full(len(q), np.nan)
    for i, row in enumerate(q):
        region = half_maximum_region(y, dy, row)
        if region.exists:
            lo[i], hi[i] = region.intervals[0][0], region.intervals[-1][1]
    return lo, hi


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run directory, or a sweep directory with --point")
    parser.add_argument(
        "--point",
        metavar="KEY=VALUE[,KEY=VALUE]",
        help="the sweep point to draw, by its swept values (read from points.json)",
    )
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    path = run_directory(args.run, args.point)
    run = load_run(path)
    strains, y, fields = read_frames(path)
    lo, hi = band_edges(y, fields["q"])
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.9), sharey=True, layout="constrained")
    extent = (strains[0], strains[-1], 0.0, run.length)
    floor = np.log10(max(run.q_b, 1e-30)) - 6.0
    logq = np.maximum(fields["log10_q"], floor)
    panels = ((logq, r"$\log_{10} q$ ($q$ in 1/$\tau$)", "magma"), (fields["chi"], r"compactivity $\chi$", "viridis"))
    for ax, (data, title, cmap) in zip(axes, panels):
        im = ax.imshow(data.T, origin="lower", aspect="auto", extent=extent, cmap=cmap, interpolation="nearest")
        fig.colorbar(im, ax=ax, label=title, location="top", shrink=0.9)
        ax.plot(strains, lo, color="white", lw=1.0, label="band edges (half maximum of q)")
        ax.plot(strains, hi, color="white", lw=1.0)
        for key, text, style in (("band_start_strain", "band starts", "--"), ("band_end_strain", "band ends", ":")):
            if run.band.get(key) is not None:
                ax.axvline(run.band[key], color="cyan", ls=style, lw=1.2, label=text)
        ax.set_xlabel(r"nominal strain $q_b t$")
        ax.grid(False)
    axes[0].set_ylabel("position y (grain diameters)")
    fig.suptitle(f"{run.params.material}, {run.label('q_b', 'tapping')}, L = {run.length:g}")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3, facecolor="0.75", frameon=True)
    name = f"kymograph_{path.name.replace('=', '_').replace(',', '_')}"
    print(
        f"{path}: band from strain {run.band.get('band_start_strain')} to {run.band.get('band_end_strain')}"
        f" ({run.band.get('from', 'every step')})"
    )
    for e in (0.01, 0.05, 0.1, 0.2):
        k = int(np.argmin(np.abs(strains - e)))
        print(f"  strain {strains[k]:.3f}: edges {lo[k]:.2f} .. {hi[k]:.2f}, W/L = {(hi[k] - lo[k]) / run.length:.3f}")
    save_figure(fig, args.out / name, args.format)


if __name__ == "__main__":
    main()
