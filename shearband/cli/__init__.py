"""The ``shearband`` command line.

::

    shearband homogeneous --material {sand,glass} --tapping {on,off}
                          [--q Q [Q ...] | --q-range QMIN QMAX N]
                          [--set NAME=VALUE ...] [--out FILE.csv]
    shearband run CASE.toml --out DIR [--set section.key=VALUE ...] [--force | --resume]
                  [--max-wall SECONDS]
    shearband check CASE_OR_SWEEP.toml [--set section.key=VALUE ...]
    shearband keys [--markdown]
    shearband schema
    shearband cases
    shearband sweep SWEEP.toml --out DIR [--set ...] [--workers N] [--force | --resume]
                    [--scheduler ADDRESS|local]
    shearband view DIR [--screenshot PATH] [--size WIDTHxHEIGHT] [--strain S] [--no-open]
    shearband export DIR [--vtk] [--csv]
    shearband fit FIT.toml --out DIR [--force | --resume] [--workers N] [--scheduler ADDRESS] [--quiet]

CASE, CASE_OR_SWEEP and SWEEP are a file, or the name of a case file shipped
with the package (``shearband cases`` lists them: ``shearband run sand_steady_band``).

Errors in the input are one line on stderr and exit code 2; a run that stops
early exits with code 3, an I/O error with code 4 (see :mod:`shearband.errors`);
every line of a command that fails starts ``shearband: error:``.
"""

from __future__ import annotations

import argparse
import errno
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..case.validation import Case
    from ..sweep.result import PointOutcome

from .._version import __version__
from ..errors import InputError, OutputFailed, ShearbandError, one_line
from .console import (
    ERROR_PREFIX,
    PRINTING,
    Signalled,
    drop_stdout,
    final_line,
    interrupts_deferred,
    reopen_closed_streams,
    signals_end,
    stdout_named,
)
from .homogeneous import HOMOGENEOUS_COLUMNS, MAX_RATES, MIN_RATE
from .homogeneous import homogeneous as homogeneous_command
from .paraview_state import RESOLUTION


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


#: What every command's help ends with: where the keys are, and the exit codes.
KEYS_POINTER = "Every case key, with its type, default, units and meaning: shearband keys (docs/keys.md)."
EXIT_CODES = {
    0: "done",
    2: "bad input: one line on stderr naming the file and key (or option)",
    3: "a run stopped early (resumable with --resume) or a numerical failure",
    4: "an I/O error (a file or directory that cannot be written)",
    130: "interrupted (Ctrl-C); 128+N: ended by signal N",
}


def _epilog(codes: Sequence[int], extra: str = "", keys: bool = True) -> str:
    """A command's help epilog: ``extra``, the pointer to ``shearband keys`` and its exit codes."""
    lines = [extra, ""] if extra else []
    if keys:
        lines += [KEYS_POINTER, ""]
    lines.append("exit codes:")
    lines += [f"  {code:<4} {EXIT_CODES[code]}" for code in codes]
    return "\n".join(lines)


