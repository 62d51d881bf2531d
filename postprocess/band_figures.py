"""Band width, band lifetime and the band's state against the rate q_b, tapping off and on.

    shearband sweep cases/sweeps/band_rate_tapping.toml --out runs/band_rate --workers 2
    python postprocess/band_figures.py runs/band_rate --out figures/band_rate [--strain 0.1] [--format png]

Reads the sweep's ``sweep.nc`` (xarray: W at the extract strains) and
``points.json``, and each point's ``fields.nc`` and ``summary.json``.  Writes

* ``band_width_vs_rate``: W/L (half-maximum width) against q_b at each
  extract strain (one colour per strain), tapping off (solid, filled) and on
  (dashed, open) in one panel; a point without a band at a strain is no data
  point but a cross in the strip below ("no band");
* ``band_lifetime_vs_rate``: the band's lifetime in strain against q_b;
  a band still alive at the end is drawn open, at the strain it reached (a
  lower bound);
* ``band_vs_theory``: band chi and band V/V0 at ``--strain`` over the
  homogeneous curves chi_ss(q), V/V0(q) (paper Figs. 1, 2), each point drawn
  at q_b (open) and at the band's own rate band_rate (filled);

and prints the numbers behind them (``nan``: no band).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    add_format_argument,
    band_only,
    legend_outside,
    load_sweep,
    nice_log_ticks,
    save_figure,
    setup_matplotlib,
    sweep_points,
    sweep_table,
)

from shearband.api import steady_state

TAPPING_COLOURS = {"off": "tab:blue", "on": "tab:orange"}
#: how each tapping state is drawn in the one width panel: line style and marker face
TAPPING_STYLES = {"off": ("-", None), "on": ("--", "white")}


def extract_strains(directory: Path) -> list[float]:
    """The sweep's extract strains (``points.json``)."""
    strains = sweep_points(directory)[1].get("extract_strains") or []
    if not strains:
        raise SystemExit(f"{directory}: points.json lists no extract strains ([sweep.extract] strains)")
    return [float(e) for e in strains]


def widths(directory: Path, runs: list) -> dict[tuple[str, float], float]:
    """W/L by (point directory, extract strain) from ``sweep.nc``: NaN where no band exists."""
    table = sweep_table(directory)
    length = {r.path.name: r.length for r in runs}
    return {
        (str(row.directory), round(float(row.strain), 9)): float(row.band_width) / length[str(row.directory)]
        for row in table.itertuples()
        if str(row.directory) in length
    }


def band_value(run, key: str, strain: float) -> float:
    """``key`` of the band of ``run`` at the frame at ``strain``: NaN where no band exists (or no frame)."""
    k = run.frame_at(strain)
    return math.nan if k is None else float(band_only(run.history, key)[k])


