"""The ``shearband`` command line.

::

    shearband homogeneous --material {sand,glass} --tapping {on,off}
                          [--q Q [Q ...] | --q-range QMIN QMAX N]
                          [--set NAME=VALUE ...] [--out FILE.csv]
    shearband run CASE.toml --out DIR [--set section.key=VALUE ...] [--force | --resume]
                  [--max-wall SECONDS]
    shearband check CASE.toml [--set section.key=VALUE ...]
    shearband keys [--markdown]
    shearband sweep SWEEP.toml --out DIR [--set ...] [--workers N] [--force | --resume]
                    [--scheduler ADDRESS|local]
    shearband view DIR [--screenshot PATH] [--strain S] [--no-open]

Errors in the input are one line on stderr and exit code 2; a run that stops
early exits with code 3, an I/O error with code 4 (see :mod:`shearband.errors`).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .case.validation import Case
    from .sweep.result import PointOutcome

from . import __version__
from .cli_homogeneous import HOMOGENEOUS_COLUMNS, MAX_RATES, MIN_RATE, homogeneous
from .console import Signalled, drop_stdout, final_line, signals_end, stdout_named
from .errors import InputError, OutputFailed, ShearbandError, one_line


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        # a subcommand names itself ("shearband run: ..."); the top level is already the prefix
        raise InputError(message, source=self.prog if " " in self.prog else None)


def _seconds(text: str) -> float:
    """``--max-wall``: a positive finite number of seconds."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise InputError(f"expects a number of seconds, got {text!r}", source="--max-wall") from None
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"must be a positive finite number of seconds, got {text!r}", source="--max-wall")
    return value


def _add_case_options(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("case", help="case file (TOML)")
    sub.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one case entry (repeatable)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="shearband", description="Shear localization in granular fault gouge.")
    parser.add_argument("--version", action="version", version=f"shearband {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    hom = commands.add_parser(
        "homogeneous",
        help="homogeneous steady state against rate (CSV)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="The paper's homogeneous steady state (eq:X_ss2 with eq:q_s2, V/V0 by eq:V4),\n"
        'one CSV row per imposed rate q (docs/model.md, "Homogeneous steady state").',
        epilog=HOMOGENEOUS_COLUMNS,
    )
    hom.add_argument(
        "--material",
        choices=("sand", "glass"),
        default="sand",
        help="Table I preset: sand (frictional noise xi, misalignment term of eq:V4) "
        "or glass beads (neither) (default: %(default)s)",
    )
    hom.add_argument(
        "--tapping",
        choices=("on", "off"),
        default="off",
        help="tapping preset: off (rho = 0, theta = 0.2) or on (rho = 5e-4, theta = 0.18) (default: %(default)s)",
    )
    rates = hom.add_mutually_exclusive_group()
    rates.add_argument(
        "--q",
        type=float,
        nargs="+",
        metavar="Q",
        help=f"imposed rates, each in [{MIN_RATE:g}, q0) (default: 61 log-spaced rates from 1e-7 to 0.5)",
    )
    rates.add_argument(
        "--q-range",
        nargs=3,
        metavar=("QMIN", "QMAX", "N"),
        help=f"N log-spaced rates from QMIN to QMAX, both in [{MIN_RATE:g}, q0), 1 <= N <= {MAX_RATES:.0e}",
    )
    hom.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a Table I parameter (repeatable; names and ranges in docs/model.md)",
    )
    hom.add_argument("--out", metavar="FILE.csv", help="write the CSV here instead of stdout")
    hom.set_defaults(handler=homogeneous)

    run = commands.add_parser("run", help="run a case: fields, history and summary into DIR")
    _add_case_options(run)
    run.add_argument("--out", required=True, metavar="DIR", help="output directory")
    mode = run.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace an existing output directory")
    mode.add_argument("--resume", action="store_true", help="continue from the last checkpoint in DIR")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--max-wall",
        type=_seconds,
        metavar="SECONDS",
        help="stop (resumable, exit 3) after this much wall time (default: numerics.max_wall)",
    )
    run.set_defaults(handler=_run)

    check = commands.add_parser(
        "check", help="validate a case file (or a sweep file and each of its points) without running it"
    )
    _add_case_options(check)
    check.set_defaults(handler=_check)

    keys = commands.add_parser(
        "keys",
        help="every case key with its type, default and accepted values",
        description="Every key of a case file with its type, default and the values "
        "it accepts on its own, from the schema check enforces.",
    )
    keys.add_argument("--markdown", action="store_true", help="as the Markdown table of docs/keys.md")
    keys.set_defaults(handler=_keys)

    sweep = commands.add_parser("sweep", help="run every point of a sweep file")
    _add_case_options(sweep)
    sweep.add_argument("--out", required=True, metavar="DIR", help="one run directory per point, sweep.csv")
    sweep.add_argument(
        "--workers", type=int, default=1, metavar="N", help="points run at once (capped at the cores available)"
    )
    sweep_mode = sweep.add_mutually_exclusive_group()
    sweep_mode.add_argument(
        "--force", action="store_true", help="rerun every point, replacing its directory when it starts"
    )
    sweep_mode.add_argument("--resume", action="store_true", help="skip finished points, continue interrupted ones")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="run the points on a Dask cluster ('local': a LocalCluster of N workers)"
    )
    sweep.set_defaults(handler=_sweep)

    view = commands.add_parser(
        "view",
        help="write DIR/paraview_view.py, a ParaView view of a run, and open it",
        description="Write DIR/paraview_view.py (a ParaView Python state: chi and log10 q across the layer "
        "with the strain as the time slider, chi and log10 q over y, the kymograph, stress and "
        "band width against strain; colour ranges fixed to the whole run's) and, with a display "
        "and ParaView installed, open it in ParaView.",
    )
    view.add_argument("dir", metavar="DIR", help="a run directory (shearband run --out DIR)")
    view.add_argument(
        "--screenshot",
        metavar="PATH",
        help="render the view into PATH (PNG) instead of opening it: with pvbatch (under "
        "xvfb-run without a display) where ParaView is installed, else with pyvista",
    )
    view.add_argument(
        "--strain",
        type=float,
        metavar="S",
        help="the strain shown first (default: the frame of the narrowest band, else the last)",
    )
    view.add_argument("--no-open", action="store_true", help="write the script only; do not start ParaView")
    view.set_defaults(handler=_view)
    return parser