def _command(
    commands: Any, name: str, summary: str, description: str, codes: Sequence[int], extra: str = "", keys: bool = True
) -> argparse.ArgumentParser:
    """A subcommand with its one-line summary, description and epilog (keys, exit codes)."""
    return commands.add_parser(
        name,
        help=summary,
        description=description,
        epilog=_epilog(codes, extra, keys),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _add_overrides(
    sub: argparse.ArgumentParser,
    metavar: str = "SECTION.KEY=VALUE",
    what: str = "override one case entry (repeatable; the keys: shearband keys)",
) -> None:
    sub.add_argument("--set", action="append", default=[], metavar=metavar, help=what)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="shearband",
        description="Shear localization in granular fault gouge: the STZ compactivity across a sheared layer.",
        epilog=_epilog((0, 2, 3, 4, 130), "Each command's own help: shearband COMMAND --help."),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"shearband {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    hom = _command(
        commands,
        "homogeneous",
        "homogeneous steady state against rate (CSV)",
        "The paper's homogeneous steady state (eq:X_ss2 with eq:q_s2, V/V0 by eq:V4),\n"
        'one CSV row per imposed rate q (docs/model.md, "Homogeneous steady state").',
        (0, 2, 4, 130),
        HOMOGENEOUS_COLUMNS,
        keys=False,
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
    _add_overrides(hom, "NAME=VALUE", "override a Table I parameter (repeatable; names and ranges in docs/model.md)")
    hom.add_argument("--out", metavar="FILE.csv", help="write the CSV here instead of stdout")
    hom.set_defaults(handler=homogeneous_command)

    run = _command(
        commands,
        "run",
        "run a case: fields, history and summary into DIR",
        "Run one case file (TOML) into the run directory DIR: the frames (fields.pvd and\n"
        "frames/, fields.nc), history.csv, kymograph.vtr, checkpoint.npz and summary.json.\n"
        "A progress bar on a terminal; one line on stdout when the run finished.",
        (0, 2, 3, 4, 130),
    )
    run.add_argument("case", metavar="CASE", help="a case file (TOML), or the name of a shipped one (shearband cases)")
    _add_overrides(run)
    run.add_argument("--out", required=True, metavar="DIR", help="the run directory")
    mode = run.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace an existing run directory")
    mode.add_argument("--resume", action="store_true", help="continue from the last checkpoint in DIR")
    run.add_argument("--quiet", action="store_true", help="no progress bar, and no final line on stdout")
    run.add_argument(
        "--max-wall",
        type=_seconds,
        metavar="SECONDS",
        help="stop (resumable, exit 3) after this much wall time (default: numerics.max_wall)",
    )
    run.set_defaults(handler=_run)

    check = _command(
        commands,
        "check",
        "validate a case file (or a sweep file and each of its points) without running it",
        "Validate a case file, or a sweep file and every one of its points, as run and sweep\n"
        "would, without running anything: one 'ok' line on stdout (and one per point).",
        (0, 2, 4, 130),
    )
    check.add_argument(
        "case",
        metavar="CASE_OR_SWEEP",
        help="a case file (TOML), or a sweep file (a case file with a [sweep] table), or the name of a "
        "shipped one (shearband cases)",
    )
    _add_overrides(check)
    check.set_defaults(handler=_check)

    keys = _command(
        commands,
        "keys",
        "every case key with its type, default, accepted values, units and meaning",
        "Every key of a case file with its type, default, the values it accepts on its own,\n"
        "its units and its meaning, from the schema check enforces.",
        (0, 4),
        keys=False,
    )
    keys.add_argument("--markdown", action="store_true", help="as the Markdown table of docs/keys.md")
    keys.set_defaults(handler=_keys)

    schema = _command(
        commands,
        "schema",
        "the JSON Schema of a case file (for editors: taplo, VS Code)",
        "Print the JSON Schema (draft 2020-12) of a case file, from the schema check\n"
        "enforces, so that TOML editors complete and check case files: save it (for example\n"
        "as shearband.schema.json) and point taplo or VS Code's Even Better TOML to it\n"
        '(a "#:schema ./shearband.schema.json" line at the top of a case file does both).\n'
        "Rules between keys (loading.q < q0, ...) are check's.",
        (0, 4),
    )
    schema.set_defaults(handler=_schema)

    cases = _command(
        commands,
        "cases",
        "the case and sweep files shipped with the package, each with what it shows",
        "List the case files and the sweep files installed with the package, each with the\n"
        "first line of its comment, and the directory that holds them. run and check take a\n"
        "case's name for its file (shearband run sand_steady_band --out DIR), sweep and check\n"
        "a sweep's; copy a file from the directory to change it.",
        (0, 4),
        keys=False,
    )
    cases.set_defaults(handler=_cases)

    sweep = _command(
        commands,
        "sweep",
        "run every point of a sweep file",
        "Run every point of a sweep file (a case file with a [sweep] table of keys and their\n"
        "values) into DIR: one run directory per point, sweep.csv and sweep.nc.",
        (0, 2, 3, 4, 130),
    )
    sweep.add_argument(
        "case",
        metavar="SWEEP",
        help="a sweep file: a case file (TOML) with a [sweep] table (docs/model.md), or the name of a shipped "
        "one (shearband cases)",
    )
    _add_overrides(sweep)
    sweep.add_argument("--out", required=True, metavar="DIR", help="one run directory per point, sweep.csv")
    sweep.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="points run at once, capped at the cores available (default: %(default)s)",
    )
    sweep_mode = sweep.add_mutually_exclusive_group()
    sweep_mode.add_argument(
        "--force", action="store_true", help="rerun every point, replacing its directory when it starts"
    )
    sweep_mode.add_argument("--resume", action="store_true", help="skip finished points, continue interrupted ones")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar, and no final line on stdout")
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="run the points on a Dask cluster ('local': a LocalCluster of N workers)"
    )
    sweep.set_defaults(handler=_sweep)

    view = _command(
        commands,
        "view",
        "write DIR/paraview_view.py, a ParaView view of a run, and open it",
        "Write DIR/paraview_view.py (a ParaView Python state: chi and log10 q across the layer\n"
        "with the strain as the time slider, chi and log10 q over y, the kymograph, stress and\n"
        "band width against strain, a marker of the strain shown; colour ranges the whole\n"
        "run's) and, with a display and ParaView installed, open it in ParaView (which shows\n"
        "its Welcome dialog first: close it and the view appears).",
        (0, 2, 4, 130),
        keys=False,
    )
    view.add_argument("dir", metavar="DIR", help="a run directory (shearband run --out DIR)")
    view.add_argument(
        "--screenshot",
        metavar="PATH",
        help="render the view into PATH (a new file, or a PNG file it replaces) instead of opening it: "
        "with pvbatch (under xvfb-run without a display) where ParaView is installed, else with pyvista",
    )
    view.add_argument(
        "--size",
        type=_size,
        default="x".join(str(n) for n in RESOLUTION),
        metavar="WIDTHxHEIGHT",
        help="the screenshot's size in pixels (default: %(default)s)",
    )
    view.add_argument(
        "--strain",
        type=float,
        metavar="S",
        help="the strain shown first (default: the frame of the narrowest band, else the last)",
    )
    view.add_argument("--no-open", action="store_true", help="write the script only; do not start ParaView")
    view.set_defaults(handler=_view)

    export = _command(
        commands,
        "export",
        "rebuild a run's VTU/PVD series, kymograph and history.csv from its fields.nc",
        "Write the exports of the run in DIR again from its store, fields.nc: the VTU/PVD\n"
        "series and kymograph.vtr (--vtk) and history.csv (--csv); both without either flag.\n"
        "For a run made with output.vtk = false, or whose exports were removed or damaged.",
        (0, 2, 4, 130),
        keys=False,
    )
    export.add_argument("dir", metavar="DIR", help="a run directory (shearband run --out DIR)")
    export.add_argument("--vtk", action="store_true", help="the VTU/PVD series and kymograph.vtr")
    export.add_argument("--csv", action="store_true", help="history.csv")
    export.set_defaults(handler=_export)

    from ..inference.command import add_parser as add_fit_parser

    add_fit_parser(commands)
    return parser


