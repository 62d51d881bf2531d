"""FiPy at 1 %: the FiPy steppers beside the native default at equal accuracy in W.

    python postprocess/benchmark_fipy.py --out DIR [--quick]

The goal: "FiPy at 1 % costs at most 30 times native."  The scene is the
localizing benchmark, ``cases/benchmark_scene.toml`` (sand, no tapping,
L = 50, elastic mu = 100, q_b = 1e-3, a frame every strain 0.1), here to
strain 0.5 on N = 200 cells.  Accuracy is the largest relative error of the
participation width W at strains 0.1, 0.2, 0.5 against the time-converged
values on the same grid (``CONVERGED_W[200]`` of ``_common.py``: 6.136,
8.594, 13.089), so it measures the time error only.

For FiPy ``bdf2``, FiPy ``backward_euler`` and the native default
(rodas4p), each run in this process after one untimed warm-up run, rtol
descends over :data:`RTOLS` (atol the default) until W is within 1 % at an
rtol <= 1e-3, or a run exceeds its wall-clock budget (it is then
abandoned).  Wall time is that of the integration
(``Simulation.run_in_memory``), the best of ``repeats`` runs; for FiPy
the sweeps per attempt (rejected and failed attempts included) are
reported beside the steps.  Reported per
stepper: the cheapest run within 1 % on the ladder 1e-3, 3e-4,
1e-4, ... (rtol, wall time, error; the "1 % rtol"), and the ratio of each
FiPy stepper's time there to the native one's.  The looser rungs 1e-2 and
3e-3 are reported beside it ("any rtol"): their W errors need not fall
with rtol (errors of opposite sign cancel), so a loose run within 1 % may
be luck.

The grid: FiPy bdf2 and native at their 1 % rtol are run again on N = 400,
beside a tight native reference (rodas4p, rtol 1e-10) on N = 200 and 400.
The two backends discretize space identically, so at equal N they must give
the same W to within their time errors; the N = 200 to 400 change of the
tight references, times 4/3 (Richardson, second order in dy), estimates
the spatial error of N = 200.

:func:`measure` returns everything as a dict (``benchmark_speed.py`` may
call it; ``ratio_to_native`` maps each FiPy stepper to its time ratio at
1 % on the ladder, ``ratio_to_native_any_rtol`` the same with the
looser rungs); :func:`main` prints it, writes ``DIR/benchmark_fipy.json`` and
``DIR/benchmark_fipy.<format>`` (error against wall time, log-log, one line per
stepper, points labelled by rtol).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from _common import (
    CONVERGED_W,
    SINGLE_COLUMN,
    LastState,
    add_format_argument,
    at,
    benchmark_case,
    legend_outside,
    participation_width,
    save_figure_as,
    setup_matplotlib,
)

from shearband.run.simulation import Simulation
from shearband.solvers.registry import default_stepper

CELLS = 200
STRAIN = 0.5
STRAINS = (0.1, 0.2, 0.5)
#: time-converged W on N = 200 (``_common.CONVERGED_W``)
REFERENCE: dict[float, float] = CONVERGED_W[CELLS]
TARGET = 0.01
#: FiPy's allowance: at most this many times the native wall time at 1 %
GOAL_RATIO = 30.0
RTOLS = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6)
#: the ladder starts here: every stepper is run down to at least this rtol
LADDER_START = 1e-3
NATIVE = f"native {default_stepper('native')}"
STEPPERS: dict[str, dict[str, object]] = {
    "fipy bdf2": {"backend": "fipy", "stepper": "bdf2"},
    "fipy backward_euler": {"backend": "fipy", "stepper": "backward_euler"},
    NATIVE: {"backend": "native"},
}
TIGHT = {"backend": "native", "stepper": "rodas4p", "rtol": 1e-10, "atol": 1e-14}


class OverBudget(Exception):
    """A run went past its wall-clock budget."""


def run(cells: int, numerics: dict[str, object], budget: float = np.inf) -> dict[str, object]:
    """One run of the scene to :data:`STRAIN` in this process: wall time, counters, W per frame.

    Past ``budget`` seconds the run is abandoned (``finished`` False, with
    the strain it reached).
    """
    sim = Simulation(benchmark_case(cells, STRAIN, numerics))
    start = time.perf_counter()

    def on_step(_state) -> None:
        if time.perf_counter() - start > budget:
            raise OverBudget

    last = LastState(on_step if np.isfinite(budget) else None)
    try:
        frames = sim.run_in_memory(last)
    except OverBudget:
        return {
            "finished": False,
            "wall_time": time.perf_counter() - start,
            "reached_strain": float(last.state.t * sim.case.loading.q),
            **last.state.stats(),
        }
    wall = time.perf_counter() - start
    dy = sim.case.layer.width / cells
    return {
        "finished": True,
        "wall_time": wall,
        **last.state.stats(),
        **sweeps(sim),
        "strain": [round(f.strain, 6) for f in frames],
        "W": [participation_width(f.fields["q"], dy) for f in frames],
    }


def sweeps(sim: Simulation) -> dict[str, object]:
    """A FiPy stepper's sweeps and attempts (every attempt, rejected or failed ones too), else nothing."""
    stepper = sim.integrator.stepper
    if not hasattr(stepper, "sweeps"):
        return {}
    return {
        "sweeps": stepper.sweeps,
        "attempts": stepper.attempts,
        "sweeps_per_attempt": stepper.sweeps / max(stepper.attempts, 1),
    }


