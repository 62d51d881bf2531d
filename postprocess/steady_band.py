"""The steady band against the rate q_b: is there one, how wide, where it sits, and its state.

    shearband sweep cases/sweeps/steady_band_rate.toml --out runs/steady_band --workers 2
    python postprocess/steady_band.py runs/steady_band --out figures/steady_band [--format png]

Reads each point's ``summary.json`` (``final``, ``segments``) and classifies
its end state: a *band* (``band_contrast >= 2``), *no band* (uniform flow,
contrast below 2) and whether the run *settled* (``segments.by_segment[0]
.settled``, docs/model.md "Schedules and steady state") or stopped at the
strain cap still changing.  Under an overburden the band's own rate in its
own units is ``q_loc = band_rate / P(y_c)^(1/2)`` with ``P(y) = 1 + G (L -
y)/L`` at the band's centre ``y_c`` (docs/model.md "Overburden"); the band's
chi and V/V0 are compared with the homogeneous steady state at ``q_loc``
(:func:`shearband.api.steady_state`), not with summary.json's columns (which
are at ``band_rate`` in wall units).  Writes

* ``steady_width.<fmt>``: the steady half-maximum width W (grain diameters)
  against q_b, one panel per material, colour = G, filled = tapping off, open
  = on; points without a band are drawn in a separate strip below the axis
  (never as W = L), unsettled points with a grey ring;
* ``steady_band_theory.<fmt>``: band chi and band V/V0 of the points with a
  band against q_loc over the homogeneous curves chi_ss(q), V/V0(q);

and prints one table row per point.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from _common import add_format_argument, load_sweep, save_figure, setup_matplotlib

from shearband.api import steady_state

G_COLOURS = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown")


def pressure(G: float, y: float, length: float) -> float:
    """``P(y) = p/p_w = 1 + G (L - y)/L``."""
    return 1.0 + G * (length - y) / length


def number(value) -> float:
    """A summary.json number; null (a value that does not exist) as NaN."""
    return math.nan if value is None else float(value)


def point(run) -> dict:
    """The end state of one run, with the theory at the band's local rate."""
    s = run.summary
    f, seg = s["final"], s["segments"]["by_segment"][0]
    case = s["case"]
    G = float(case["layer"].get("overburden", 0.0))
    L = run.length
    band = bool(f["band"])
    row = {
        "material": case["material"]["preset"],
        "tapping": run.tapping,
        "G": G,
        "q_b": run.q_b,
        "cells": int(case["layer"]["cells"]),
        "summary_L": L,
        "band": band,
        "settled": bool(seg["settled"]),
        "settled_strain": seg["settled_strain"],
        "strain": number(f["strain"]),
        "W": number(f["band_width"]),
        "extent": number(f["band_extent"]),
        "count": int(f["band_count"]),
        "center": number(f["band_center"]),
        "stress": number(f["stress"]),
        "dilation": number(f["dilation"]),
        "band_rate": number(f["band_rate"]),
        "band_chi": number(f["band_chi"]),
        "band_v": number(f["band_v"]),
        "wall_time": float(s["run"].get("wall_time_s", math.nan)),
    }
    P = pressure(G, row["center"], L)
    row["P"] = P
    row["q_loc"] = row["band_rate"] / math.sqrt(P)
    row["chi_ss"], row["v_ss"] = math.nan, math.nan
    if 1e-300 <= row["q_loc"] < 2.0:
        th = steady_state(row["material"], row["tapping"], row["q_loc"])
        row["chi_ss"], row["v_ss"] = float(th.chi_ss[0]), float(th.v_over_v0[0])
    return row


def table(rows: list[dict]) -> None:
    print(
        f"{'mat':5s} {'tap':3s} {'G':>8s} {'q_b':>8s} {'N':>4s} {'state':9s} {'settled@':>8s} {'W':>7s} "
        f"{'extent':>7s} {'n':>2s} {'y_c':>6s} {'s/p_w':>8s} {'dil':>7s} {'q_loc':>9s} {'chi_b':>7s} "
        f"{'chi_ss':>7s} {'V_b':>7s} {'V_ss':>7s} {'wall':>5s}"
    )
    for r in rows:
        state = ("band" if r["band"] else "no band") + ("" if r["settled"] else "*")
        settled = f"{r['settled_strain']:.2f}" if r["settled"] else f">{r['strain']:.1f}"
        print(
            f"{r['material']:5s} {r['tapping']:3s} {r['G']:8.4g} {r['q_b']:8.1e} {r['cells']:4d} {state:9s} "
            f"{settled:>8s} {r['W']:7.3f} {r['extent']:7.3f} {r['count']:2d} {r['center']:6.2f} "
            f"{r['stress']:8.5f} {r['dilation']:7.3f} {r['q_loc']:9.3e} {r['band_chi']:7.4f} "
            f"{r['chi_ss']:7.4f} {r['band_v']:7.4f} {r['v_ss']:7.4f} {r['wall_time']:5.1f}"
        )
    print("(* = not settled by the strain cap; W, extent, y_c in grain diameters; q_loc = band_rate / P(y_c)^(1/2))")


