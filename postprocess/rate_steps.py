"""A rate-step protocol: omega, stress and dilation against strain; reversibility, a, a - b, transients.

    shearband sweep cases/sweeps/rate_steps.toml --out runs/rate_steps --workers 2
    python postprocess/rate_steps.py runs/rate_steps --point material.preset=sand --out figures/rate_steps
        [--format png]

Reads the run's ``fields.nc`` (xarray: stress, dilation, band width per frame) and
``summary.json["segments"]`` (docs/model.md "Schedules and steady state"): per
segment the rate, the tapping and the settled (or, if unsettled, final)
stress, dilation and band width; per step the direct effect ``a = d(s/p)/d
ln q_b`` at the frozen state, ``a - b`` from the settled stresses and
``dilation_90_strain``.  Prints the segments, the steps, and the
reversibility: for each tapping phase, the dilation at the same omega on the
way up and on the way down.  Writes ``rate_steps.<fmt>``: omega (rad/s),
stress (units of p_w) and dilation (grain diameters, and mm through the
experiment's grain size) against the nominal strain, tapping-on segments
shaded.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from _common import DOUBLE_COLUMN, Run, add_format_argument, band_only, run_directory, save_figure, setup_matplotlib


def fmt(value, spec: str = ".4g") -> str:
    return "-" if value is None else format(value, spec)


def segment_value(seg: dict, key: str) -> float:
    """The settled value of ``key`` (the final one if the segment did not settle)."""
    return float(seg[key] if seg["settled"] else seg[f"final_{key}"])


def reversibility(segments: list[dict]) -> list[tuple[str, float, dict, dict]]:
    """Pairs (tapping, omega, up, down) of segments at the same omega and tapping, before and after the peak."""
    pairs = []
    for tapping in dict.fromkeys(s["tapping"]["preset"] for s in segments):
        phase = [s for s in segments if s["tapping"]["preset"] == tapping]
        peak = int(np.argmax([s["q_b"] for s in phase]))
        for up in phase[:peak]:
            downs = [d for d in phase[peak + 1 :] if math.isclose(d["q_b"], up["q_b"], rel_tol=1e-9)]
            if downs:
                pairs.append((tapping, rate_label(up), up, downs[0]))
    return pairs


def rate_label(seg: dict) -> float:
    return float(seg["omega"] if seg.get("omega") is not None else seg["q_b"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "run", type=Path, help="a run directory with a loading.schedule, or a sweep directory with --point"
    )
    parser.add_argument(
        "--point",
        metavar="KEY=VALUE[,KEY=VALUE]",
        help="the sweep point to draw, by its swept values (read from points.json)",
    )
    parser.add_argument("--out", type=Path, required=True)
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    args.run = run_directory(args.run, args.point)
    run = Run(args.run)
    segments_info = run.summary.get("segments")
    if not segments_info:
        raise SystemExit(f"{args.run}: summary.json has no 'segments' (a run with a schedule is needed)")
    segments, steps = segments_info["by_segment"], segments_info["steps"]
    use_omega = all(s.get("omega") is not None for s in segments)
    unit = "omega (rad/s)" if use_omega else "q_b (1/tau_w)"
    grain_mm = 1e3 * float((run.summary["case"].get("experiment") or {}).get("grain_size", 350e-6))

    print(f"segments ({unit}; settled values, '*' = not settled: value at the segment's end)")
    print(
        f"{'k':>2s} {'from':>6s} {'rate':>8s} {'tap':3s} {'settled at':>10s} {'s/p_w':>9s} {'dilation':>9s} {'W':>7s}"
    )
    for s in segments:
        mark = "" if s["settled"] else "*"
        since = f"{s['settled_strain'] - s['start_strain']:.2f}" if s["settled"] else "-"
        print(
            f"{s['index']:2d} {s['start_strain']:6.2f} {rate_label(s):8.3g} {s['tapping']['preset']:3s} "
            f"{since:>10s} {segment_value(s, 'stress'):9.5f}{mark} {segment_value(s, 'dilation'):9.4f}{mark} "
            f"{segment_value(s, 'band_width'):7.2f}{mark}"
        )
    print("(settled at: strain after the segment's start where the quiet window begins)")
    print("\nsteps: a = d(s/p)/d ln q_b at the frozen state, a - b from the settled stresses")
    print(
        f"{'strain':>6s} {'change':8s} {'q_before':>9s} {'q_after':>9s} {'jump':>9s} {'a':>8s} {'a-b':>8s} "
        f"{'d dil':>8s} {'dil 90%':>8s}"
    )
    for st in steps:
        print(
            f"{st['strain']:6.2f} {'+'.join(st['changed']):8s} {st['q_before']:9.3e} {st['q_after']:9.3e} "
            f"{fmt(st['stress_jump'], '+.5f'):>9s} {fmt(st['a'], '.5f'):>8s} {fmt(st['a_minus_b'], '.5f'):>8s} "
            f"{fmt(st['dilation_settled_change'], '+.4f'):>8s} {fmt(st['dilation_90_strain'], '.3f'):>8s}"
        )
    print("\nreversibility: the same rate on the way up and down ('*' = not settled)")
    print(
        f"{'tap':3s} {'rate':>8s} {'dil up':>9s} {'dil down':>9s} {'down-up':>9s} {'mm':>8s} {'s up':>9s} "
        f"{'s down':>9s} {'W up':>7s} {'W down':>7s}"
    )
    for tapping, rate, up, down in reversibility(segments):
        du, dd = segment_value(up, "dilation"), segment_value(down, "dilation")
        su, sd = segment_value(up, "stress"), segment_value(down, "stress")
        mu = "" if up["settled"] else "*"
        md = "" if down["settled"] else "*"
        print(
            f"{tapping:3s} {rate:8.3g} {du:9.4f}{mu} {dd:9.4f}{md} {dd - du:+9.4f} {(dd - du) * grain_mm:+8.4f} "
            f"{su:9.5f} {sd:9.5f} {segment_value(up, 'band_width'):7.2f} {segment_value(down, 'band_width'):7.2f}"
        )

    h = run.history
    strain = h["strain"]
    starts = np.array([s["start_strain"] for s in segments])
    rates = np.array([rate_label(s) for s in segments])
    plt = setup_matplotlib()
    fig, axes = plt.subplots(4, 1, figsize=(DOUBLE_COLUMN, 6.4), sharex=True, layout="constrained")
    step_x = np.append(starts, strain[-1])
    axes[0].step(step_x, np.append(rates, rates[-1]), where="post", color="k")
    axes[0].set_yscale("log")
    axes[0].set_ylabel(unit.replace("omega", "$\\omega$"))
    axes[1].plot(strain, h["stress"], color="tab:red", lw=1)
    axes[1].set_ylabel("stress $s/p_w$")
    axes[2].plot(strain, h["dilation"], color="tab:blue", lw=1)
    axes[2].set_ylabel("dilation ($a$, grains)")
    right = axes[2].twinx()
    lo, hi = axes[2].get_ylim()
    right.set_ylim(lo * grain_mm, hi * grain_mm)
    right.set_ylabel("dilation (mm)")
    right.grid(False)
    axes[3].plot(strain, band_only(h), color="tab:green", lw=1)
    axes[3].set_ylabel("band width W ($a$)\n(gaps: no band)")
    axes[3].set_xlabel("nominal strain $\\int q_b\\,dt$")
    for s in segments:
        end = min(s["end_strain"], float(strain[-1]))
        if s["tapping"]["preset"] != "off" or s["tapping"]["rho"] > 0.0:
            for ax in axes:
                ax.axvspan(s["start_strain"], end, color="tab:orange", alpha=0.08, lw=0)
        if s["settled"]:
            axes[1].axvline(s["detected_strain"], color="0.6", lw=0.6, ls=":")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Patch(color="tab:orange", alpha=0.2, label="tapping on"),
        Line2D([], [], color="0.6", lw=0.8, ls=":", label="segment settled (detected)"),
    ]
    fig.legend(handles=handles, loc="outside upper center", ncol=2, frameon=False)
    save_figure(fig, args.out / "rate_steps", args.format)
    (args.out / "rate_steps.json").write_text(json.dumps({"segments": segments, "steps": steps}, indent=1))
    print(f"wrote {args.out / 'rate_steps.json'}")


if __name__ == "__main__":
    main()
