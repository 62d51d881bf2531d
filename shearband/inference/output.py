"""A fit's directory: what it owns there, and the files it writes (each atomically).

* ``fit.json``: the answer (:meth:`~shearband.inference.result.FitResult.as_json`);
* ``model.csv``: per data row the control, the data, the model at the best values,
  the residual and the normalized residual (and, for the layer, the run's directory);
* ``fit.png``: per data set the data with error bars and the fitted curve, the
  normalized residuals below (matplotlib, the ``[viz]`` extra; without it the fit
  says the figure was skipped);
* MCMC: ``corner.png`` (the posterior's marginals and pairs) and ``chain.csv`` (the
  kept samples with their log posterior);
* the layer model: ``runs.json`` and ``runs/`` (:mod:`~shearband.inference.layer`).

Like a sweep's directory (:mod:`shearband.sweep.directory`) it has a manifest,
``.shearband-fit.json``, and a lock while a fit writes it; a plain fit refuses a
directory that holds anything else, ``--force`` (only in a fit's directory) removes
what the manifest lists first, ``--resume`` keeps the runs.
"""

from __future__ import annotations

import csv
import io
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..errors import InputError, import_failure
from ..io.atomic import atomic_write_bytes, atomic_write_json, atomic_write_text, is_link
from ..io.layout import LOCK, CorruptFile, read_manifest
from ..run.ownership import check_out_dir, own_entries, refuse_links, write_manifest
from .layer import RUNS_DIR, RUNS_INDEX
from .observables import CONTROL_UNIT
from .result import FitResult

FIT_MANIFEST = ".shearband-fit.json"
FIT_JSON = "fit.json"
MODEL_TABLE = "model.csv"
FIGURE = "fit.png"
CORNER = "corner.png"
CHAIN = "chain.csv"
FIT_FILES = (FIT_JSON, MODEL_TABLE, FIGURE, CORNER, CHAIN, RUNS_INDEX)


def check_fit_directory(out_dir: Path, force: bool, resume: bool) -> None:
    """Refuse a directory the fit may not write, before anything is created."""
    if force and resume:
        raise InputError("--force and --resume exclude each other", key="--force")
    check_out_dir(out_dir)
    if not out_dir.is_dir():
        return
    refuse_links(out_dir, (*FIT_FILES, FIT_MANIFEST, LOCK, RUNS_DIR))
    try:
        manifest = read_manifest(out_dir, FIT_MANIFEST)
    except CorruptFile as exc:
        raise InputError(
            f"{exc}: not a fit's manifest; move it away or give another --out", source=str(out_dir)
        ) from None
    entries = own_entries(out_dir, FIT_MANIFEST, FIT_FILES)
    if not entries:
        return
    if manifest is None:
        raise InputError(
            f"output directory exists, is not empty and was not made by shearband fit (no {FIT_MANIFEST})",
            source=str(out_dir),
        )
    if not (force or resume):
        raise InputError(
            "output directory exists and is not empty; use --force to replace the fit or --resume to continue it",
            source=str(out_dir),
        )


def prepare_fit_directory(out_dir: Path, force: bool) -> None:
    """With the lock held: the manifest, and with ``force`` the previous fit's files removed."""
    if force:
        for name in (*FIT_FILES, RUNS_DIR):
            path = out_dir / name
            if is_link(path):
                continue
            if path.is_dir():
                shutil.rmtree(path)
            elif path.is_file():
                path.unlink()
    write_manifest(
        out_dir,
        {"written_by": "shearband", "version": __version__, "kind": "fit", "files": [*FIT_FILES, RUNS_DIR, LOCK]},
        FIT_MANIFEST,
    )


def _number(x: float) -> str:
    return "" if not np.isfinite(x) else repr(float(x))


def model_table(result: FitResult) -> str:
    spec = result.spec
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    layer = result.directories is not None
    writer.writerow(
        [
            "data",
            "control",
            "x",
            "x_unit",
            "q_b",
            "observable",
            "unit",
            "value",
            "sigma",
            "model",
            "residual",
            "normalized_residual",
            "counted",
            *(["run"] if layer else []),
        ]
    )
    j = 0
    for d in spec.datasets:
        for i in range(len(d.table)):
            model = result.predictions[j]
            residual = model - d.table.y[i]
            row = [
                d.name,
                d.table.control,
                repr(float(d.table.x[i])),
                CONTROL_UNIT[d.table.control],
                repr(float(d.q[i])),
                d.table.observable,
                d.table.unit,
                repr(float(d.table.y[i])),
                repr(float(d.table.sigma[i])),
                _number(model),
                _number(residual),
                _number(residual / d.table.sigma[i]),
                "true" if d.counted[i] else "false",
            ]
            if layer:
                assert result.directories is not None
                row.append(result.directories[j] or "")
            writer.writerow(row)
            j += 1
    return buffer.getvalue()


