"""Profiles of chi, q and V/V0 at chosen strains, and stress and band width against strain.

    shearband sweep cases/sweeps/band_life.toml --out runs/band_life
    python postprocess/profiles.py runs/band_life --out figures/band_life [--strains 0.01 0.05 0.1 0.2 0.3]
        [--format png]

Takes a sweep directory (every point, through ``points.json``) or run
directories; reads each run's ``fields.nc`` (xarray) and ``summary.json``.
Writes ``profiles`` (one row per run: chi, log10 q, V/V0 against y at the
chosen strains; black dashed, one key entry: the homogeneous steady state at
q_b, chi_ss, log10 q_b and V/V0) and ``band_history`` (stress and W/L
against strain, one colour per run).  The frames sample the stress; the peak
over every accepted step (``summary.json`` ``band.peak_stress``) is a star
and may lie above the sampled line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    add_format_argument,
    band_only,
    legend_outside,
    nice_log_ticks,
    runs_of,
    save_figure,
    setup_matplotlib,
)

THEORY = dict(color="k", ls="--", lw=0.8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", type=Path, nargs="+", help="a sweep directory or run directories")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--strains", type=float, nargs="+", default=[0.01, 0.05, 0.1, 0.2, 0.3])
    add_format_argument(parser)
    args = parser.parse_args()
    runs = runs_of(args.dirs)
    plt = setup_matplotlib()
    fig, axes = plt.subplots(
        len(runs), 3, figsize=(DOUBLE_COLUMN, 2.3 * len(runs)), squeeze=False, layout="constrained"
    )
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(args.strains)))
    for row, run in zip(axes, runs):
        strains = run.history["strain"]
        theory = run.summary["homogeneous_theory"]["at_q_b"] or {}
        fields = [run.field(name) for name in ("chi", "log10_q", "v")]
        for e, colour in zip(args.strains, colours):
            k = int(np.argmin(np.abs(strains - e)))
            for ax, values in zip(row, fields):
                ax.plot(run.y, values[k], color=colour, label=f"strain {strains[k]:.3g}")
        for ax, value in (
            (row[0], theory.get("chi_ss")),
            (row[1], np.log10(run.q_b)),
            (row[2], theory.get("v_over_v0")),
        ):
            if value is not None:
                ax.axhline(value, **THEORY)
        for ax, name in zip(row, (r"compactivity $\chi$", r"$\log_{10} q$ ($q$ in 1/$\tau$)", "V/V0")):
            ax.set_ylabel(name)
            if ax in axes[-1]:
                ax.set_xlabel("y (grain diameters)")
        row[1].set_ylim(np.log10(run.q_b) - 4.0, None)
        row[0].set_title(run.label("q_b", "tapping"), loc="left")
    handles, names = axes[0][1].get_legend_handles_labels()
    handles.append(axes[0][0].plot([], [], **THEORY)[0])
    names.append("homogeneous steady state\nat $q_b$ ($\\chi_{ss}$, $q_b$, V/V0)")
    legend_outside(axes[0][2], handles=handles, labels=names)
    save_figure(fig, args.out / "profiles", args.format)

    fig, (ax_s, ax_w) = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.7), layout="constrained")
    zoom = ax_s.inset_axes((0.42, 0.1, 0.54, 0.45))  # the peak comes within the first frames
    peaks = []
    for run in runs:
        h, b = run.history, run.band
        (line,) = ax_s.plot(h["strain"], h["stress"], ".-", ms=2.5, label=run.label("q_b", "tapping"))
        colour = line.get_color()
        zoom.plot(h["strain"], h["stress"], ".-", ms=3, color=colour)
        if b.get("peak_stress") is not None:
            peaks.append((b["peak_stress_strain"], b["peak_stress"]))
            for ax in (ax_s, zoom):
                ax.plot(*peaks[-1], "*", color=colour, ms=8, zorder=5)
        theory = run.summary["homogeneous_theory"]["at_q_b"]
        if theory:
            ax_s.axhline(theory["s_over_p"], color=colour, ls="--", lw=0.8)
        ax_w.plot(h["strain"], band_only(h) / run.length, color=colour)
        ax_w.plot(h["strain"], band_only(h, "participation_width") / run.length, color=colour, ls=":")
        print(
            f"{run.path.name}: peak s/p = {b['peak_stress']:.4f} at strain {b['peak_stress_strain']:.4f}; "
            f"band {b['band_start_strain']} .. {b['band_end_strain']}, narrowest W/L = "
            f"{b['narrowest_band_width_over_L']} at {b['narrowest_band_strain']}"
        )
        for e in args.strains:
            print(
                f"   strain {e:5.3f}: s/p = {run.at_strain('stress', e):.4f}, "
                f"W/L = {run.at_strain('band_width', e) / run.length:.3f} (nan: no band), "
                f"participation/L = {run.at_strain('participation_width', e) / run.length:.3f}, "
                f"contrast = {run.at_strain('band_contrast', e):.3g}"
            )
    for ax in (ax_s, ax_w):
        ax.set_xlabel(r"nominal strain $q_b t$")
        ax.set_xlim(0.0, max(r.final_strain for r in runs))
    reach = max([p[0] for p in peaks] + [0.0])
    zoom.set_xlim(0.0, max(4.0 * reach, 0.01))
    top = max([p[1] for p in peaks] + [float(np.nanmax(r.history["stress"])) for r in runs])
    zoom.set_ylim(0.6 * top, 1.05 * top)
    zoom.tick_params(labelsize=7)
    zoom.set_title("first frames", fontsize=7, pad=2)
    ax_s.set_ylabel("stress s/p")
    ax_s.set_title("(a) stress, sampled at the frames", loc="left")
    ax_w.set_yscale("log")
    nice_log_ticks(ax_w.yaxis)
    ax_w.set_ylabel("width / L")
    ax_w.set_title("(b) band width (gaps: no band)", loc="left")
    handles, names = ax_s.get_legend_handles_labels()
    for style, name in (
        ("*", "peak over every step"),
        ("--", "homogeneous s/p at $q_b$"),
        ("-", "half-maximum width"),
        (":", "participation width"),
    ):
        handles.append(ax_w.plot([], [], style, color="0.3")[0])
        names.append(name)
    legend_outside(ax_w, handles=handles, labels=names)
    save_figure(fig, args.out / "band_history", args.format)


if __name__ == "__main__":
    main()
