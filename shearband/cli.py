"""The ``shearband`` command line.

::

    shearband homogeneous --material {sand,glass} --tapping {on,off}
                          [--q Q [Q ...] | --q-range QMIN QMAX N]
                          [--set NAME=VALUE ...] [--out FILE.csv]
    shearband run CASE.toml --out DIR [--set section.key=VALUE ...] [--force | --resume]
    shearband check CASE.toml [--set section.key=VALUE ...]
    shearband sweep SWEEP.toml --out DIR [--set ...] [--workers N] [--force | --resume]
                    [--scheduler ADDRESS|local]

Errors in the input are one line on stderr and exit code 2; a run that stops
early exits with code 3 (see :mod:`shearband.errors`).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from . import __version__
from .errors import InputError, ShearbandError


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(message, source=self.prog)


def _parse_parameter(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise InputError(f"expected NAME=VALUE, got {text!r}", source="--set")
    try:
        return name, float(value)
    except ValueError:
        raise InputError(f"value {value!r} is not a number", key=name, source="--set") from None


def _rates(args: argparse.Namespace) -> list[float]:
    import numpy as np

    if args.q_range is not None:
        qmin, qmax, n = args.q_range
        try:
            qmin, qmax, count = float(qmin), float(qmax), int(n)
        except ValueError:
            raise InputError("expects QMIN QMAX N (two numbers and an integer)", key="--q-range") from None
        if count < 1 or not 0.0 < qmin <= qmax:
            raise InputError("needs 0 < QMIN <= QMAX and N >= 1", key="--q-range")
        return [float(v) for v in np.geomspace(qmin, qmax, count)]
    return [float(v) for v in (args.q if args.q else np.geomspace(1e-7, 0.5, 61))]


def homogeneous(args: argparse.Namespace) -> int:
    """``shearband homogeneous``: the paper's steady state, one CSV row per q."""
    from .physics.homogeneous import steady_states
    from .physics.params import make_parameters

    overrides = dict(_parse_parameter(item) for item in args.set)
    try:
        p = make_parameters(args.material, args.tapping, overrides)
    except InputError as err:
        raise err.located("--set") from None
    q = _rates(args)
    for value in q:
        if not 0.0 < value < p.q0:
            raise InputError(f"q = {value!r} is outside (0, q0 = {p.q0})", key="--q")
    lines = ["q,chi_ss,s_over_p,gamma,v_over_v0"]
    for states in steady_states(q, p):
        stable = [st for st in states if st.stable]
        if not stable:
            raise InputError(f"no homogeneous steady state carries q = {q[len(lines) - 1]!r} "
                             f"with these parameters", key="--q")
        chosen = stable[-1]
        if len(states) > 1:
            listed = ", ".join(f"{st.chi_ss:.6g}{'' if st.stable else ' (unstable)'}" for st in states)
            print(
                f"shearband: q = {chosen.q:.6g} has {len(states)} steady states, chi_ss = {listed}; "
                f"reporting the most dilated stable one",
                file=sys.stderr,
            )
        lines.append(
            ",".join(repr(v) for v in (chosen.q, chosen.chi_ss, chosen.s_over_p, chosen.gamma, chosen.v_over_v0))
        )
    text = "\n".join(lines) + "\n"
    if args.out:
        from .io.atomic import atomic_write_text

        atomic_write_text(Path(args.out), text)
    else:
        sys.stdout.write(text)
    return 0


def _add_case_options(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("case", help="case file (TOML)")
    sub.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="override one case entry (repeatable)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="shearband", description="Shear localization in granular fault gouge.")
    parser.add_argument("--version", action="version", version=f"shearband {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    hom = commands.add_parser("homogeneous", help="homogeneous steady state against rate (CSV)")
    hom.add_argument("--material", choices=("sand", "glass"), default="sand")
    hom.add_argument("--tapping", choices=("on", "off"), default="off")
    rates = hom.add_mutually_exclusive_group()
    rates.add_argument("--q", type=float, nargs="+", metavar="Q", help="imposed rates")
    rates.add_argument("--q-range", nargs=3, metavar=("QMIN", "QMAX", "N"), help="N log-spaced rates")
    hom.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="override a Table I parameter (repeatable)")
    hom.add_argument("--out", metavar="FILE.csv", help="write the CSV here instead of stdout")
    hom.set_defaults(handler=homogeneous)

    run = commands.add_parser("run", help="run a case: fields, history and summary into DIR")
    _add_case_options(run)
    run.add_argument("--out", required=True, metavar="DIR", help="output directory")
    mode = run.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace an existing output directory")
    mode.add_argument("--resume", action="store_true", help="continue from the last checkpoint in DIR")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=_run)

    check = commands.add_parser("check", help="validate a case file without running it")
    _add_case_options(check)
    check.set_defaults(handler=_check)

    sweep = commands.add_parser("sweep", help="run every point of a sweep file")
    _add_case_options(sweep)
    sweep.add_argument("--out", required=True, metavar="DIR", help="one run directory per point, sweep.csv")
    sweep.add_argument("--workers", type=int, default=1, metavar="N",
                       help="points run at once (capped at the cores available)")
    sweep_mode = sweep.add_mutually_exclusive_group()
    sweep_mode.add_argument("--force", action="store_true",
                            help="rerun every point, replacing its directory when it starts")
    sweep_mode.add_argument("--resume", action="store_true",
                            help="skip finished points, continue interrupted ones")
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the points on a Dask cluster ('local': a LocalCluster of N workers)")
    sweep.set_defaults(handler=_sweep)
    return parser


def _run(args: argparse.Namespace) -> int:
    from .run.directory import run_case_file

    return run_case_file(args.case, Path(args.out), args.set, force=args.force,
                         resume=args.resume, quiet=args.quiet)


def _check(args: argparse.Namespace) -> int:
    from .io.case import load_case

    case = load_case(args.case, args.set)
    print(f"{args.case}: ok (q_b = {case.loading.q!r}, {case.layer.cells} cells, "
          f"backend {case.numerics.backend}, stepper {case.numerics.stepper})")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .run.sweep import run_sweep_file

    return run_sweep_file(args.case, Path(args.out), args.set, force=args.force, resume=args.resume,
                          workers=args.workers, scheduler=args.scheduler)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.handler(args))
    except ShearbandError as err:
        print(f"shearband: error: {err}", file=sys.stderr)
        return err.exit_code
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        print(f"shearband: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("shearband: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