def _say(text: str) -> None:
    """One line on stderr, as the command line reports."""
    print(f"shearband: {text}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    """``shearband run``: a line on stderr if the run did not finish; else, unless ``--quiet``, one
    line on stdout (the directory, the frames, the band's life), on a terminal or not.  The
    progress bar is only drawn on a terminal."""
    from .run.band import band_life_line
    from .run.directory import run_case_file
    from .run.trackers import Progress

    progress = Progress(enabled=not args.quiet and sys.stderr.isatty(), report=_say, verbose=not args.quiet)
    outcome = run_case_file(
        args.case,
        Path(args.out),
        args.set,
        force=args.force,
        resume=args.resume,
        max_wall=args.max_wall,
        progress=progress,
    )
    if outcome.message:
        where = str(outcome.out_dir)
        _say(outcome.message if outcome.message.startswith(where) else f"{where}: {outcome.message}")
    elif outcome.status == "finished" and not args.quiet:
        final_line(
            f"shearband: {outcome.out_dir}: finished, {outcome.n_frames} frames to strain "
            f"{outcome.strain:.4g}; {band_life_line(outcome.band, outcome.strain)}"
        )
    return outcome.exit_code


def _case_line(case: Case) -> str:
    """What ``check`` says of a valid case (after ``ok``)."""
    overburden = f"overburden G = {case.layer.overburden!r}, " if case.layer.overburden else ""
    return (
        f"q_b = {case.loading.q!r}, {overburden}{case.layer.cells} cells, "
        f"backend {case.numerics.backend}, stepper {case.numerics.stepper}"
    )


def _check(args: argparse.Namespace) -> int:
    """``shearband check``: validate a case file, or a sweep file and every one of its points,
    without running anything; one ``ok`` line (and one line per point of a sweep) on stdout."""
    from .case.reading import read_toml
    from .case.validation import load_case
    from .run.forecast import projected_steps_warning

    if "sweep" in read_toml(args.case) or any(text.strip().startswith("sweep.") for text in args.set):
        from .sweep.plan import load_sweep_plan, strains_text

        plan = load_sweep_plan(args.case, args.set)
        n = len(plan.points)
        extract = f"; extract strains {strains_text(plan.extract)}" if plan.extract else ""
        print(f"{args.case}: ok (sweep of {n} point{'s' if n != 1 else ''} over {', '.join(plan.keys)}{extract})")
        for point in plan.points:
            warning = projected_steps_warning(point.case)
            if warning:
                _say(f"point {point.label}: {warning}")
            print(f"  {point.label}: ok ({_case_line(point.case)})")
        return 0
    case = load_case(args.case, args.set)
    warning = projected_steps_warning(case)
    if warning:
        _say(warning)
    print(f"{args.case}: ok ({_case_line(case)})")
    return 0


def _keys(args: argparse.Namespace) -> int:
    """``shearband keys``: the case keys (:mod:`shearband.keys`) on stdout."""
    from . import keys

    sys.stdout.write(keys.markdown() if args.markdown else keys.text())
    return 0


def _sweep(args: argparse.Namespace) -> int:
    """``shearband sweep``: a line per point that did not finish, a bar on a terminal, the result's code."""
    from .run.trackers import signal_name
    from .sweep.execute import run_sweep_file
    from .sweep.report import ConsoleReporter

    reporter = ConsoleReporter(bar=not args.quiet and sys.stderr.isatty())
    result = run_sweep_file(
        args.case,
        Path(args.out),
        args.set,
        force=args.force,
        resume=args.resume,
        workers=args.workers,
        scheduler=args.scheduler,
        reporter=reporter,
    )
    if result.signal is not None:
        _say(
            f"{result.directory}: sweep interrupted by {signal_name(result.signal)} ({result.done} of "
            f"{len(result.points)} points done); continue with --resume"
        )
    elif not args.quiet:
        final_line(f"shearband: {result.directory}: {_sweep_counts(result.points)}; table {result.table}")
    return result.exit_code


def _view(args: argparse.Namespace) -> int:
    """``shearband view``: write the state, then render it (``--screenshot``) or open it."""
    import os
    import subprocess

    from . import view

    setup = view.prepare(Path(args.dir), args.strain)
    script = view.write_script(setup)
    tools = view.paraview_tools()
    print(f"shearband: wrote {script} (open it: paraview --script={script})")
    if tools["paraview"] is None and tools["pvpython"] is None:
        _say(
            "ParaView is not installed (no paraview or pvpython on PATH): the script is written; "
            "install ParaView >= 5.10 to open it"
        )
    if args.screenshot:
        png = Path(args.screenshot)
        why = view.render_paraview(script, png, tools)
        if why is None:
            print(f"shearband: screenshot {png} (pvbatch)")
            return 0
        try:
            view.render_pyvista(setup, png)
        except ImportError:
            raise InputError(
                f"cannot render: {why}, and pyvista is not installed (pip install 'shearband[viz]')",
                source="--screenshot",
            ) from None
        print(f"shearband: screenshot {png} (pyvista, off screen: {why})")
    elif not args.no_open and tools["paraview"] is not None and os.environ.get("DISPLAY"):
        subprocess.Popen(
            [tools["paraview"], f"--script={script}"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        print(f"shearband: opened {script} in ParaView")
    return 0


def _sweep_counts(points: Sequence[PointOutcome]) -> str:
    """``"sweep of 4 points: 3 finished, 1 stopped"``: how the points stand, in the order of the statuses."""
    order = ("finished", "stopped", "failed", "interrupted", "pending")
    counts = {status: sum(1 for p in points if p.status == status) for status in order}
    parts = [f"{n} {status}" for status, n in counts.items() if n]
    return f"sweep of {len(points)} point{'s' if len(points) != 1 else ''}: {', '.join(parts) or 'none'}"


def _check_out(args: argparse.Namespace) -> None:
    """An empty ``--out`` is refused (``Path("")`` would silently be the current directory)."""
    out = getattr(args, "out", None)
    if out is not None and not out.strip():
        raise InputError("is empty: give a directory (or file) name", source="--out")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code.

    Floating-point trouble (overflow, division by zero, invalid operations)
    raises instead of warning, so that it ends as a step failure or a one-line
    error, never as a warning on stderr.
    """
    import warnings

    import numpy as np

    parser = build_parser()
    try:
        with np.errstate(all="raise", under="ignore"), warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            args = parser.parse_args(argv)
            _check_out(args)
            with signals_end(args.command), stdout_named(args.command):
                return int(args.handler(args))
    except ShearbandError as err:
        print(f"shearband: error: {one_line(str(err))}", file=sys.stderr)
        return err.exit_code
    except BrokenPipeError:  # the reader of stdout has gone (``| head``): as if killed by SIGPIPE
        drop_stdout()
        return 128 + signal.SIGPIPE
    except OSError as err:
        from .io.atomic import user_path

        where = f"{user_path(err.filename)}: " if err.filename else ""
        print(f"shearband: error: I/O error: {where}{err.strerror or err}", file=sys.stderr)
        return OutputFailed.exit_code
    except (ArithmeticError, RuntimeWarning, RecursionError, MemoryError) as err:
        text = one_line(str(err)) or type(err).__name__
        print(
            f"shearband: error: numerical failure ({type(err).__name__}: {text}); "
            "the input is outside the range the model handles",
            file=sys.stderr,
        )
        return 3
    except KeyboardInterrupt:
        print("shearband: interrupted", file=sys.stderr)
        return 130
    except Signalled as stop:
        from .run.trackers import signal_name

        print(f"shearband: interrupted by {signal_name(stop.signum)}", file=sys.stderr)
        return 128 + stop.signum
    finally:
        from .io.atomic import remove_own_temps

        remove_own_temps()  # (none is left unless the process is being torn down mid-write)


if __name__ == "__main__":
    sys.exit(main())
