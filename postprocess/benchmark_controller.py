"""The step controller's rejections and cost, with and without the regrowth cap, per Rosenbrock stepper.

    python postprocess/benchmark_controller.py [--quick] [--cells 200 3200] [--rtols 1e-1 1e-2 3e-3 1e-3]
                                               [--steppers rodas4p ros34pw2] [--variants "no cap" cap]

The benchmark scene (``cases/benchmark_scene.toml``) at N = 200 to strain 2
and N = 3200 to strain 1, run in this process side by side for each rtol
(atol = 1e-4 rtol) and stepper with three variants of the adaptive loop:
``no cap`` (a failed attempt is retried at dt/4 and the step may grow x4
straight back), ``cap after failures`` (the regrowth cap of
:class:`~shearband.solvers.settings.StepControl` set by failed attempts
only: chi <= 0, non-finite values) and ``cap`` (the default: set by every
rejection).  Prints wall time, accepted steps, rejected attempts split into
failures and error-test rejections, the rejected share, the rate
evaluations (a Jacobian counted as one), and the largest relative error of
the participation width W against a time-converged run on the same grid,
over every frame and over the frames to strain 0.5 (the band before the
outer layer runs away, past strain 0.8, where W moves fast and its error
with it): for N = 200 a rodas4p run at rtol 1e-8 (``--quick``: 1e-7) made
here first, for N = 3200 ``CONVERGED_W`` of ``_common.py`` (strains 0.5 and
1).  Last, one verdict line per stepper for the cap (rejected share and
time, summed over the runs) and one for the steppers at equal accuracy (the
cheapest capped run within 1 % and within 0.3 % in W over every frame).
``--quick``: N = 200 only, rtol 1e-2, 3e-3, 1e-3.  Writes no files.
"""

from __future__ import annotations

import argparse
from typing import Any

VARIANTS: dict[str, dict[str, object]] = {
    "no cap": {"regrowth_cap": None},
    "cap after failures": {"cap_after_error": False},
    "cap": {},
}
STRAINS = {200: 2.0, 3200: 1.0}
#: rtol of the time-converged reference made in this process (N = 200), full and --quick
REFERENCE_RTOL = {False: 1e-8, True: 1e-7}
#: the frames of the band before the runaway of the outer layer
BAND_STRAIN = 0.5


def counted_calls(obj: Any, name: str, counter: dict[str, int]) -> None:
    """Count the calls of ``obj.name`` in ``counter[name]`` (an instance attribute over the method)."""
    method = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        counter[name] += 1
        return method(*args, **kwargs)

    setattr(obj, name, wrapper)


def run_variant(cells: int, stepper: str, rtol: float, change: dict[str, object]) -> dict[str, Any]:
    """The benchmark run with ``change`` applied to its step control; rejections and evaluations counted."""
    from dataclasses import replace

    from _common import run_native

    from shearband.run.simulation import Simulation

    kinds = {"failed": 0, "by_error": 0, "rate": 0, "rate_and_jacobian": 0}

    def adjust(sim: Simulation) -> None:
        controller = sim.integrator
        controller.control = replace(controller.control, **change)
        retry = controller._retry

        def counted(state: Any, dt: float, retries: int, reason: str) -> None:
            kinds["by_error" if reason.startswith("local error") else "failed"] += 1
            retry(state, dt, retries, reason)

        controller._retry = counted
        for name in ("rate", "rate_and_jacobian"):
            counted_calls(controller.stepper.model, name, kinds)

    run = run_native(cells, STRAINS[cells], {"stepper": stepper, "rtol": rtol, "atol": 1e-4 * rtol}, adjust=adjust)
    run.update(kinds)
    run["evaluations"] = kinds["rate"] + kinds["rate_and_jacobian"]
    return run


