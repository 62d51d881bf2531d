"""The band against nominal strain, beside the homogeneous theory at q_b and at the band's rate.

    shearband sweep cases/sweeps/band_rate_tapping.toml --out runs/band_rate --workers 2
    python postprocess/band_study.py runs/band_rate --out figures/band_rate [--tapping off] [--format png]

Reads each point's ``fields.nc`` (xarray) and ``summary.json`` (the points
through ``points.json``).  One tapping state per figure, at most six rates q_b, one
colour per rate (ordered by q_b, the key beside the axes):

* ``band_study_<tapping>``: (a) the band width W/L and (b) the band's chi
  against nominal strain, drawn only where a band exists (gaps where none
  does, never W/L = 1), with the homogeneous steady state chi_ss at the
  band's own rate (``hom_chi_qband``, dotted) and chi_ss(q_b) as a marker on
  the right edge;
* ``dilation_<tapping>``: the layer's dilation (grain diameters) against
  strain, with the dilation of uniform flow at q_b as a marker on the right
  edge.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    SINGLE_COLUMN,
    add_format_argument,
    band_only,
    load_sweep,
    nice_log_ticks,
    save_figure,
    setup_matplotlib,
)

#: most rates drawn in one figure (more are thinned to every k-th, keeping the ends' order)
MAX_RATES = 6


def pick_rates(runs: list, most: int = MAX_RATES) -> list:
    """``runs`` sorted by q_b, thinned to at most ``most`` (every k-th, the fastest always kept)."""
    runs = sorted(runs, key=lambda r: r.q_b)
    if len(runs) <= most:
        return runs
    step = int(np.ceil((len(runs) - 1) / (most - 1)))
    kept = runs[::step]
    if kept[-1] is not runs[-1]:
        kept = [*kept[: most - 1], runs[-1]]
    return kept


#: width of the strip of limits beside a panel, and where the key starts (axes fractions)
STRIP, KEY_AT = 0.08, 1.13


def limit_strip(ax, limits: list[tuple[float | None, Any]], label: str) -> Any:
    """A strip beside ``ax`` (same y axis) with one marker per rate, each in its own column."""
    strip = ax.inset_axes((1.015, 0.0, STRIP, 1.0), sharey=ax)
    for k, (value, colour) in enumerate(limits):
        if value is not None and np.isfinite(value):
            strip.plot([k], [value], "<", color=colour, ms=5)
    strip.set_xlim(-0.8, len(limits) - 0.2)
    strip.set_xticks([])
    strip.tick_params(left=False, labelleft=False)
    strip.grid(False)
    strip.set_xlabel(label, fontsize=7, labelpad=3)
    return strip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="output directory of `shearband sweep`")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tapping", default="off", choices=("off", "on"))
    add_format_argument(parser)
    args = parser.parse_args()
    runs = pick_rates([r for r in load_sweep(args.sweep) if r.tapping == args.tapping])
    if not runs:
        raise SystemExit(f"{args.sweep}: no point with tapping {args.tapping}")
    plt = setup_matplotlib()
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(runs)))
    fig, (ax_w, ax_chi) = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.7), layout="constrained")
    fig_v, ax_v = plt.subplots(figsize=(SINGLE_COLUMN + 1.6, 2.6), layout="constrained")
    chi_limits, dilation_limits = [], []
    for run, colour in zip(runs, colours):
        h = run.history
        label = f"{run.q_b:.0e}"
        ax_w.plot(h["strain"], band_only(h) / run.length, color=colour, label=label)
        ax_chi.plot(h["strain"], band_only(h, "band_chi"), color=colour)
        ax_chi.plot(h["strain"], band_only(h, "hom_chi_qband"), ":", color=colour)
        theory = run.summary["homogeneous_theory"]
        chi_limits.append(((theory.get("at_q_b") or {}).get("chi_ss"), colour))
        ax_v.plot(h["strain"], h["dilation"], color=colour, label=label)
        dilation_limits.append((theory.get("dilation_uniform_at_q_b"), colour))
    for ax in (ax_w, ax_chi, ax_v):
        ax.set_xlabel(r"nominal strain $q_b t$")
        ax.set_xlim(left=0.0)
    ax_w.set_yscale("log")
    nice_log_ticks(ax_w.yaxis)
    ax_w.set_ylabel("band width W / L")
    ax_w.set_title("(a) band width (gaps: no band)", loc="left")
    ax_chi.set_yscale("log")  # the fastest rates' band chi climbs far above the slow ones': all on one scale
    limit_strip(ax_chi, chi_limits, "at $q_b$")
    nice_log_ticks(ax_chi.yaxis)
    ax_chi.set_ylabel(r"compactivity $\chi$")
    ax_chi.set_title(r"(b) band $\chi$", loc="left")
    # the key: rates by colour, then what each line style and marker is (gray)
    handles, labels = ax_w.get_legend_handles_labels()
    styles = [
        (ax_chi.plot([], [], "-", color="0.3")[0], r"band $\chi$"),
        (ax_chi.plot([], [], ":", color="0.3")[0], r"$\chi_{ss}$ at the band's rate"),
        (ax_chi.plot([], [], "<", color="0.3")[0], r"$\chi_{ss}(q_b)$ (strip)"),
    ]
    ax_chi.legend(
        handles=handles + [h for h, _ in styles],
        labels=labels + [n for _, n in styles],
        title=f"$q_b$ (1/$\\tau$), tapping {args.tapping}",
        loc="upper left",
        bbox_to_anchor=(KEY_AT, 1.0),
        borderaxespad=0.0,
    )
    save_figure(fig, args.out / f"band_study_{args.tapping}", args.format)
    ax_v.set_ylabel("dilation (grain diameters)")
    limit_strip(ax_v, dilation_limits, "at $q_b$")
    ax_v.plot([], [], "<", color="0.3", label="uniform flow at $q_b$ (strip)")
    ax_v.legend(
        title=f"$q_b$ (1/$\\tau$), tapping {args.tapping}",
        loc="upper left",
        bbox_to_anchor=(KEY_AT, 1.0),
        borderaxespad=0.0,
    )
    save_figure(fig_v, args.out / f"dilation_{args.tapping}", args.format)


if __name__ == "__main__":
    main()
