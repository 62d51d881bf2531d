"""The emerging band beside the homogeneous theory, across a sweep.

    shearband sweep cases/sweeps/sand_rate_sweep.toml --out runs/rate_sweep
    python postprocess/band_study.py runs/rate_sweep --out figures

Reads only each point's ``history.csv`` and ``summary.json``.  Draws, per
point (rate q_b, tapping state), the band width W/L and the band's chi
against nominal strain, with the homogeneous steady state of the paper at
the imposed rate q_b and at the band's own rate q_b L / W (``band_study.png``),
and the layer's dilation against strain (``dilation.png``); prints a table
of the narrowest band, its strain, and the final state against theory.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from shearband.io.history import read_history
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters


def load(point: Path) -> tuple[dict, dict[str, np.ndarray]]:
    return json.loads((point / "summary.json").read_text()), read_history(point / "history.csv")


def theory_chi(q: np.ndarray, params) -> np.ndarray:
    out = np.full(q.shape, np.nan)
    for i, value in enumerate(q):
        if 0.0 < value < params.q0:
            out[i] = steady_state(float(value), params).chi_ss
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="output directory of `shearband sweep`")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    points = sorted(p for p in args.sweep.iterdir() if (p / "summary.json").is_file())
    if not points:
        raise SystemExit(f"{args.sweep}: no run directories with a summary.json")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_w, ax_chi) = plt.subplots(1, 2, figsize=(11, 4.2))
    fig_v, ax_v = plt.subplots(figsize=(5.5, 4.2))
    print(f"{'point':40s} {'min W/L':>8s} {'at strain':>9s} {'final chi':>10s} {'theory chi_ss(q_b)':>18s}")
    for point in points:
        summary, hist = load(point)
        case = summary["case"]
        params = make_parameters(case["material"]["preset"], case["tapping"]["preset"],
                                 {k: v for k, v in case["material"].items() if k not in ("preset", "misalignment")}
                                 | {k: case["tapping"][k] for k in ("rho", "theta")})
        width = case["layer"]["width"]
        flowing = hist["band_width"] > 0.0
        strain, w = hist["strain"][flowing], hist["band_width"][flowing] / width
        label = point.name
        (line,) = ax_w.semilogy(strain, w, label=label)
        ax_chi.plot(strain, hist["band_chi"][flowing], color=line.get_color())
        ax_chi.plot(strain, theory_chi(summary["q_b"] / w, params), ":", color=line.get_color())
        ax_chi.axhline(steady_state(summary["q_b"], params).chi_ss, color=line.get_color(), lw=0.6, ls="--")
        ax_v.plot(hist["strain"], hist["dilation"], color=line.get_color(), label=label)
        k = int(np.argmin(w))
        theory = summary["homogeneous_theory"]["at_q_b"]
        print(f"{label:40s} {w[k]:8.4f} {strain[k]:9.4f} {summary['final']['band_chi']:10.5f} "
              f"{theory['chi_ss'] if theory else float('nan'):18.5f}")
    ax_w.set_xlabel("nominal strain")
    ax_w.set_ylabel("band width W / L")
    ax_w.legend(fontsize=7)
    ax_chi.set_xlabel("nominal strain")
    ax_chi.set_ylabel("band chi")
    ax_chi.set_title("solid: 1D band; dotted: theory at q_b L/W; dashed: theory at q_b", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "band_study.png", dpi=150)
    ax_v.set_xlabel("nominal strain")
    ax_v.set_ylabel("dilation [grain diameters]")
    ax_v.legend(fontsize=7)
    fig_v.tight_layout()
    fig_v.savefig(args.out / "dilation.png", dpi=150)


if __name__ == "__main__":
    main()
