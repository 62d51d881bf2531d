"""Speed at equal accuracy: the native integrators beside scipy's BDF on the method-of-lines system.

    python postprocess/benchmark_speed.py --out DIR [--quick]
    python postprocess/benchmark_speed.py --studies --out DIR [--quick] [--sweeps NAME ...]

The localizing benchmark scene, ``cases/benchmark_scene.toml`` (sand, no
tapping, L = 50, elastic loading mu = 100, s(0) = 0, q_b = 1e-3, chi = 0.08
plus a Gaussian seed 0.02 at y = 25 of width 2, c0 = ell = 1, a frame every
strain 0.1), with each goal's N, strain and numerics set.  Accuracy is the
participation width ``W = (sum |q| dy)^2 / sum q^2 dy`` of each frame
(computed here from the frame's q, so a change of the ``band_width``
observable does not move these numbers), against a time-converged run on
the same grid (native rodas4p at a very tight rtol).

Goal 1 (N = 3200, strain 1; ``--quick``: N = 800): the default numerics
(rodas4p, rtol 1e-4) and the former default bdf2 at that rtol, in this
process, beside
``scipy.integrate.solve_ivp(method="BDF")`` with a finite-difference sparse
Jacobian (``postprocess/scipy_mol.py``) at rtol 1e-5: W at strains 0.5 and
1.0 and the ratio of integration wall times.  The finite-difference
Jacobian costs N + 1 rate evaluations (the dense stress row puts every
column in one group), so at N = 3200 the scipy run is abandoned after
``--budget`` (15) times the slower native run and the speed-up reported as
a lower bound, with the strain it reached.

Goal 2 (N = 200, strain 2): whole processes, ``python -m shearband run
cases/benchmark_scene.toml --set layer.cells=200 --set loading.strain=2.0``
(the default numerics, then ``--set numerics.stepper="bdf2"``, and rodas4p
at rtol 1e-3) against ``python
postprocess/scipy_mol.py`` at rtol 1e-6 (best of 3 runs; 1 with
``--quick``); W at strains 0.1, 0.2, 0.5.

Goal 4 (linear cost): ``benchmark_scaling.py``, time per step against N up
to 12800 and output time per frame against the frame count.  Goal 5 (FiPy
within reach): ``benchmark_fipy.py``, each FiPy stepper's cost at 1 %
against native's.

The studies (``--studies``, run instead of the goals): every sweep of
``cases/sweeps/`` (:data:`STUDIES`; ``--sweeps NAME ...`` for some) as a
whole ``shearband sweep`` process with ``--workers 1`` and right after it
``--workers 2``: wall times, their ratio, the sum of the points' own wall
times (``sweep.csv``) and the load average before each run.  ``--quick``
shrinks each sweep by ``--set`` (a few points, a short strain) to under 3
minutes in all.  Writes ``DIR/benchmark_studies.json`` and the figure
``DIR/benchmark_studies.png``.  ``--studies --stop-when-steady``: the
steady-width sweep (``cases/sweeps/steady_band_rate.toml``, ``--workers 2``)
and the rate-step protocol with ``numerics.stop_when_steady`` on and off,
and the strain each run integrated (``--quick``: sand, tapping off, to
strain 5); writes ``DIR/benchmark_studies_steady.json``.

Prints every number and ratio, then one line per goal; writes
``DIR/benchmark_speed.json`` (all goals) and the figures
``DIR/benchmark_speed.png`` (goals 1, 2), ``DIR/benchmark_scaling.png``
and ``DIR/benchmark_fipy.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import benchmark_fipy
import benchmark_scaling
import numpy as np
from _common import (
    BENCHMARK_CASE,
    CONVERGED_W,
    ROOT,
    add_format_argument,
    at,
    run_native,
    scene_overrides,
    setup_matplotlib,
)
from scipy_mol import scipy_run

from shearband.solvers.registry import default_stepper


def timed(cmd: list[str], repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - start)
    return float(best)


def report(label: str, run: dict[str, object], ref: dict[str, object], strains: tuple[float, ...]) -> float:
    """Print W and its relative error at ``strains``; return the largest error."""
    if run.get("finished", True) is False:
        print(
            f"  {label:34s} > {run['wall_time']:7.1f} s  abandoned at its budget, at strain "
            f"{run['reached_strain']:.3f}",
            flush=True,
        )
        return float("nan")
    errs = [abs(at(run, e) / at(ref, e) - 1.0) for e in strains]
    ws = "  ".join(f"W({e:g}) = {at(run, e):8.4f} ({100 * x:.3f} %)" for e, x in zip(strains, errs))
    print(f"  {label:34s} {run['wall_time']:8.2f} s  {ws}", flush=True)
    if "band_width" in run and np.all(np.isfinite([at(run, e, "band_width") for e in strains])):
        hm = "  ".join(f"{at(run, e, 'band_width'):.4f} (ref {at(ref, e, 'band_width'):.4f})" for e in strains)
        print(f"  {'':34s} half-maximum band_width observable at the same strains: {hm}")
    return max(errs)


def goal1(cells: int, ref_rtol: float, budget_factor: float) -> dict[str, object]:
    strains = (0.5, 1.0)
    print(f"goal 1: N = {cells}, strain 1", flush=True)
    ref = run_native(cells, 1.0, {"stepper": "rodas4p", "rtol": ref_rtol, "atol": 1e-4 * ref_rtol})
    before = f" (measured before: {CONVERGED_W[cells]})" if cells in CONVERGED_W else ""
    print(
        f"  reference rodas4p rtol {ref_rtol:g}: {ref['wall_time']:.1f} s, W(0.5) = {at(ref, 0.5):.4f}, "
        f"W(1.0) = {at(ref, 1.0):.4f}" + before
    )
    runs = {
        f"default ({default_stepper('native')}, rtol 1e-4)": run_native(cells, 1.0),
        "bdf2 (the former default), rtol 1e-4": run_native(cells, 1.0, {"stepper": "bdf2"}),
    }
    budget = budget_factor * max(r["wall_time"] for r in runs.values())
    print(f"  scipy FD run: wall-clock budget {budget:.0f} s ({budget_factor:g} x the slower native run)", flush=True)
    runs["scipy solve_ivp BDF, FD Jacobian, rtol 1e-5"] = scipy_run(cells, 1.0, 1e-5, budget)
    out: dict[str, object] = {"cells": cells, "reference": ref, "runs": runs, "errors": {}}
    for label, run in runs.items():
        out["errors"][label] = report(label, run, ref, strains)
    sp = runs["scipy solve_ivp BDF, FD Jacobian, rtol 1e-5"]
    bound = "" if sp.get("finished", True) else ">= "
    for label in list(runs)[:2]:
        print(
            f"  speed-up of {label} over scipy FD: {bound}{sp['wall_time'] / runs[label]['wall_time']:.1f}x "
            f"(W within {100 * out['errors'][label]:.3f} %, target 0.3 %, 10x)"
        )
    return out


def goal2(out_dir: Path, repeats: int) -> dict[str, object]:
    cells, strain = 200, 2.0
    strains = (0.1, 0.2, 0.5)
    print(f"goal 2: N = {cells}, strain {strain}, whole processes", flush=True)
    ref = run_native(cells, strain, {"stepper": "rodas4p", "rtol": 1e-10, "atol": 1e-14})
    print(
        "  reference rodas4p rtol 1e-10: "
        + ", ".join(f"W({e:g}) = {at(ref, e):.4f}" for e in strains)
        + f" (measured before: {CONVERGED_W[cells]})"
    )
    variants = {
        f"shearband run, default ({default_stepper('native')})": None,
        "shearband run, bdf2 (the former default)": {"stepper": "bdf2"},
        "shearband run, rodas4p rtol 1e-3": {"stepper": "rodas4p", "rtol": 1e-3},
    }
    out: dict[str, object] = {"reference": ref, "runs": {}, "errors": {}}
    for k, (label, numerics) in enumerate(variants.items()):
        sets = [arg for s in scene_overrides(cells, strain, numerics) for arg in ("--set", s)]
        run = run_native(cells, strain, numerics)  # the same numbers the process writes
        run["process_time"] = timed(
            [
                sys.executable,
                "-m",
                "shearband",
                "run",
                str(BENCHMARK_CASE),
                *sets,
                "--out",
                str(out_dir / f"run_{k}"),
                "--force",
                "--quiet",
            ],
            repeats,
        )
        out["runs"][label] = run
    sp = scipy_run(cells, strain, 1e-6)
    sp["process_time"] = timed(
        [
            sys.executable,
            str(ROOT / "postprocess" / "scipy_mol.py"),
            "--cells",
            str(cells),
            "--strain",
            str(strain),
            "--rtol",
            "1e-6",
        ],
        repeats,
    )
    out["runs"]["scipy_mol.py (solve_ivp BDF, FD Jacobian, rtol 1e-6)"] = sp
    for label, run in out["runs"].items():
        out["errors"][label] = report(label, run, ref, strains)
        print(f"    whole process {run['process_time']:.2f} s (integration {run['wall_time']:.2f} s)")
    base = sp["process_time"]
    for label in variants:
        run = out["runs"][label]
        print(
            f"  whole-process speed-up of {label} over scipy_mol.py: {base / run['process_time']:.1f}x; "
            f"integration only: {sp['wall_time'] / run['wall_time']:.1f}x "
            f"(W within {100 * out['errors'][label]:.3f} %, target 1 %, 10x)"
        )
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import shearband.run.directory, shearband.solvers"], check=True)
    print(f"  (importing the package alone takes {time.perf_counter() - start:.2f} s)")
    return out


def plot(g1: dict, g2: dict, path: Path) -> None:
    plt = setup_matplotlib(style=False)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, data, key, title in (
        (axes[0], g1, "wall_time", f"goal 1: N = {g1['cells']}, strain 1 (integration)"),
        (axes[1], g2, "process_time", "goal 2: N = 200, strain 2 (whole process)"),
    ):
        labels = list(data["runs"])
        times = [data["runs"][k][key] for k in labels]
        bars = ax.barh(range(len(labels)), times, color=["C0", "C1", "C2", "C3"][: len(labels)])
        for b, k in zip(bars, labels):
            done = data["runs"][k].get("finished", True)
            text = (
                f" {b.get_width():.2f} s, W err {100 * data['errors'][k]:.3f} %"
                if done
                else f" > {b.get_width():.0f} s: abandoned at strain {data['runs'][k]['reached_strain']:.2f}"
            )
            ax.text(b.get_width(), b.get_y() + b.get_height() / 2, text, va="center", fontsize=8)
        ax.set_yticks(range(len(labels)), [k.replace(", ", ",\n", 1) for k in labels], fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("wall time [s]")
        ax.set_title(title, fontsize=9)
        ax.set_xlim(min(times) / 2, max(times) * 20)
    fig.tight_layout()
    fig.savefig(path, dpi=150)


def verdicts(g1: dict, g2: dict, g4: dict, g5: dict) -> list[str]:
    """One line per goal: the measured ratio beside its target."""
    label1 = next(iter(g1["runs"]))
    sp1 = g1["runs"]["scipy solve_ivp BDF, FD Jacobian, rtol 1e-5"]
    bound = "" if sp1.get("finished", True) else ">= "
    label2 = next(iter(g2["runs"]))
    sp2 = g2["runs"]["scipy_mol.py (solve_ivp BDF, FD Jacobian, rtol 1e-6)"]
    lines = [
        f"goal 1 (N = {g1['cells']}, strain 1): {bound}{sp1['wall_time'] / g1['runs'][label1]['wall_time']:.1f}x "
        f"scipy BDF, W within {100 * g1['errors'][label1]:.3f} % (target 10x, 0.3 %)",
        f"goal 2 (N = 200, strain 2, whole process): {sp2['process_time'] / g2['runs'][label2]['process_time']:.1f}x "
        f"scipy_mol.py ({sp2['wall_time'] / g2['runs'][label2]['wall_time']:.1f}x integration only), "
        f"W within {100 * g2['errors'][label2]:.3f} % (target 10x, 1 %)",
        f"goal 4: time per step ~ N^{g4['step']['slope']:.2f} up to N = {g4['step']['rows'][-1]['cells']}; "
        f"output per frame, last tenth / first tenth of {g4['frame']['frames']} frames: "
        f"{g4['frame']['ratio']:.2f} (target: slope <= 1, ratio ~ 1)",
    ]
    for label, ratio in g5["ratio_to_native"].items():
        lines.append(f"goal 5: {label} at 1 % costs {ratio:.1f}x native (target <= 30x)")
    return lines


STUDY_SWEEP = "cases/sweeps/steady_band_rate.toml"
STUDY_STEPS = "cases/sweeps/rate_steps.toml"
#: ``--quick``: the steady-width sweep on sand without tapping (18 points), to strain 5.
QUICK_SWEEP = ('sweep.material.preset=["sand"]', 'sweep.tapping.preset=["off"]', "loading.strain=5.0")
#: The study sweeps ``--studies`` times with 1 and 2 workers, and the ``--set`` texts that shrink
#: each for ``--quick`` (a few points, a short strain: the whole --quick run in under 3 minutes).
STUDIES: dict[str, tuple[str, tuple[str, ...]]] = {
    "band_life": ("cases/sweeps/band_life.toml", ("loading.strain=0.1",)),
    "band_rate_tapping": (
        "cases/sweeps/band_rate_tapping.toml",
        ("sweep.loading.q=[1e-3, 1e-1]", "loading.strain=0.1", "sweep.extract.strains=[0.01, 0.1]"),
    ),
    "deformation_map": (
        "cases/sweeps/deformation_map.toml",
        ("sweep.initial.chi=[0.1, 0.26]", "sweep.loading.q=[1e-3]", "loading.strain=0.2"),
    ),
    "sand_rate_sweep": ("cases/sweeps/sand_rate_sweep.toml", ("sweep.loading.q=[1e-3]", "loading.strain=0.05")),
    "steady_band_rate": (
        "cases/sweeps/steady_band_rate.toml",
        (
            'sweep.material.preset=["sand"]',
            'sweep.tapping.preset=["off"]',
            "sweep.layer.overburden=[0.0, 1.0]",
            "sweep.loading.q=[1e-4, 1e-2]",
            "loading.strain=3.0",
        ),
    ),
    "rheometer": (
        "cases/sweeps/rheometer.toml",
        (
            'sweep.material.preset=["sand"]',
            'sweep.tapping.preset=["off"]',
            "sweep.loading.omega=[1.0, 100.0]",
            "loading.strain=2.0",
        ),
    ),
    "rate_steps": (
        "cases/sweeps/rate_steps.toml",
        ("loading.strain=3.0", "loading.schedule=[{strain = 1.5, omega = 0.1}]", "tapping.schedule=[]"),
    ),
}


def _final_strains(directory: Path) -> list[float]:
    summaries = sorted(directory.glob("*/summary.json")) or [directory / "summary.json"]
    return [float(json.loads(p.read_text())["final"]["strain"]) for p in summaries]


def _sweep_rows(directory: Path) -> list[dict[str, str]]:
    import csv

    with open(directory / "sweep.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    return list({r["directory"]: r for r in rows}.values())  # one row per point


def workers_side_by_side(out_dir: Path, quick: bool, names: list[str]) -> dict[str, object]:
    """Each study sweep as a whole process with 1, then 2 workers, one right after the other."""
    results: dict[str, object] = {"quick": quick, "cores": len(os.sched_getaffinity(0)), "sweeps": {}}
    print(
        f"{'sweep':18s} {'points':>6s} {'1 worker':>9s} {'2 workers':>10s} {'1/2':>5s} "
        f"{'sum of points':>14s}  load (1-min) before each run",
        flush=True,
    )
    for name in names:
        path, shrink = STUDIES[name]
        sets = [arg for s in (shrink if quick else ()) for arg in ("--set", s)]
        runs: dict[str, dict[str, object]] = {}
        for workers in (1, 2):
            target = out_dir / "studies" / f"{name}_w{workers}"
            load = os.getloadavg()[0]
            seconds = timed(
                [
                    sys.executable,
                    "-m",
                    "shearband",
                    "sweep",
                    path,
                    "--out",
                    str(target),
                    "--force",
                    "--quiet",
                    "--workers",
                    str(workers),
                    *sets,
                ],
                1,
            )
            rows = _sweep_rows(target)
            point_s = [float(r["wall_time"]) for r in rows if r["wall_time"]]
            runs[str(workers)] = {
                "wall_s": seconds,
                "points": len(rows),
                "load_before": load,
                "sum_point_s": sum(point_s),
                "max_point_s": max(point_s, default=0.0),
                "statuses": sorted({r["status"] for r in rows}),
            }
        one, two = runs["1"], runs["2"]
        results["sweeps"][name] = {
            "sweep": path,
            "sets": list(shrink if quick else ()),
            "runs": runs,
            "ratio": one["wall_s"] / two["wall_s"],
        }
        print(
            f"{name:18s} {one['points']:6d} {one['wall_s']:8.1f}s {two['wall_s']:9.1f}s "
            f"{one['wall_s'] / two['wall_s']:5.2f} {one['sum_point_s']:7.1f}/{two['sum_point_s']:.1f}s  "
            f"{one['load_before']:.2f}, {two['load_before']:.2f}",
            flush=True,
        )
    total = {w: sum(v["runs"][w]["wall_s"] for v in results["sweeps"].values()) for w in ("1", "2")}
    results["total"] = total
    print(f"{'all':18s} {'':6s} {total['1']:8.1f}s {total['2']:9.1f}s {total['1'] / total['2']:5.2f}")
    return results


def plot_studies(result: dict[str, object], path: Path, fmt: str) -> None:
    """Wall time of each study sweep with 1 and 2 workers, side by side."""
    from _common import legend_outside, save_figure

    plt = setup_matplotlib()
    sweeps = result["sweeps"]
    names = list(sweeps)
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(names) + 1.2))
    y = np.arange(len(names))
    for k, workers in enumerate(("1", "2")):
        ax.barh(
            y + (0.2 if k else -0.2),
            [sweeps[n]["runs"][workers]["wall_s"] for n in names],
            0.4,
            label=f"{workers} worker{'s' if workers == '2' else ''}",
            color=f"C{k}",
        )
    for i, n in enumerate(names):
        ax.text(sweeps[n]["runs"]["1"]["wall_s"], i - 0.2, f" {sweeps[n]['ratio']:.2f}x", va="center", fontsize=7)
    ax.set_yticks(y, [f"{n} ({sweeps[n]['runs']['1']['points']})" for n in names])
    ax.invert_yaxis()
    ax.set_xlabel("sweep wall time [s]")
    quick = " (--quick)" if result["quick"] else ""
    ax.set_title(
        f"study sweeps{quick} (label: 1-worker / 2-worker time), {result['cores']} cores, load {result['load_before']}",
        fontsize=8,
    )
    legend_outside(ax)
    save_figure(fig, path, fmt)


def steady_switch(out_dir: Path, quick: bool, workers: int = 2) -> dict[str, object]:
    """Wall time of the steady-width sweep and the step protocol, stop_when_steady on and off."""
    sweep_sets = QUICK_SWEEP if quick else ()
    results: dict[str, object] = {"quick": quick, "workers": workers, "load_before": _load()}
    for label, steady in (("on", "true"), ("off", "false")):
        target = out_dir / f"studies_sweep_{label}"
        cmd = [
            sys.executable,
            "-m",
            "shearband",
            "sweep",
            STUDY_SWEEP,
            "--out",
            str(target),
            "--force",
            "--quiet",
            "--workers",
            str(workers),
            "--set",
            f"numerics.stop_when_steady={steady}",
        ]
        for s in sweep_sets:
            cmd += ["--set", s]
        seconds = timed(cmd, 1)
        strains = _final_strains(target)
        results[f"sweep_{label}"] = {"wall_s": seconds, "points": len(strains), "strain_total": sum(strains)}
        print(
            f"steady-width sweep, stop_when_steady {label}: {seconds:.1f} s, {len(strains)} points, "
            f"total strain {sum(strains):.1f}",
            flush=True,
        )
        target = out_dir / f"studies_steps_{label}"
        cmd = [
            sys.executable,
            "-m",
            "shearband",
            "sweep",
            STUDY_STEPS,
            "--out",
            str(target),
            "--force",
            "--quiet",
            "--workers",
            str(workers),
            "--set",
            f"numerics.stop_when_steady={steady}",
        ]
        seconds = timed(cmd, 1)
        strains = _final_strains(target)
        results[f"steps_{label}"] = {"wall_s": seconds, "points": len(strains), "strains": strains}
        print(
            f"step protocol ({len(strains)} points), stop_when_steady {label}: {seconds:.1f} s to strains "
            + ", ".join(f"{e:.2f}" for e in strains),
            flush=True,
        )
    results["load_after"] = _load()
    for key in ("sweep", "steps"):
        on, off = results[f"{key}_on"], results[f"{key}_off"]
        print(f"{key}: stop_when_steady saves {1 - on['wall_s'] / off['wall_s']:.0%} of the wall time")
    print(f"load average before {results['load_before']}, after {results['load_after']}")
    return results


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def studies_main(args: argparse.Namespace) -> None:
    """``--studies``: the study sweeps with 1 and 2 workers (or stop_when_steady on and off)."""
    start = time.perf_counter()
    if args.stop_when_steady:
        result = steady_switch(args.out, args.quick)
        (args.out / "benchmark_studies_steady.json").write_text(json.dumps(result, indent=1))
        print(f"took {time.perf_counter() - start:.0f} s; wrote {args.out}/benchmark_studies_steady.json")
        return
    names = args.sweeps or list(STUDIES)
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        raise SystemExit(f"benchmark_speed.py: --sweeps: unknown sweep {unknown[0]!r} (one of {', '.join(STUDIES)})")
    load_before = _load()
    result = workers_side_by_side(args.out, args.quick, names)
    result.update(
        load_before=load_before, load_after=_load(), seconds=time.perf_counter() - start, command=" ".join(sys.argv)
    )
    (args.out / "benchmark_studies.json").write_text(json.dumps(result, indent=1))
    plot_studies(result, args.out / "benchmark_studies", args.format)
    total = result["total"]
    print(
        f"studies: 2 workers take {total['2'] / total['1']:.2f} of 1 worker's wall time "
        f"({total['1'] / total['2']:.2f}x) on {result['cores']} cores, load average {load_before} before, "
        f"{result['load_after']} after; took {result['seconds']:.0f} s; wrote {args.out}/benchmark_studies.json"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="goal 1 at N = 800, one repeat, goal 4 to N = 3200, goal 5 one run per rtol",
    )
    parser.add_argument(
        "--budget",
        type=float,
        default=15.0,
        help="goal 1: abandon the scipy FD run after this many times the slower native "
        "run (the speed-up is then reported as a lower bound)",
    )
    parser.add_argument(
        "--studies",
        action="store_true",
        help="only time the study sweeps, each with 1 then 2 workers (with --quick: each "
        "shrunk to a few points and a short strain, under 3 minutes in all)",
    )
    parser.add_argument(
        "--sweeps", nargs="+", metavar="NAME", help=f"with --studies: these sweeps only ({', '.join(STUDIES)})"
    )
    parser.add_argument(
        "--stop-when-steady",
        action="store_true",
        help="with --studies: time the steady-width sweep and the step protocol with "
        "numerics.stop_when_steady on and off instead (--quick: the sweep on sand "
        "without tapping, to strain 5)",
    )
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    if args.studies:
        studies_main(args)
        return
    g1 = goal1(800 if args.quick else 3200, 1e-7, args.budget)
    g2 = goal2(args.out, 1 if args.quick else 3)
    print("goal 4: linear cost", flush=True)
    g4 = benchmark_scaling.measure(args.out, args.quick)
    print("goal 5: FiPy within reach", flush=True)
    g5 = benchmark_fipy.measure(args.quick)
    (args.out / "benchmark_speed.json").write_text(
        json.dumps({"goal1": g1, "goal2": g2, "goal4": g4, "goal5": g5}, indent=1, default=str)
    )
    plot(g1, g2, args.out / "benchmark_speed.png")
    benchmark_scaling.plot(g4, args.out / "benchmark_scaling.png")
    benchmark_fipy.plot(g5, args.out / "benchmark_fipy.png")
    print()
    for line in verdicts(g1, g2, g4, g5):
        print(line)
    print(
        f"benchmark took {time.perf_counter() - start:.0f} s; wrote {args.out}/benchmark_speed.png, "
        "benchmark_scaling.png, benchmark_fipy.png"
    )


if __name__ == "__main__":
    main()
