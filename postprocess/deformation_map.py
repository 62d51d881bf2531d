"""The deformation map: uniform flow / transient band / persistent band over (chi_i, q_b), tapping off and on.

    shearband sweep cases/sweeps/deformation_map.toml --out runs/deformation_map --workers 2
    python postprocess/deformation_map.py runs/deformation_map --out figures/deformation_map [--format png]

Each run (``summary.json["band"]``) is classified

* **uniform**: no band ever (band_contrast < 2 on every accepted step);
* **transient**: a band formed and ended before the final strain;
* **persistent**: a band still existed at the final strain;

and drawn at (q_b, chi_i) with the marker of its class, coloured by its
narrowest W/L.  Beside it, the linearized prediction
(:func:`shearband.api.linear_prediction`): the run's initial perturbation,
carried along the homogeneous (0D) path of the same case by the linear growth
rates of its cosine modes; the prediction is "band" while the rate profile
has contrast >= 2, and is classified the same way.  The cases are those of
the sweep file named in ``points.json`` (one cell per 0D path, seconds in
all).  Writes ``deformation_map.<format>`` and prints both
classifications side by side.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _common import add_format_argument, load_sweep, nice_log_ticks, save_figure, setup_matplotlib, sweep_points

from shearband.api import linear_prediction
from shearband.api import load_sweep as load_sweep_file

MARKERS = {"uniform": "x", "transient": "s", "persistent": "o"}


def classify(start, end) -> str:
    if start is None:
        return "uniform"
    return "transient" if end is not None else "persistent"


def fmt(x: float | None) -> str:
    """A strain for the table, ``none`` for no value."""
    return f"{x:7.3f}" if x is not None else "   none"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="output directory of `shearband sweep`")
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    runs = load_sweep(args.sweep)
    points, index = sweep_points(args.sweep)
    plan = {p.label: p.case for p in load_sweep_file(index["source"]).points}
    labels = {p.directory.name: p.label for p in points}
    plt = setup_matplotlib()
    tappings = sorted({r.tapping for r in runs})
    fig, axes = plt.subplots(
        1, len(tappings), figsize=(3.3 * len(tappings) + 0.8, 3.4), squeeze=False, layout="constrained"
    )
    widths = [r.band["narrowest_band_width_over_L"] for r in runs if r.band.get("narrowest_band_width_over_L")]
    # the colours span the widths that occur (no band at all is drawn grey, not as W/L = 1)
    norm = plt.matplotlib.colors.LogNorm(vmin=min(widths), vmax=max(max(widths), 1.5 * min(widths)))
    print(
        f"{'tapping':8s} {'chi_i':>6s} {'q_b':>9s} {'run':>11s} {'start':>7s} {'end':>7s} {'min W/L':>8s}   "
        f"{'linear':>11s} {'start':>7s} {'end':>7s}"
    )
    agree = total = 0
    for ax, tapping in zip(axes[0], tappings):
        group = sorted((r for r in runs if r.tapping == tapping), key=lambda r: (r.chi_initial, r.q_b))
        for r in group:
            b = r.band
            kind = classify(b.get("band_start_strain"), b.get("band_end_strain"))
            case = plan[labels[r.path.name]]
            prediction = linear_prediction(case)
            guess = {"class": prediction.kind, "start": prediction.start, "end": prediction.end}
            agree += guess["class"] == kind
            total += 1
            w = b.get("narrowest_band_width_over_L")
            colour = plt.cm.viridis(norm(w)) if w else "gray"
            edge = {"edgecolors": "k"} if kind != "uniform" else {}
            ax.scatter([r.q_b], [r.chi_initial], marker=MARKERS[kind], s=60, color=colour, zorder=3, **edge)
            ring = {"facecolors": "none", "edgecolors": "r"} if guess["class"] != "uniform" else {"color": "r"}
            ax.scatter([r.q_b * 1.3], [r.chi_initial], marker=MARKERS[guess["class"]], s=16, zorder=4, **ring)
            print(
                f"{tapping:8s} {r.chi_initial:6.3f} {r.q_b:9.3g} {kind:>11s} {fmt(b.get('band_start_strain'))} "
                f"{fmt(b.get('band_end_strain'))} {w if w else float('nan'):8.4f}   {guess['class']:>11s} "
                f"{fmt(guess['start'])} {fmt(guess['end'])}"
            )
        ax.set_xscale("log")
        ax.set_xlabel(r"nominal rate $q_b$ (1/$\tau$)")
        ax.set_ylabel(r"initial compactivity $\chi_i$")
        ax.set_title(f"sand, tapping {tapping}, to strain {group[0].final_strain:g}", loc="left")
    for kind, marker in MARKERS.items():
        edge = {"edgecolors": "k"} if kind != "uniform" else {}
        axes[0][0].scatter([], [], marker=marker, color="gray", s=40, label=f"run: {kind}", **edge)
    axes[0][0].scatter(
        [], [], marker="o", facecolors="none", edgecolors="r", s=16, label="linear theory (small red, beside)"
    )
    bar = fig.colorbar(
        plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=axes[0].tolist(), label="narrowest band width W/L"
    )
    nice_log_ticks(bar.ax.yaxis)
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="outside lower center", ncol=4)
    save_figure(fig, args.out / "deformation_map", args.format)
    print(f"linear prediction = run class at {agree} of {total} points")


if __name__ == "__main__":
    main()