def w_error(r: dict[str, object]) -> float:
    """Largest relative error of W at :data:`STRAINS` against :data:`REFERENCE` (nan if unfinished)."""
    if not r["finished"]:
        return float("nan")
    return max(abs(at(r, e) / REFERENCE[e] - 1.0) for e in STRAINS)


def timed(cells: int, numerics: dict[str, object], repeats: int, budget: float) -> dict[str, object]:
    """The best of ``repeats`` runs (one only if the first is abandoned)."""
    best = run(cells, numerics, budget)
    for _ in range(repeats - 1):
        if not best["finished"]:
            break
        again = run(cells, numerics, budget)
        if again["wall_time"] < best["wall_time"]:
            best = again
    return best


def ladder(label: str, numerics: dict[str, object], repeats: int, budget: float) -> dict[str, object]:
    """rtol down :data:`RTOLS` until within :data:`TARGET` at rtol <= :data:`LADDER_START`, or over budget."""
    run(CELLS, {**numerics, "rtol": RTOLS[0]})  # warm-up, untimed
    runs = []
    for rtol in RTOLS:
        r = timed(CELLS, {**numerics, "rtol": rtol}, repeats, budget)
        r.update(rtol=rtol, error=w_error(r))
        runs.append(r)
        w = (
            "  ".join(f"W({e:g}) = {at(r, e):7.4f}" for e in STRAINS)
            if r["finished"]
            else f"abandoned at strain {r['reached_strain']:.3f}"
        )
        per = f", {r['sweeps_per_attempt']:.2f} sweeps per attempt" if "sweeps" in r else ""
        print(
            f"  {label:22s} rtol {rtol:7.1e}: {r['wall_time']:8.2f} s, {r['steps']:5d} steps "
            f"({r['rejected_steps']} rejected, {r['newton_iterations']} Newton its / sweeps{per}), "
            f"error {100 * r['error']:.3f} %  {w}",
            flush=True,
        )
        if not r["finished"] or (r["error"] <= TARGET and rtol <= LADDER_START):
            break
    return {"runs": runs, "cheapest": cheapest(runs, LADDER_START), "cheapest_any_rtol": cheapest(runs)}


def cheapest(runs: list[dict[str, object]], rtol_max: float = np.inf) -> dict[str, object] | None:
    """The fastest run within :data:`TARGET` among those with rtol <= ``rtol_max``."""
    ok = [r for r in runs if r["finished"] and r["rtol"] <= rtol_max and r["error"] <= TARGET]
    if not ok:
        return None
    r = min(ok, key=lambda x: x["wall_time"])
    return {"rtol": r["rtol"], "wall_time": r["wall_time"], "error": r["error"]}


def grid_check(results: dict[str, dict]) -> dict[str, object]:
    """W on N = 200 and 400: FiPy bdf2 and native at their 1 % rtol, and the tight references."""
    out: dict[str, object] = {}
    for cells in (CELLS, 2 * CELLS):
        r = run(cells, TIGHT)
        out[f"tight N={cells}"] = {e: at(r, e) for e in STRAINS}
    for label in ("fipy bdf2", NATIVE):
        best = results[label]["cheapest"]
        if best is None:
            continue
        numerics = {**STEPPERS[label], "rtol": best["rtol"]}
        r200 = next(r for r in results[label]["runs"] if r["rtol"] == best["rtol"])
        r400 = run(2 * CELLS, numerics)
        out[f"{label} N={CELLS}"] = {e: at(r200, e) for e in STRAINS}
        out[f"{label} N={2 * CELLS}"] = {e: at(r400, e) for e in STRAINS}
        out[f"{label} rtol"] = best["rtol"]
    coarse, fine = out[f"tight N={CELLS}"], out[f"tight N={2 * CELLS}"]
    out[f"spatial error N={CELLS} (Richardson)"] = {e: 4.0 / 3.0 * (coarse[e] / fine[e] - 1.0) for e in STRAINS}
    return out


