"""Against the best peer: the default numerics beside SUNDIALS CVODE at equal accuracy, the whole run beside scipy.

    python postprocess/benchmark_peers.py --out DIR [--quick] [--format png|pdf|svg]

The localizing benchmark scene, ``cases/benchmark_scene.toml`` (sand, no
tapping, L = 50, elastic loading mu = 100, s(0) = 0, q_b = 1e-3, chi = 0.08
plus a Gaussian seed 0.02 at y = 25 of width 2, c0 = ell = 1, a frame every
strain 0.1).  Accuracy is the largest relative error of the participation
width ``W = (sum |q| dy)^2 / sum q^2 dy`` over the compared frames, against
a time-converged run on the same grid: on N = 200 a rodas4p run at rtol
1e-8 made here (every frame from strain 0.1 on), on N = 3200 the converged
W of ``_common.CONVERGED_W`` at strains 0.5 and 1 (``--quick``: rodas4p at
rtol 1e-7 on both scenes).

**CVODE at equal accuracy** (N = 200 to strain 2 and N = 3200 to strain 1;
``--quick``: N = 200 to 1 and N = 800 to 0.5), integration only, in this
process, one rtol ladder per method walked from loose to tight and stopped
at the first run within 0.3 % (tighter runs cost more):

* ``default``: the default numerics (``shearband run`` with no
  ``[numerics]``: stepper, kernel, controller), the ladder, then at its
  own rtol;
* ``cvode numpy``: CVODE on the numpy rate and its exact sparse Jacobian
  factored by SuperLU_MT (``numerics.kernel = "numpy"``, ``cvode.LINEAR =
  "sparse"``: what a user of CVODE would write);
* ``cvode kernel``: stepper ``cvode`` as shipped (GMRES preconditioned by
  the bordered LU) on the compiled kernel, the limit;
* ``cvode numpy bordered``: the shipped stepper on the numpy rate, the peer
  above :data:`SPARSE_MAX_CELLS` cells, where SuperLU_MT is not run (it
  aborted the whole process at N = 3200).

A rung whose run takes under 2 s is run three times and the fastest kept
(at N = 200 a run lasts some tenths of a second, and one run is noise).
For each method the cheapest run with W within 1 % and within 0.3 %; the
goal: the default numerics take at most half of ``cvode numpy``'s time at
both accuracies on both scenes.

**Whole process** (N = 200 to strain 2; ``--quick``: to 0.5): ``python -m
shearband run`` of the scene (default numerics; one run first to fill the
compiled kernel's cache, then the best of ``--repeats``) against ``python
postprocess/scipy_mol.py`` (scipy's BDF with its own physics and a
finite-difference Jacobian), the cheapest rung of its rtol ladder with W
within 0.3 % (the shearband run is more accurate than that: the ratio
favours scipy).  The import share is a process that only imports what
``run`` imports; the set-up and output share is what is left after the
imports and the same run in memory (stepping and frames, no files).  The
goal: at least 10x faster.

CVODE's sparse solver, SuperLU_MT, may abort the whole process at N = 3200
("Storage for U columns exceeded", seen at rtol 1e-2 and 1e-5): its
workspace estimate is exceeded when pivoting brings the dense stress row
up.  Then rerun the remaining rungs with ``--scene``, ``--method`` and
``--rtols``.

Times are wall times and CPU times (the process's, or the child's); the
ratios are side by side in one run, on CPU time when the machine is
loaded past its cores (printed), else on wall time.  Prints every run,
one verdict line per goal; writes ``DIR/benchmark_peers.json`` and the
figure ``DIR/benchmark_peers.FORMAT`` (time against W error per method).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: the W accuracies at which the methods are compared
TARGETS = (1e-2, 3e-3)
#: (label, numerics overrides, rtol ladder from loose to tight); None: the method's default rtol
LADDER_DEFAULT = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 1e-5, None)
LADDER_CVODE = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5)
METHODS: dict[str, tuple[dict[str, object], tuple[float | None, ...]]] = {
    "default": ({}, LADDER_DEFAULT),
    "cvode numpy": ({"stepper": "cvode", "kernel": "numpy", "linear": "sparse"}, LADDER_CVODE),
    "cvode kernel": ({"stepper": "cvode", "kernel": "compiled", "linear": "bordered"}, LADDER_CVODE),
    # CVODE on the numpy rate with the stepper's own linear solver: where SuperLU_MT aborts (N = 3200)
    "cvode numpy bordered": ({"stepper": "cvode", "kernel": "numpy", "linear": "bordered"}, LADDER_CVODE),
}
SCIPY_LADDER = (3e-3, 1e-3, 3e-4, 1e-4, 1e-5)
#: Above this many cells the SuperLU_MT peer is not run: it aborted the whole process at N = 3200
#: ("Storage for U columns exceeded"), which no caller can catch; the GMRES peer stands in.
SPARSE_MAX_CELLS = 1600


def loaded() -> bool:
    """The machine is loaded past its cores: CPU time is the fairer clock."""
    return os.getloadavg()[0] > (os.cpu_count() or 1)


def load_line() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def integrate(cells: int, strain: float, numerics: dict[str, object]) -> dict[str, Any]:
    """One in-process run: wall and CPU time of the integration, counters, W per frame."""
    from _common import benchmark_case, participation_width, timed_run

    from shearband.run.simulation import Simulation

    numerics = dict(numerics)
    linear = numerics.pop("linear", None)  # CVODE's linear solver (not a case key)
    if linear is not None:
        import shearband.solvers.cvode as cvode

        cvode.LINEAR = str(linear)
    sim = Simulation(benchmark_case(cells, strain, numerics or None))
    cpu = time.process_time()
    frames, state, wall = timed_run(sim)
    cpu = time.process_time() - cpu
    dy = sim.case.layer.width / cells
    return {
        "numerics": numerics,
        "wall": wall,
        "cpu": cpu,
        **state.stats(),
        "strain": [round(f.strain, 6) for f in frames],
        "W": [participation_width(f.fields["q"], dy) for f in frames],
    }


#: Runs of a rung shorter than this (s) are repeated, and the fastest kept (one short run is noise).
SHORT_RUN_S = 2.0
#: How many runs of a short rung.
SHORT_REPEATS = 3


def best_integration(cells: int, strain: float, numerics: dict[str, object]) -> dict[str, Any]:
    """:func:`integrate`; a run under :data:`SHORT_RUN_S` is repeated and the fastest (wall) kept."""
    run = integrate(cells, strain, numerics)
    if run["wall"] < SHORT_RUN_S:
        for _ in range(SHORT_REPEATS - 1):
            again = integrate(cells, strain, numerics)
            run = again if again["wall"] < run["wall"] else run
    return run


def reference(cells: int, strain: float, quick: bool, out: Path) -> dict[float, float]:
    """Converged W by strain (cached in ``out``)."""
    from _common import CONVERGED_W

    if not quick and cells in CONVERGED_W and strain <= max(CONVERGED_W[cells]) + 1e-9:
        return dict(CONVERGED_W[cells])
    rtol = 1e-7 if quick else 1e-8
    cache = out / f"peers_reference_N{cells}_strain{strain:g}_rtol{rtol:g}.json"
    if cache.exists():
        return {float(k): v for k, v in json.loads(cache.read_text()).items()}
    print(f"  reference: rodas4p rtol {rtol:g} on N = {cells} to strain {strain:g} ...", flush=True)
    run = integrate(cells, strain, {"stepper": "rodas4p", "rtol": rtol, "atol": 1e-4 * rtol})
    ref = {e: w for e, w in zip(run["strain"], run["W"]) if e >= 0.1 - 1e-9}
    cache.write_text(json.dumps(ref))
    return ref


def w_error(strains: list[float], widths: list[float], ref: dict[float, float]) -> float:
    """Largest relative error of W at the reference's strains."""
    got = {round(e, 4): w for e, w in zip(strains, widths)}
    errors = [abs(got[round(e, 4)] / w - 1.0) for e, w in ref.items() if round(e, 4) in got]
    return max(errors) if errors else float("nan")