def chain_table(result: FitResult) -> str:
    assert result.posterior is not None
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*(p.key for p in result.spec.parameters), "log_posterior"])
    for sample, logp in zip(result.posterior.samples, result.posterior.log_posterior):
        writer.writerow([*(repr(float(x)) for x in sample), repr(float(logp))])
    return buffer.getvalue()


def _png(fig: Any) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    return buffer.getvalue()


def figure(result: FitResult, curves: list[tuple[np.ndarray, np.ndarray] | None]) -> bytes:
    """``fit.png``: per data set the data, the model (curve or points) and the residuals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = result.spec
    n = len(spec.datasets)
    fig, axes = plt.subplots(
        2, n, figsize=(4.6 * n, 5.2), squeeze=False, sharex="col", gridspec_kw={"height_ratios": [3, 1]}
    )
    j = 0
    for i, d in enumerate(spec.datasets):
        top, bottom = axes[0, i], axes[1, i]
        rows = slice(j, j + len(d.table))
        model = result.predictions[rows]
        top.errorbar(d.table.x, d.table.y, yerr=d.table.sigma, fmt="o", ms=4, color="k", capsize=2, label="data")
        curve = curves[i]
        if curve is not None:
            top.plot(curve[0], curve[1], "-", color="tab:blue", label=f"{spec.model} model")
        else:
            top.plot(d.table.x, model, "s--", color="tab:blue", ms=4, label=f"{spec.model} model (runs)")
        bottom.axhline(0.0, color="0.6", lw=0.8)
        bottom.plot(d.table.x[d.counted], ((model - d.table.y) / d.table.sigma)[d.counted], "o", ms=4, color="tab:red")
        top.set_xscale("log")
        unit = "" if d.table.unit == "1" else f" ({d.table.unit})"
        top.set_ylabel(
            d.table.observable + unit + ("\n(from the lowest rate)" if d.reference is not None else ""), fontsize=8
        )
        top.set_title(d.name)
        top.legend(fontsize=7, frameon=False)
        bottom.set_xlabel(f"{d.table.control} ({CONTROL_UNIT[d.table.control]})")
        bottom.set_ylabel("(model - data)/sigma")
        j += len(d.table)
    fig.suptitle(
        f"{Path(spec.source).name}: chi2 = {result.chi_square:.4g}, dof = {result.dof}, "
        f"reduced {result.reduced_chi_square:.3g} ({result.status})",
        fontsize=9,
    )
    fig.tight_layout()
    data = _png(fig)
    plt.close(fig)
    return data


def corner(result: FitResult) -> bytes:
    """``corner.png``: histograms of each parameter's marginal, scatter of each pair, the optimum marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert result.posterior is not None
    samples = result.posterior.samples
    names = [p.key for p in result.spec.parameters]
    k = len(names)
    fig, axes = plt.subplots(k, k, figsize=(2.4 * k + 0.6, 2.4 * k + 0.6), squeeze=False)
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(samples[:, i], bins=40, color="tab:blue", histtype="step")
                ax.axvline(result.best[i], color="tab:red", lw=0.8)
                for edge in result.posterior.interval[i]:
                    ax.axvline(edge, color="0.5", ls="--", lw=0.8)
                ax.set_yticks([])
            else:
                ax.hist2d(samples[:, j], samples[:, i], bins=40, cmap="Blues")
                ax.plot(result.best[j], result.best[i], "+", color="tab:red", ms=10)
            if i == k - 1:
                ax.set_xlabel(names[j], fontsize=8)
            if j == 0 and i > 0:
                ax.set_ylabel(names[i], fontsize=8)
            ax.tick_params(labelsize=7)
    fig.tight_layout()
    data = _png(fig)
    plt.close(fig)
    return data


def write_outputs(result: FitResult, out_dir: Path, curves: list[tuple[np.ndarray, np.ndarray] | None]) -> list[str]:
    """Write the fit's files; returns notes (a figure skipped without matplotlib)."""
    notes: list[str] = []
    atomic_write_text(out_dir / MODEL_TABLE, model_table(result), follow=False)
    if result.posterior is not None:
        atomic_write_text(out_dir / CHAIN, chain_table(result), follow=False)
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        notes.append(f"figures skipped: {import_failure('matplotlib', 'viz', exc)}")
    else:
        atomic_write_bytes(out_dir / FIGURE, figure(result, curves), follow=False)
        if result.posterior is not None:
            atomic_write_bytes(out_dir / CORNER, corner(result), follow=False)
    result.warnings.extend(notes)
    atomic_write_json(out_dir / FIT_JSON, result.as_json(), follow=False)
    return notes
