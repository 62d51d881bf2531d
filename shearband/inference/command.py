"""``shearband fit FIT.toml --out DIR``: the command line of a fit.

:func:`add_parser` adds the subcommand to the command line's subparsers and
:func:`main` runs it: the fit's table of parameters (value, standard error, 95 %
interval or "unconstrained") and its chi-square on stdout unless ``--quiet``, each
warning on stderr, and the exit code: 0 converged, 2 bad input (nothing written),
3 stopped on the iteration limit, a chain not converged or a layer run that failed,
4 an I/O error, 128 + N interrupted by signal N (``--resume`` continues).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .result import FitResult

DESCRIPTION = """\
Fit the free parameters of a fit file (material.xi0, tapping.theta, ... with bounds and
optional priors) to measured data (CSV or netCDF: omega in rad/s or q, an observable
and its uncertainty) by least squares, with standard errors and correlations from the
Jacobian, or by MCMC (emcee, the [fit] extra) for the homogeneous model.  The model is
the homogeneous steady state (milliseconds per evaluation) or the resolved layer (each
data point a steady run into DIR/runs/, through the sweep machinery; resumable).
Writes DIR/fit.json, DIR/model.csv and DIR/fit.png (corner.png and chain.csv for MCMC).
See docs/fitting.md."""

EPILOG = """\
exit codes: 0 converged; 2 bad input (the fit file, its data or DIR: nothing written);
3 stopped on the iteration limit, a chain that did not converge, or a layer run that
failed; 4 an I/O error; 128+N interrupted by signal N (continue with --resume)."""


def add_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``fit`` to the command line's subparsers."""
    sub = commands.add_parser(
        "fit",
        help="fit parameters to measured data (least squares or MCMC)",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub.add_argument("fit", metavar="FIT.toml", help="fit file (TOML; docs/fitting.md)")
    sub.add_argument("--out", required=True, metavar="DIR", help="fit.json, model.csv, fit.png (and the layer's runs)")
    mode = sub.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace a previous fit in DIR")
    mode.add_argument("--resume", action="store_true", help="continue a fit in DIR, reusing its finished runs")
    sub.add_argument(
        "--workers", type=int, default=1, metavar="N", help="layer runs at once (capped at the cores available)"
    )
    sub.add_argument(
        "--scheduler", metavar="ADDRESS", help="run the layer's points on a Dask cluster ('local': a LocalCluster)"
    )
    sub.add_argument("--quiet", action="store_true", help="print only warnings and errors")
    sub.set_defaults(handler=main)
    return sub


def _say(text: str) -> None:
    print(f"shearband: {text}", file=sys.stderr)


def main(args: argparse.Namespace) -> int:
    """Run the fit of ``args``; returns the exit code."""
    from ..sweep.report import ConsoleReporter
    from .fit import run_fit
    from .layer import Interrupted

    try:
        result = run_fit(
            args.fit,
            Path(args.out),
            force=args.force,
            resume=args.resume,
            workers=args.workers,
            scheduler=args.scheduler,
            reporter=ConsoleReporter(bar=False),
        )
    except Interrupted as stop:
        from ..run.trackers import signal_name

        _say(f"{args.out}: fit interrupted by {signal_name(stop.signum)}; continue with --resume")
        return 128 + stop.signum
    for line in result.warnings:
        _say(f"warning: {line}")
    if result.status != "converged":
        _say(f"{args.out}: {result.status}: {result.message}")
    if not args.quiet:
        print(summary_text(result))
    return result.exit_code


def summary_text(result: FitResult) -> str:
    """The parameters and the chi-square, as the command prints them."""
    lines = [f"shearband: {result.out_dir}: fit {result.status} ({result.spec.model}, {result.spec.method.name})"]
    width = max(len(p.key) for p in result.spec.parameters)
    u = result.uncertainty
    for i, p in enumerate(result.spec.parameters):
        if p.key in u.unconstrained:
            detail = "unconstrained by the data"
        else:
            lo, hi = u.interval[i]
            detail = f"+- {u.standard_error[i]:.3g}  (95 %: {lo:.6g} .. {hi:.6g})"
        if result.posterior is not None:
            post = result.posterior
            detail += f"; posterior {post.median[i]:.6g} [{post.interval[i][0]:.6g}, {post.interval[i][1]:.6g}]"
        lines.append(f"  {p.key:<{width}s} = {result.best[i]:.6g} {detail}")
    lines.append(
        f"  chi2 = {result.chi_square:.4g}, dof = {result.dof}, reduced {result.reduced_chi_square:.4g}; "
        f"{result.counters.get('evaluations')} evaluations, {result.wall_time:.1f} s"
    )
    runs = result.counters.get("runs_started")
    if runs is not None:
        lines.append(f"  layer runs: {runs} run, {result.counters.get('points_reused')} points read from finished runs")
    return "\n".join(lines)