def clock(run: dict[str, Any]) -> float:
    return float(run["cpu"] if loaded() else run["wall"])


def ladder(cells: int, strain: float, ref: dict[float, float], quick: bool) -> dict[str, list[dict[str, Any]]]:
    """Every method's runs, loose to tight, each with its W error; stopped at the first within 0.3 %."""
    runs: dict[str, list[dict[str, Any]]] = {}
    for method, (numerics, rtols) in METHODS.items():
        if numerics.get("linear") == "sparse" and cells > SPARSE_MAX_CELLS:
            print(f"  {method}: not run at N = {cells} (SuperLU_MT aborted the process at N = 3200)", flush=True)
            continue
        runs[method] = []
        rungs = [r for r in (rtols[::2] if quick else rtols) if r is not None]
        stop = False
        for rtol in rungs + ([None] if None in rtols else []):
            if stop and rtol is not None:
                continue
            setting = dict(numerics) if rtol is None else {**numerics, "rtol": rtol}
            run = best_integration(cells, strain, setting)
            run["rtol"] = rtol
            run["error"] = w_error(run["strain"], run["W"], ref)
            runs[method].append(run)
            print(
                f"  {method:13s} rtol {'default' if rtol is None else f'{rtol:g}':>7s}: {run['wall']:7.2f} s "
                f"wall {run['cpu']:7.2f} s CPU  {run['steps']:5d} steps  W error {100 * run['error']:7.3f} %",
                flush=True,
            )
            stop = stop or run["error"] <= min(TARGETS)
            if stop and None not in rtols:
                break
    return runs