def by_tapping(runs):
    groups: dict[str, list] = {}
    for run in sorted(runs, key=lambda r: r.q_b):
        groups.setdefault(run.tapping, []).append(run)
    return groups


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="output directory of `shearband sweep`")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--strain", type=float, default=0.1, help="strain of the band-vs-theory figure")
    add_format_argument(parser)
    args = parser.parse_args()
    runs = load_sweep(args.sweep)
    groups = by_tapping(runs)
    strains = extract_strains(args.sweep)
    table = widths(args.sweep, runs)

    def width_at(run, e: float) -> float:
        return table.get((run.path.name, round(e, 9)), math.nan)

    plt = setup_matplotlib()

    # -- width against rate: one panel, colour = strain, line style = tapping; "no band" in a strip below
    fig, (ax, strip) = plt.subplots(
        2,
        1,
        figsize=(DOUBLE_COLUMN * 0.72, 3.6),
        sharex=True,
        layout="constrained",
        gridspec_kw={"height_ratios": [3.2, 1.0]},
    )
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(strains)))
    print("W/L (half maximum) at the extract strains; nan = no band")
    print(f"{'tapping':8s} {'q_b':>9s} " + " ".join(f"{e:>8.3g}" for e in strains) + "   status")
    for tapping, group in groups.items():
        q_b = np.array([r.q_b for r in group])
        style, face = TAPPING_STYLES.get(tapping, (":", None))
        for row, (e, colour) in enumerate(zip(strains, colours)):
            w = np.array([width_at(r, e) for r in group])
            ax.plot(q_b, w, style, marker="o", color=colour, mfc=face or colour)
            missing = ~np.isfinite(w)
            strip.plot(
                q_b[missing],
                np.full(missing.sum(), row + (0.18 if tapping == "on" else -0.18)),
                "x" if tapping == "off" else "+",
                color=colour,
                ms=5,
                ls="none",
            )
        for r in group:
            print(
                f"{tapping:8s} {r.q_b:9.3g} " + " ".join(f"{width_at(r, e):8.3f}" for e in strains) + f"   {r.status}"
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    nice_log_ticks(ax.yaxis)
    ax.set_ylabel("band width W / L")
    ax.set_title(f"sand, L = {runs[0].length:g}", loc="left")
    strip.set_yticks(range(len(strains)), [f"{e:g}" for e in strains])
    strip.set_ylim(-0.6, len(strains) - 0.4)
    strip.set_ylabel("no band\nat strain", fontsize=8)
    strip.grid(axis="y", alpha=0.0)
    strip.set_xlabel(r"nominal rate $q_b$ (1/$\tau$)")
    keys = [ax.plot([], [], "-", color=c)[0] for c in colours]
    names = [f"strain {e:g}" for e in strains]
    for tapping in groups:
        style, face = TAPPING_STYLES.get(tapping, (":", None))
        keys.append(ax.plot([], [], style, marker="o", color="0.3", mfc=face or "0.3")[0])
        names.append(f"tapping {tapping}" + (" (x below)" if tapping == "off" else " (+ below)"))
    legend_outside(ax, handles=keys, labels=names)
    save_figure(fig, args.out / "band_width_vs_rate", args.format)

    # -- lifetime against rate
    fig, ax = plt.subplots(figsize=(DOUBLE_COLUMN * 0.55, 3.2), layout="constrained")
    print("\nband events (strain), found on every accepted step")
    print(
        f"{'tapping':8s} {'q_b':>9s} {'start':>8s} {'end':>8s} {'lifetime':>9s} {'min W/L':>8s} "
        f"{'at':>7s} {'peak s/p':>9s}"
    )
    for tapping, group in groups.items():
        colour = TAPPING_COLOURS.get(tapping)
        q_b, life, alive = [], [], []
        for r in group:
            b = r.band
            start, end = b.get("band_start_strain"), b.get("band_end_strain")
            if start is None:
                continue
            q_b.append(r.q_b)
            life.append((end if end is not None else r.final_strain) - start)
            alive.append(end is None)
            print(
                f"{tapping:8s} {r.q_b:9.3g} {start:8.4f} {end if end is not None else math.nan:8.4f} "
                f"{life[-1]:9.4f}{'+' if end is None else ' '} {b['narrowest_band_width_over_L']:8.4f} "
                f"{b['narrowest_band_strain']:7.4f} {b['peak_stress']:9.4f}"
            )
        q_b, life, alive = map(np.array, (q_b, life, alive))
        ax.loglog(q_b, life, "-", color=colour, label=f"tapping {tapping}")
        ax.loglog(q_b[~alive], life[~alive], "o", color=colour)
        ax.loglog(q_b[alive], life[alive], "o", mfc="white", color=colour)
    ax.plot([], [], "o", mfc="white", color="gray", label="still a band at the end (lower bound)")
    ax.set_xlabel(r"nominal rate $q_b$ (1/$\tau$)")
    ax.set_ylabel("band lifetime (nominal strain)")
    ax.set_title(f"sand, L = {runs[0].length:g}", loc="left")
    nice_log_ticks(ax.yaxis)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=1)
    save_figure(fig, args.out / "band_lifetime_vs_rate", args.format)

    # -- band state over the homogeneous theory
    fig, (ax_chi, ax_v) = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.8), layout="constrained")
    q = np.logspace(-5, np.log10(0.5), 60)
    print(f"\nband at strain {args.strain:g} against the homogeneous theory at q_b and at band_rate")
    print(
        f"{'tapping':8s} {'q_b':>9s} {'band_rate':>10s} {'band_chi':>9s} {'chi_ss(q_b)':>11s} "
        f"{'chi_ss(rate)':>12s} {'band_v':>8s} {'V(rate)':>8s}"
    )
    for tapping, group in groups.items():
        colour = TAPPING_COLOURS.get(tapping)
        theory = steady_state(group[0].material, tapping, q)
        chi_curve, v_curve = theory.chi_ss, theory.v_over_v0
        ax_chi.semilogx(q, chi_curve, color=colour, lw=1.2, label=f"homogeneous theory, tapping {tapping}")
        ax_v.semilogx(q, v_curve, color=colour, lw=1.2, label=f"homogeneous theory, tapping {tapping}")
        for r in group:
            rate = band_value(r, "band_rate", args.strain)
            chi_b, v_b = band_value(r, "band_chi", args.strain), band_value(r, "band_v", args.strain)
            hom = r.summary["homogeneous_theory"]["at_q_b"] or {}
            chi_rate = r.at_strain("hom_chi_qband", args.strain)
            v_rate = r.at_strain("hom_v_qband", args.strain)
            print(
                f"{tapping:8s} {r.q_b:9.3g} {rate:10.4g} {chi_b:9.4f} {hom.get('chi_ss', math.nan):11.4f} "
                f"{chi_rate:12.4f} {v_b:8.4f} {v_rate:8.4f}"
            )
            for ax, value in ((ax_chi, chi_b), (ax_v, v_b)):
                ax.plot([r.q_b], [value], "o", mfc="white", color=colour)
                if rate > 0:  # False for NaN: no band
                    ax.plot([rate], [value], "o", color=colour)
                    ax.plot([r.q_b, rate], [value, value], ":", color=colour, lw=0.8)
    for ax in (ax_chi, ax_v):
        ax.plot([], [], "o", mfc="white", color="gray", label="band, drawn at q_b")
        ax.plot([], [], "o", color="gray", label="band, drawn at its own rate")
        ax.set_xlabel(r"rate $q$ (1/$\tau$)")
    legend_outside(ax_v)
    ax_chi.set_ylabel(rf"compactivity $\chi$ (band at strain {args.strain:g})")
    ax_v.set_ylabel(f"V/V0 (band at strain {args.strain:g})")
    ax_chi.set_yscale("log")  # the fastest rate's band chi is four times the slowest's: one scale for all
    ax_chi.set_ylim(0.15, None)
    nice_log_ticks(ax_chi.yaxis)
    save_figure(fig, args.out / "band_vs_theory", args.format)


if __name__ == "__main__":
    main()