def _say(text: str) -> None:
    """One line on stderr, as the command line reports (a notice, a warning)."""
    print(f"shearband: {text}", file=sys.stderr)


def _fail(text: str) -> None:
    """The line on stderr of a command that ends with a non-zero exit: every such line has one prefix."""
    print(f"{ERROR_PREFIX}{text}", file=sys.stderr)


def _size(text: str) -> tuple[int, int]:
    """``--size WIDTHxHEIGHT``: two whole numbers of pixels, each 200 to 8000."""
    width, sep, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        size = (0, 0)
    if not sep or not all(200 <= n <= 8000 for n in size):
        raise InputError(f"expects WIDTHxHEIGHT in pixels (each 200 to 8000), got {text!r}", source="--size")
    return size


def _run(args: argparse.Namespace) -> int:
    """``shearband run``: a line on stderr if the run did not finish; else, unless ``--quiet``, one
    line on stdout (the directory, the frames, the band's life), on a terminal or not.  The
    progress bar is only drawn on a terminal."""
    from ..case.shipped import find_case
    from ..run.band import band_life_line
    from ..run.directory import run_case_file
    from ..run.trackers import Progress

    progress = Progress(enabled=not args.quiet and sys.stderr.isatty(), report=_say, verbose=not args.quiet)
    outcome = run_case_file(
        find_case(args.case, ("case",)),
        Path(args.out),
        args.set,
        force=args.force,
        resume=args.resume,
        max_wall=args.max_wall,
        progress=progress,
    )
    if outcome.message:
        where = str(outcome.out_dir)
        line = outcome.message if outcome.message.startswith(where) else f"{where}: {outcome.message}"
        (_fail if outcome.exit_code else _say)(line)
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
    from ..case.reading import read_toml
    from ..case.shipped import find_case
    from ..case.validation import load_case
    from ..run.forecast import projected_steps_warning

    args.case = find_case(args.case, ("case", "sweep"))
    if "sweep" in read_toml(args.case) or any(text.strip().startswith("sweep.") for text in args.set):
        from ..sweep.plan import load_sweep_plan, strains_text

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
    """``shearband keys``: the case keys (:mod:`shearband.cli.keys`) on stdout."""
    from . import keys

    sys.stdout.write(keys.markdown() if args.markdown else keys.text())
    return 0