def cheapest(runs: list[dict[str, Any]], target: float) -> dict[str, Any] | None:
    within = [r for r in runs if r["error"] <= target]
    return min(within, key=clock) if within else None


def goal_cvode(scenes: list[tuple[int, float]], quick: bool, out: Path) -> dict[str, Any]:
    results: dict[str, Any] = {}
    ratios = []
    for numerics, _ in METHODS.values():  # the compiled kernel's first call (compiling, or its cache) is not timed
        integrate(20, 0.1, numerics)
    for cells, strain in scenes:
        print(f"N = {cells}, to strain {strain:g} ({load_line()}):", flush=True)
        ref = reference(cells, strain, quick, out)
        runs = ladder(cells, strain, ref, quick)
        table = {}
        for target in TARGETS:
            best = {m: cheapest(r, target) for m, r in runs.items()}
            table[target] = best
            line = ", ".join(
                f"{m} {clock(b):.2f} s (rtol {b['rtol'] or 'default'}, {100 * b['error']:.2f} %)" if b else f"{m} none"
                for m, b in best.items()
            )
            print(f"  cheapest within {100 * target:g} %: {line}")
            ours, limit = best.get("default"), best.get("cvode kernel")
            peer = best.get("cvode numpy") if "cvode numpy" in runs else best.get("cvode numpy bordered")
            if ours is not None and peer is not None:
                ratios.append(clock(ours) / clock(peer))
                print(
                    f"    default / cvode numpy = {ratios[-1]:.2f}"
                    + (f", default / cvode kernel = {clock(ours) / clock(limit):.2f}" if limit is not None else "")
                )
            else:
                ratios.append(float("inf"))
        results[f"{cells},{strain:g}"] = {
            "reference": ref,
            "runs": runs,
            "cheapest": {
                str(t): {
                    m: b and {"rtol": b["rtol"], "wall": b["wall"], "cpu": b["cpu"], "error": b["error"]}
                    for m, b in best.items()
                }
                for t, best in table.items()
            },
        }
    results["ratios"] = ratios
    worst = max(ratios)
    print(
        f"GOAL 2 (default at most half of CVODE's time at 1 % and 0.3 %): {'MET' if worst <= 0.5 else 'NOT MET'}"
        f" - default / cvode numpy {', '.join(f'{r:.2f}' for r in ratios)} (worst {worst:.2f}; "
        f"{'CPU' if loaded() else 'wall'} time, {load_line()})"
    )
    return results