def width_figure(plt, rows: list[dict], path: Path, fmt: str) -> None:
    from matplotlib.lines import Line2D

    materials = sorted({r["material"] for r in rows}, key=["sand", "glass"].index)
    Gs = sorted({r["G"] for r in rows})
    lengths = {float(r["summary_L"]) for r in rows}
    fig, axes = plt.subplots(1, len(materials), figsize=(5.0 * len(materials) + 2.6, 4.4), sharey=True, squeeze=False)
    banded_w = [r["W"] for r in rows if r["band"]] or [1.0]
    strip = 0.35 * min(banded_w)  # the "no band" strip, below every band's W
    for ax, material in zip(axes[0], materials):
        for k, G in enumerate(Gs):
            colour = G_COLOURS[k % len(G_COLOURS)]
            for tapping, filled in (("off", True), ("on", False)):
                group = sorted(
                    (r for r in rows if r["material"] == material and r["G"] == G and r["tapping"] == tapping),
                    key=lambda r: r["q_b"],
                )
                banded = [r for r in group if r["band"]]
                if banded:
                    ax.plot(
                        [r["q_b"] for r in banded],
                        [r["W"] for r in banded],
                        "-" if filled else "--",
                        color=colour,
                        marker="o",
                        mfc=colour if filled else "white",
                        mec=colour,
                        ms=6,
                    )
                    loose = [r for r in banded if not r["settled"]]
                    ax.scatter(
                        [r["q_b"] for r in loose],
                        [r["W"] for r in loose],
                        s=150,
                        facecolors="none",
                        edgecolors="0.5",
                        linewidths=1.2,
                        zorder=4,
                    )
                none = [r for r in group if not r["band"]]
                offset = (1.0 + 0.12 * k) * (1.0 if filled else 0.72)
                ax.scatter(
                    [r["q_b"] for r in none],
                    [strip * offset] * len(none),
                    marker="x" if filled else "+",
                    color=colour,
                    s=40,
                    zorder=5,
                )
        ax.axhline(strip * 1.5, color="0.3", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(strip * 0.5, 1.6 * max(banded_w))
        ax.set_xlabel("nominal rate $q_b$ ($1/\\tau_w$)")
        ax.set_title(f"{material}, L = {', '.join(f'{x:g}' for x in sorted(lengths))} grain diameters")
        ax.text(
            1.0,
            strip * 1.55,
            " no band below this line (uniform flow) ",
            transform=ax.get_yaxis_transform(),
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.3",
        )
    axes[0][0].set_ylabel("steady band width W (grain diameters $a$)")
    handles = [Line2D([], [], color=G_COLOURS[k % len(G_COLOURS)], lw=2, label=f"G = {G:g}") for k, G in enumerate(Gs)]
    handles += [
        Line2D([], [], color="k", marker="o", ls="-", label="band, tapping off"),
        Line2D([], [], color="k", marker="o", mfc="white", ls="--", label="band, tapping on"),
        Line2D([], [], color="k", marker="x", ls="", label="no band, tapping off"),
        Line2D([], [], color="k", marker="+", ls="", label="no band, tapping on"),
        Line2D(
            [], [], color="0.5", marker="o", mfc="none", ms=12, ls="", label="not settled by the strain cap (final W)"
        ),
    ]
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=(0.79, 0.5), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 0.79, 1))
    save_figure(fig, path, fmt)
    plt.close(fig)


def theory_figure(plt, rows: list[dict], path: Path, fmt: str) -> None:
    materials = sorted({r["material"] for r in rows}, key=["sand", "glass"].index)
    Gs = sorted({r["G"] for r in rows})
    fig, axes = plt.subplots(2, len(materials), figsize=(5.0 * len(materials) + 2.2, 7.0), sharex=True, squeeze=False)
    banded = [r for r in rows if r["band"]]
    top = min(1.0, 3.0 * max([r["q_loc"] for r in banded] or [1e-2]))
    q = np.logspace(-7, np.log10(top), 200)
    handles = {}
    for j, material in enumerate(materials):
        for tapping, style in (("off", "-"), ("on", "--")):
            th = steady_state(material, tapping, q)
            for i, values in enumerate((th.chi_ss, th.v_over_v0)):
                h = axes[i][j].plot(q, values, style, color="k", lw=1)[0]
            handles[f"homogeneous theory, tapping {tapping}"] = h
        for k, G in enumerate(Gs):
            colour = G_COLOURS[k % len(G_COLOURS)]
            for tapping, filled in (("off", True), ("on", False)):
                group = [r for r in banded if r["material"] == material and r["G"] == G and r["tapping"] == tapping]
                if not group:
                    continue
                for i, key in enumerate(("band_chi", "band_v")):
                    h = axes[i][j].scatter(
                        [r["q_loc"] for r in group],
                        [r[key] for r in group],
                        color=colour,
                        facecolors=colour if filled else "white",
                        edgecolors=colour,
                        s=30,
                    )
                handles[f"band, G = {G:g}, tapping {tapping}"] = h
        axes[0][j].set_title(material)
        axes[1][j].set_xlabel("band's local rate $q_{loc}$ = band_rate / $P(y_c)^{1/2}$ ($1/\\tau(y_c)$)")
        axes[1][j].set_xscale("log")
    axes[0][0].set_ylabel("band $\\chi$ (units of $\\epsilon_Z$)")
    axes[1][0].set_ylabel("band $V/V_0$ (dimensionless)")
    fig.legend(
        list(handles.values()),
        list(handles.keys()),
        loc="center left",
        bbox_to_anchor=(0.80, 0.5),
        fontsize=7,
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 0.80, 1))
    save_figure(fig, path, fmt)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="output directory of `shearband sweep`")
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = sorted(
        (point(r) for r in load_sweep(args.sweep)),
        key=lambda r: (r["material"] != "sand", r["tapping"], r["G"], r["q_b"]),
    )
    table(rows)
    plt = setup_matplotlib()
    width_figure(plt, rows, args.out / "steady_width", args.format)
    theory_figure(plt, rows, args.out / "steady_band_theory", args.format)


if __name__ == "__main__":
    main()