def measure(quick: bool) -> dict[str, object]:
    """The whole benchmark; ``quick``: one timed run per rtol and a 120 s budget (else best of 3, 600 s)."""
    repeats, budget = (1, 120.0) if quick else (3, 600.0)
    print(
        f"FiPy at 1 %: N = {CELLS}, strain {STRAIN}, W at strains {STRAINS} against "
        f"{REFERENCE}; best of {repeats}, budget {budget:.0f} s per run",
        flush=True,
    )
    results = {label: ladder(label, numerics, repeats, budget) for label, numerics in STEPPERS.items()}
    ratios: dict[str, dict[str, float]] = {"cheapest": {}, "cheapest_any_rtol": {}}
    for key, title in (("cheapest", "on the ladder from 1e-3"), ("cheapest_any_rtol", "any rtol")):
        print(f"  at 1 %, {title}:")
        native = results[NATIVE][key]
        for label in STEPPERS:
            best = results[label][key]
            if best is None:
                print(f"    {label:22s} no run within {100 * TARGET:g} %")
                continue
            line = (
                f"    {label:22s} rtol {best['rtol']:.0e}, {best['wall_time']:.2f} s, error {100 * best['error']:.3f} %"
            )
            if label != NATIVE and native is not None:
                ratios[key][label] = best["wall_time"] / native["wall_time"]
                line += f"; {ratios[key][label]:.1f} x native (goal <= {GOAL_RATIO:g} x)"
            print(line)
    grid = grid_check(results)
    print(f"  grid: W at strains {STRAINS}")
    for key, ws in grid.items():
        if isinstance(ws, dict):
            fmt = "{:8.3%}" if key.startswith("spatial") else "{:8.4f}"
            print(f"    {key:34s} " + "  ".join(fmt.format(ws[e]) for e in STRAINS))
    return {
        "cells": CELLS,
        "strain": STRAIN,
        "strains": STRAINS,
        "reference": REFERENCE,
        "target": TARGET,
        "goal_ratio": GOAL_RATIO,
        "repeats": repeats,
        "budget": budget,
        "steppers": STEPPERS,
        "results": results,
        "ratio_to_native": ratios["cheapest"],
        "ratio_to_native_any_rtol": ratios["cheapest_any_rtol"],
        "grid": grid,
    }


def plot(data: dict[str, object], path: Path) -> None:
    plt = setup_matplotlib()
    fig, ax = plt.subplots(figsize=(SINGLE_COLUMN + 0.6, 3.0), layout="constrained")
    for k, (label, res) in enumerate(data["results"].items()):
        runs = [r for r in res["runs"] if r["finished"]]
        t = [r["wall_time"] for r in runs]
        e = [100 * r["error"] for r in runs]
        ax.plot(t, e, "o-", color=f"C{k}", label=label)
        for r, x, y in zip(runs, t, e):
            ax.annotate(
                f"{r['rtol']:.0e}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, color=f"C{k}"
            )
    ax.axhline(100 * data["target"], color="k", lw=0.8, ls="--")
    native = data["results"][NATIVE]["cheapest"]
    if native is not None:
        ax.axvline(
            data["goal_ratio"] * native["wall_time"],
            color="grey",
            lw=0.8,
            ls=":",
            label=f"{data['goal_ratio']:g} x native at 1 %",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the integration (s)")
    ax.set_ylabel("max relative error of W\nat strains 0.1, 0.2, 0.5 (%)")
    ax.set_title(f"FiPy against native, N = {data['cells']}, strain {data['strain']}\n(point labels: rtol)", loc="left")
    legend_outside(ax)
    save_figure_as(fig, path, quiet=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true", help="one timed run per rtol, a 120 s budget")
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    data = measure(args.quick)
    (args.out / "benchmark_fipy.json").write_text(json.dumps(data, indent=1, default=str))
    plot(data, args.out / f"benchmark_fipy.{args.format}")
    print(f"benchmark took {time.perf_counter() - start:.0f} s; wrote {args.out}/benchmark_fipy.json, .{args.format}")


if __name__ == "__main__":
    main()