def child(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU time of one subprocess."""
    from _common import ROOT

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def best_of(cmd: list[str], repeats: int) -> tuple[float, float]:
    times = [child(cmd) for _ in range(repeats)]
    return min(t[0] for t in times), min(t[1] for t in times)


#: what ``shearband run`` imports before its first step
RUN_IMPORTS = (
    "import shearband.cli, shearband.run.directory, shearband.run.simulation, shearband.solvers, "
    "shearband.model.layer, shearband.io.netcdf; shearband.model.layer.compiled_kernel()"
)


def goal_whole(cells: int, strain: float, quick: bool, repeats: int, out: Path) -> dict[str, Any]:
    from _common import BENCHMARK_CASE, ROOT

    print(f"Whole process, N = {cells} to strain {strain:g} ({load_line()}):", flush=True)
    ref = reference(cells, strain, quick, out)
    py = sys.executable
    use_cpu = loaded()
    pick = 1 if use_cpu else 0
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        cmd = [
            py,
            "-m",
            "shearband",
            "run",
            str(BENCHMARK_CASE),
            "--out",
            str(run_dir),
            "--force",
            "--quiet",
            "--set",
            f"layer.cells={cells}",
            "--set",
            f"loading.strain={strain!r}",
        ]
        child(cmd)  # fills the compiled kernel's cache
        whole = best_of(cmd, repeats)
        inside = float(json.loads((run_dir / "summary.json").read_text())["run"]["wall_time_s"])
        from shearband.io.history import read_history

        history = read_history(run_dir / "history.csv")
        ours_error = w_error(
            [round(float(e), 6) for e in history["strain"]], [float(w) for w in history["participation_width"]], ref
        )
        imports = best_of([py, "-c", RUN_IMPORTS], repeats)
        memory = integrate(cells, strain, {})  # the same run in memory: stepping and frames, no files
        integration = (memory["wall"], memory["cpu"])[pick]
        rest = whole[pick] - imports[pick] - integration
        print(
            f"  shearband run: {whole[0]:.2f} s wall, {whole[1]:.2f} s CPU (its run.wall_time_s {inside:.2f} s); "
            f"imports {imports[0]:.2f} s wall {imports[1]:.2f} s CPU; in memory {memory['wall']:.2f} s wall "
            f"{memory['cpu']:.2f} s CPU; W error {100 * ours_error:.3f} %",
            flush=True,
        )
        scipy_runs = []
        for rtol in SCIPY_LADDER:
            csv = Path(tmp) / f"scipy_{rtol:g}.csv"
            s_cmd = [
                py,
                str(ROOT / "postprocess" / "scipy_mol.py"),
                "--cells",
                str(cells),
                "--strain",
                repr(strain),
                "--rtol",
                repr(rtol),
                "--out",
                str(csv),
            ]
            s_wall, s_cpu = child(s_cmd)
            rows = [line.split(",") for line in csv.read_text().splitlines()[1:]]
            error = w_error([round(float(r[0]), 6) for r in rows], [float(r[1]) for r in rows], ref)
            scipy_runs.append({"rtol": rtol, "wall": s_wall, "cpu": s_cpu, "error": error})
            print(
                f"  scipy_mol rtol {rtol:g}: {s_wall:.2f} s wall, {s_cpu:.2f} s CPU, W error {100 * error:.3f} %",
                flush=True,
            )
            if error <= min(TARGETS):
                break
    match = next((r for r in scipy_runs if r["error"] <= min(TARGETS)), scipy_runs[-1])
    ratio = (match["cpu"], match["wall"])[1 - pick] / whole[pick]
    bound = "" if match["error"] <= min(TARGETS) else " (a lower bound: no scipy rung within 0.3 %)"
    share = f"imports {100 * imports[pick] / whole[pick]:.0f} %, set-up and output {100 * rest / whole[pick]:.0f} %"
    print(
        f"GOAL 5 (whole run at least 10x faster than scipy_mol): {'MET' if ratio >= 10 else 'NOT MET'} - "
        f"{ratio:.1f}x{bound} against scipy_mol rtol {match['rtol']:g} ({100 * match['error']:.2f} %; the run "
        f"{100 * ours_error:.3f} %); {share} of the run ({'CPU' if use_cpu else 'wall'} time, {load_line()})"
    )
    return {
        "shearband": {
            "wall": whole[0],
            "cpu": whole[1],
            "run_wall_time_s": inside,
            "imports_wall": imports[0],
            "imports_cpu": imports[1],
            "in_memory_wall": memory["wall"],
            "in_memory_cpu": memory["cpu"],
            "error": ours_error,
        },
        "scipy_mol": scipy_runs,
        "ratio": ratio,
        "clock": "cpu" if use_cpu else "wall",
    }


def figure(results: dict[str, Any], out: Path, fmt: str) -> None:
    from _common import save_figure, setup_matplotlib

    plt = setup_matplotlib()
    scenes = [k for k in results if k != "ratios"]
    fig, axes = plt.subplots(1, len(scenes), figsize=(7.0, 2.8), squeeze=False)
    styles = {
        "default": ("C0", "o"),
        "cvode numpy": ("C1", "s"),
        "cvode kernel": ("C2", "^"),
        "cvode numpy bordered": ("C3", "v"),
    }
    for ax, key in zip(axes[0], scenes):
        for method, runs in results[key]["runs"].items():
            color, marker = styles[method]
            ax.loglog(
                [100 * r["error"] for r in runs], [clock(r) for r in runs], marker=marker, color=color, label=method
            )
        for target in TARGETS:
            ax.axvline(100 * target, color="0.5", lw=0.8, ls=":")
        cells, strain = key.split(",")
        ax.set_title(f"N = {cells}, to strain {strain}")
        ax.set_xlabel("W error (%)")
    axes[0][0].set_ylabel(f"integration {'CPU' if loaded() else 'wall'} time (s)")
    axes[0][-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    save_figure(fig, out / "benchmark_peers", fmt)


def add_format_argument(parser: argparse.ArgumentParser) -> None:
    """``_common.add_format_argument``'s ``--format`` without importing the package, so that ``--help`` is instant."""
    parser.add_argument(
        "--format",
        choices=("png", "pdf", "svg"),
        default="png",
        help="figure file format (default png at 150 dpi; pdf and svg vector)",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--quick", action="store_true", help="smaller scenes, every other rung of the ladders")
    parser.add_argument("--repeats", type=int, default=None, help="whole-process repeats (default 3, quick 1)")
    parser.add_argument("--skip-cvode", action="store_true", help="only the whole-process goal")
    parser.add_argument("--skip-whole", action="store_true", help="only the CVODE goal")
    parser.add_argument(
        "--scene",
        action="append",
        default=None,
        metavar="N,STRAIN",
        help="compare on this scene only (repeatable), e.g. 3200,1",
    )
    parser.add_argument(
        "--method", action="append", default=None, choices=list(METHODS), help="only this method (repeatable)"
    )
    parser.add_argument(
        "--rtols",
        default=None,
        metavar="R,R,...",
        help="the ladder's rungs instead of each method's own (default: the method's rtol)",
    )
    add_format_argument(parser)
    args = parser.parse_args()
    from _common import FORMATS

    assert args.format in FORMATS
    import importlib.util

    if importlib.util.find_spec("sksundae") is None:
        raise SystemExit("benchmark_peers: needs scikit-sundae (pip install 'shearband[cvode]')")
    args.out.mkdir(parents=True, exist_ok=True)
    scenes = [(200, 1.0), (800, 0.5)] if args.quick else [(200, 2.0), (3200, 1.0)]
    if args.scene:
        scenes = [(int(n), float(e)) for n, e in (text.split(",") for text in args.scene)]
    for name in list(METHODS):
        numerics, rtols = METHODS[name]
        if args.method and name not in args.method:
            del METHODS[name]
        elif args.rtols:
            own = (None,) if None in rtols else ()
            METHODS[name] = (numerics, tuple(float(r) for r in args.rtols.split(",")) + own)
    repeats = args.repeats or (1 if args.quick else 3)
    print(load_line(), flush=True)
    results: dict[str, Any] = {"load_start": os.getloadavg()}
    if not args.skip_cvode:
        results["cvode"] = goal_cvode(scenes, args.quick, args.out)
        figure(results["cvode"], args.out, args.format)
    if not args.skip_whole:
        results["whole"] = goal_whole(200, 0.5 if args.quick else 2.0, args.quick, repeats, args.out)
    results["load_end"] = os.getloadavg()
    (args.out / "benchmark_peers.json").write_text(json.dumps(results, indent=1, default=str))
    print(f"wrote {args.out / 'benchmark_peers.json'}")


if __name__ == "__main__":
    main()