def _schema(args: argparse.Namespace) -> int:
    """``shearband schema``: the JSON Schema of a case file (:func:`shearband.cli.keys.json_schema`) on stdout."""
    import json

    from . import keys

    sys.stdout.write(json.dumps(keys.json_schema(), indent=2) + "\n")
    return 0


def _cases(args: argparse.Namespace) -> int:
    """``shearband cases``: the shipped case and sweep files, by kind, each with its description."""
    from ..case.shipped import directory, shipped_cases

    found = shipped_cases()
    width = max(len(case.name) for case in found)
    lines = [f"The case files shipped with shearband, in {directory()}:"]
    for kind, how in (("case", "shearband run NAME --out DIR"), ("sweep", "shearband sweep NAME --out DIR")):
        lines += ["", f"{kind} files ({how}):"]
        lines += [f"  {case.name:<{width}}  {case.description}" for case in found if case.kind == kind]
    print("\n".join(lines))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    """``shearband sweep``: a line per point that did not finish, a bar on a terminal, the result's code."""
    from ..case.shipped import find_case
    from ..run.trackers import signal_name
    from ..sweep.execute import run_sweep_file
    from ..sweep.report import ConsoleReporter

    reporter = ConsoleReporter(bar=not args.quiet and sys.stderr.isatty())
    result = run_sweep_file(
        find_case(args.case, ("sweep",)),
        Path(args.out),
        args.set,
        force=args.force,
        resume=args.resume,
        workers=args.workers,
        scheduler=args.scheduler,
        reporter=reporter,
    )
    if result.signal is not None:
        _fail(
            f"{result.directory}: sweep interrupted by {signal_name(result.signal)} ({result.done} of "
            f"{len(result.points)} points done); continue with --resume"
        )
    elif not args.quiet:
        final_line(f"shearband: {result.directory}: {_sweep_counts(result.points)}; table {result.table}")
    return result.exit_code