def references(cells_list: list[int], quick: bool) -> dict[int, dict[float, float]]:
    """W at the frames of the time-converged run per grid: made here for N = 200, ``CONVERGED_W`` above."""
    from _common import CONVERGED_W, run_native

    out: dict[int, dict[float, float]] = {}
    for cells in cells_list:
        if cells in CONVERGED_W and cells > 200:
            out[cells] = CONVERGED_W[cells]
            continue
        rtol = REFERENCE_RTOL[quick]
        ref = run_native(cells, STRAINS[cells], {"stepper": "rodas4p", "rtol": rtol, "atol": 1e-4 * rtol})
        out[cells] = {s: w for s, w in zip(ref["strain"][1:], ref["W"][1:])}
        print(
            f"N = {cells}: reference rodas4p rtol {rtol:g}, {ref['wall_time']:.1f} s, {ref['steps']} steps", flush=True
        )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 200 only")
    parser.add_argument("--cells", type=int, nargs="+", default=None, choices=sorted(STRAINS))
    parser.add_argument(
        "--rtols", type=float, nargs="+", default=None, help="default 1e-1 1e-2 3e-3 1e-3 (--quick: 1e-2 3e-3 1e-3)"
    )
    parser.add_argument("--steppers", nargs="+", default=["rodas4p", "ros34pw2"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = parser.parse_args(argv)
    import os

    from _common import at

    cells_list = args.cells or ([200] if args.quick else [200, 3200])
    rtols = args.rtols or ([1e-2, 3e-3, 1e-3] if args.quick else [1e-1, 1e-2, 3e-3, 1e-3])
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}", flush=True)
    refs = references(cells_list, args.quick)
    rows: list[dict[str, Any]] = []
    for cells in cells_list:
        for rtol in rtols:
            for stepper in args.steppers:
                for label in args.variants:
                    run = run_variant(cells, stepper, rtol, VARIANTS[label])
                    errors = {s: abs(at(run, s) / w - 1.0) for s, w in refs[cells].items()}
                    run["error"] = max(errors.values())
                    run["error_band"] = max(e for s, e in errors.items() if s <= BAND_STRAIN + 1e-9)
                    attempts = run["steps"] + run["rejected_steps"]
                    share = run["rejected_steps"] / attempts
                    rows.append(
                        {"cells": cells, "rtol": rtol, "stepper": stepper, "variant": label, "share": share, **run}
                    )
                    print(
                        f"N = {cells:4d}, rtol {rtol:.0e}, {stepper:8s}, {label:18s}: "
                        f"{run['wall_time']:6.2f} s, {run['steps']:4d} steps, {run['rejected_steps']:4d} "
                        f"rejected ({run['failed']:4d} failed, {run['by_error']:4d} by the error test; "
                        f"{100 * share:4.1f} %), {run['evaluations']:5d} evaluations, "
                        f"W within {100 * run['error']:.3f} % (to strain {BAND_STRAIN:g}: "
                        f"{100 * run['error_band']:.3f} %)",
                        flush=True,
                    )
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}", flush=True)
    verdicts(rows, args.steppers, args.variants)


def verdicts(rows: list[dict[str, Any]], steppers: list[str], variants: list[str]) -> None:
    """The cap's verdict line per stepper and the steppers' at equal accuracy, from the rows of :func:`main`."""

    def total(stepper: str, variant: str, key: str) -> float:
        return sum(float(r[key]) for r in rows if r["stepper"] == stepper and r["variant"] == variant)

    for stepper in steppers:
        if not {"no cap", "cap"} <= set(variants):
            break
        attempts = {v: total(stepper, v, "steps") + total(stepper, v, "rejected_steps") for v in variants}
        share = {v: total(stepper, v, "rejected_steps") / attempts[v] for v in variants}
        time = {v: total(stepper, v, "wall_time") for v in variants}
        print(
            f"verdict (cap, {stepper}): rejected share {100 * share['no cap']:.1f} % -> "
            f"{100 * share['cap']:.1f} %"
            + (f" (after failures only: {100 * share['cap after failures']:.1f} %)" if len(share) > 2 else "")
            + f", total time {time['cap'] / time['no cap']:.2f}x of the uncapped loop"
        )
    if "rodas4p" not in steppers or "cap" not in variants:
        return
    for other in (s for s in steppers if s != "rodas4p"):
        lines = []
        for target in (0.01, 0.003):
            best: dict[str, dict[int, dict[str, Any]]] = {}
            for s in ("rodas4p", other):
                good = [r for r in rows if r["stepper"] == s and r["variant"] == "cap" and r["error"] <= target]
                best[s] = {
                    n: min((r for r in good if r["cells"] == n), key=lambda r: r["wall_time"])
                    for n in sorted({r["cells"] for r in good})
                }
            for n in sorted(set(best["rodas4p"]) & set(best[other])):
                a, b = best[other][n], best["rodas4p"][n]
                lines.append(
                    f"N = {n} within {100 * target:g} %: {a['wall_time'] / b['wall_time']:.2f}x the time, "
                    f"{a['evaluations'] / b['evaluations']:.2f}x the evaluations "
                    f"(rtol {a['rtol']:.0e} against {b['rtol']:.0e})"
                )
        print(
            f"verdict (steppers, {other} against rodas4p, cheapest capped run within the target): "
            + ("; ".join(lines) if lines else "no common point within the targets")
        )


if __name__ == "__main__":
    main()
