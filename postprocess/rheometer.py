"""What the rheometer reads: the layer's steady dilation against omega (rad/s), in mm.

    shearband sweep cases/sweeps/rheometer.toml --out runs/rheometer --workers 2
    python postprocess/rheometer.py runs/rheometer --out figures/rheometer [--format png]

Reads each point's ``summary.json``: the rotation rate ``omega`` (the
segment's, from ``loading.omega`` and ``[experiment]``), the settled (or, if
unsettled, final) ``dilation`` in grain diameters, and the experiment's
constants.  The dilation becomes a thickness change in mm through the grain
size ``a`` (docs/model.md "Units and scalings"); what a rheometer reads is the
change of the layer's thickness between rates, so both curves are drawn
relative to the slowest rate ``omega_ref`` of the sweep::

    layer:        dh(omega) = a [dilation(omega) - dilation(omega_ref)]
    homogeneous:  dh(omega) = h [V/V0(q_b) - V/V0(q_ref)],   q_b = tau r omega / h

(the paper's Fig. 1 for a band of the experiment's height ``h``; also drawn for
the whole layer's height ``L a``, the dilation of a layer flowing uniformly).
Writes ``rheometer.<fmt>`` (sand | glass, tapping off solid, on dashed) and
prints the numbers, with the interior minima (the non-monotonic volume) of each curve.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from _common import add_format_argument, load_sweep, save_figure, setup_matplotlib

from shearband.api import steady_state

#: docs/model.md "Units and scalings": the defaults of [experiment].
DEFAULTS = {"grain_size": 350e-6, "grain_density": 1600.0, "pressure": 7e3, "cell_radius": 9.5e-3, "band_height": 1e-3}


def experiment(summary: dict) -> dict[str, float]:
    """The run's experiment constants (the defaults where the summary has none)."""
    given = summary["case"].get("experiment") or {}
    values = {k: float(given.get(k, v)) for k, v in DEFAULTS.items()}
    values["tau"] = values["grain_size"] * math.sqrt(values["grain_density"] / values["pressure"])
    return values


def number(value) -> float:
    """A summary.json number; null (a value that does not exist) as NaN."""
    return math.nan if value is None else float(value)


def point(run) -> dict:
    s = run.summary
    seg = s["segments"]["by_segment"][0]
    exp = experiment(s)
    settled = bool(seg["settled"])
    dilation = float(seg["dilation"] if settled else s["final"]["dilation"])
    omega = seg.get("omega")
    if omega is None:
        omega = run.q_b * exp["band_height"] / (exp["tau"] * exp["cell_radius"])
    return {
        "material": s["case"]["material"]["preset"],
        "tapping": run.tapping,
        "omega": float(omega),
        "q_b": run.q_b,
        "settled": settled,
        "dilation": dilation,
        "band": bool(s["final"]["band"]),
        "W": number(s["final"]["band_width"]),
        "strain": number(s["final"]["strain"]),
        "L": run.length,
        "cells": int(s["case"]["layer"]["cells"]),
        "exp": exp,
    }


def dips(omega: np.ndarray, values: np.ndarray) -> str:
    """The interior local minima of a curve, each with its depth below the highest value at slower rates."""
    found = [k for k in range(1, len(values) - 1) if values[k] < values[k - 1] and values[k] < values[k + 1]]
    if not found:
        return "monotonic (no interior minimum)"
    return ", ".join(
        f"minimum at omega = {omega[k]:.3g} rad/s, {np.max(values[:k]) - values[k]:.4f} mm "
        f"below the maximum at slower rates"
        for k in found
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="output directory of `shearband sweep`")
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = [point(r) for r in load_sweep(args.sweep)]
    materials = sorted({r["material"] for r in rows}, key=["sand", "glass"].index)
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, len(materials), figsize=(5.0 * len(materials) + 2.4, 4.4), squeeze=False)
    handles = {}
    for ax, material in zip(axes[0], materials):
        for tapping, style, colour in (("off", "-", "tab:blue"), ("on", "--", "tab:orange")):
            group = sorted(
                (r for r in rows if r["material"] == material and r["tapping"] == tapping), key=lambda r: r["omega"]
            )
            if not group:
                continue
            exp, L = group[0]["exp"], group[0]["L"]
            a_mm, h_mm = 1e3 * exp["grain_size"], 1e3 * exp["band_height"]
            omega = np.array([r["omega"] for r in group])
            layer = a_mm * (np.array([r["dilation"] for r in group]) - group[0]["dilation"])
            dense = np.logspace(np.log10(omega[0]), np.log10(omega[-1]), 120)
            to_q = exp["tau"] * exp["cell_radius"] / exp["band_height"]
            v = steady_state(material, tapping, dense * to_q).v_over_v0
            v_points = steady_state(material, tapping, omega * to_q).v_over_v0
            band = h_mm * (v - v[0])
            whole = L * a_mm * (v - v[0])
            h = ax.plot(omega, layer, style, color=colour, marker="o", ms=5)[0]
            handles[f"1D layer (L = {L:g} a), tapping {tapping}"] = h
            loose = [r for r in group if not r["settled"]]
            if loose:
                ring = ax.scatter(
                    [r["omega"] for r in loose],
                    [a_mm * (r["dilation"] - group[0]["dilation"]) for r in loose],
                    s=120,
                    facecolors="none",
                    edgecolors="0.5",
                    zorder=4,
                )
                handles["not settled by the strain cap (final value)"] = ring
            h = ax.plot(dense, band, style, color="k", lw=1.2)[0]
            handles[f"homogeneous, band h = {h_mm:g} mm, tapping {tapping}"] = h
            h = ax.plot(dense, whole, style, color="0.6", lw=1.0)[0]
            handles[f"homogeneous, whole layer L a = {L * a_mm:g} mm, tapping {tapping}"] = h
            print(f"{material} tapping {tapping} (N = {group[0]['cells']}; relative to omega = {omega[0]:.3g} rad/s)")
            print(
                f"  {'omega':>8s} {'q_b':>9s} {'state':8s} {'W/a':>7s} {'layer mm':>9s} {'band h mm':>9s} "
                f"{'layer La mm':>11s}"
            )
            hom_band = h_mm * (v_points - v_points[0])
            hom_whole = L * a_mm * (v_points - v_points[0])
            for r, dl, hb, hw in zip(group, layer, hom_band, hom_whole):
                state = ("band" if r["band"] else "uniform") + ("" if r["settled"] else "*")
                print(f"  {r['omega']:8.3g} {r['q_b']:9.3e} {state:8s} {r['W']:7.2f} {dl:+9.4f} {hb:+9.4f} {hw:+11.4f}")
            print(f"  layer: {dips(omega, layer)}")
            print(f"  homogeneous (band h): {dips(dense, band)}; (whole layer): {dips(dense, whole)}")
        ax.set_xscale("log")
        ax.set_xlabel("rotation rate $\\omega$ (rad/s)")
        ax.set_ylabel("change of thickness (mm)")
        ax.set_title(material)
    fig.legend(
        list(handles.values()),
        list(handles.keys()),
        loc="center left",
        bbox_to_anchor=(0.74, 0.5),
        fontsize=7,
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 0.74, 1))
    save_figure(fig, args.out / "rheometer", args.format)
    print("(* = not settled by the strain cap)")


if __name__ == "__main__":
    main()