def _view(args: argparse.Namespace) -> int:
    """``shearband view``: write the state, then render it (``--screenshot``) or open it.

    The screenshot's path is checked before anything is written (only a new file or a PNG file is
    replaced, :func:`~shearband.cli.view.screenshot_target`); the image is rendered beside it and
    moved onto it whole.
    """
    import os
    import subprocess

    from . import view

    png = view.screenshot_target(args.screenshot) if args.screenshot is not None else None
    setup = view.prepare(Path(args.dir), args.strain)
    script = view.write_script(setup, args.size)
    tools = view.paraview_tools()
    print(f"shearband: wrote {script} (open it: paraview --script={script})")
    if tools["paraview"] is None and tools["pvpython"] is None:
        _say(
            "ParaView is not installed (no paraview or pvpython on PATH): the script is written; "
            "install ParaView >= 5.10 to open it"
        )
    if png is not None:
        how = view.render_screenshot(setup, script, png, tools, args.size)
        print(f"shearband: screenshot {png} ({how})")
    elif args.no_open:
        pass
    elif tools["paraview"] is None:
        pass  # (said above, or only pvpython: the state is for the GUI)
    elif not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        _say(
            "ParaView not opened: there is no display here (DISPLAY is not set); open the state where there "
            f"is one (paraview --script={script}), or render it here (--screenshot view.png)"
        )
    else:
        subprocess.Popen(
            [tools["paraview"], f"--script={script}"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        print(
            f"shearband: opened {script} in ParaView; it shows its Welcome dialog first: close it "
            '(or tick "Don\'t show this again") and the view appears'
        )
    return 0


def _export(args: argparse.Namespace) -> int:
    """``shearband export``: the run's exports written again from its ``fields.nc``; one line on stdout."""
    from ..run.export import export_run

    both = not (args.vtk or args.csv)
    written = export_run(Path(args.dir), vtk=args.vtk or both, csv=args.csv or both)
    print(f"shearband: {args.dir}: wrote {len(written)} file{'s' if len(written) != 1 else ''} from fields.nc")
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


def _quiet_teardown() -> None:
    """After a signal ended the command, the objects it interrupted mid-construction (numba's
    compiler's, say) may fail in their ``__del__`` as the interpreter ends: the command's one line
    has been said, so those reports are dropped."""
    sys.unraisablehook = lambda _info: None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code.

    Floating-point trouble (overflow, division by zero, invalid operations)
    raises instead of warning, so that it ends as a step failure or a one-line
    error, never as a warning on stderr.  Everything but this module's own
    imports happens inside the handlers: a Ctrl-C at any moment is one line.
    A closed stdout or stderr is the null device (a command whose result is
    its stdout then fails, exit 4).
    """
    try:
        with interrupts_deferred():
            closed = reopen_closed_streams()
            import warnings

            import numpy as np

            parser = build_parser()
        with np.errstate(all="raise", under="ignore"), warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            args = parser.parse_args(argv)
            _check_out(args)
            if "stdout" in closed and args.command in PRINTING:
                raise OSError(errno.EBADF, "is closed (the command's result is its output)", "stdout")
            with signals_end(args.command), stdout_named(args.command):
                return int(args.handler(args))
    except ShearbandError as err:
        _fail(one_line(str(err)))
        return err.exit_code
    except BrokenPipeError:  # the reader of stdout has gone (``| head``): as if killed by SIGPIPE
        drop_stdout()
        return 128 + signal.SIGPIPE
    except OSError as err:
        from ..io.atomic import user_path

        where = f"{user_path(err.filename)}: " if err.filename else ""
        _fail(f"I/O error: {where}{err.strerror or err}")
        return OutputFailed.exit_code
    except (ArithmeticError, RuntimeWarning, RecursionError, MemoryError) as err:
        text = one_line(str(err)) or type(err).__name__
        _fail(f"numerical failure ({type(err).__name__}: {text}); the input is outside the range the model handles")
        return 3
    except KeyboardInterrupt:
        _fail("interrupted")
        _quiet_teardown()
        return 130
    except Signalled as stop:
        from ..run.trackers import signal_name

        _fail(f"interrupted by {signal_name(stop.signum)}")
        _quiet_teardown()
        return 128 + stop.signum
    finally:
        from ..io.atomic import remove_own_temps

        remove_own_temps()  # (none is left unless the process is being torn down mid-write)


if __name__ == "__main__":
    sys.exit(main())
