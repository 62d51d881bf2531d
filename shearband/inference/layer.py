"""The layer model: each data point one steady run of the resolved layer, through the sweep machinery.

A parameter set at a data set's rate is the data set's case with the free values,
the rate (``loading.omega`` or ``loading.q``) and ``numerics.stop_when_steady = true``
(:meth:`~shearband.case.validation.Case.updated`: validated as any case).  The
runs a batch of parameter sets needs and that are not already done form one sweep
(:func:`~shearband.sweep.execute.run_sweep`: local processes or a Dask cluster),
in ``DIR/runs/eNNNN-HASH/``, its points normal run directories.
``DIR/runs.json`` maps each run's case fingerprint to its directory: a point that
comes again (the same parameters at the same rate: a rejected step's return, two
observables of one run, a resumed fit) is read from its finished run, not run again.
A fit replays its optimizer deterministically, so ``--resume`` meets the same batches
in the same order: finished ones are read back, an interrupted one is resumed as a
sweep is.

Observables of a run (its ``summary.json``: the settled values of its segment,
docs/model.md "Schedules and steady state"; the final ones if it did not settle by
``loading.strain``, with a warning): ``thickness_change`` is ``a * dilation``,
``s_over_p`` the settled stress, ``band_width`` the settled band width (none without
a band), ``chi`` the layer's mean chi and ``v_over_v0`` the mean of its ``V/V0``
field at the last frame (``fields.nc``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..case.validation import Case
from ..errors import InputError
from ..io.atomic import atomic_write_json
from ..io.layout import CorruptFile, read_json, read_summary
from ..sweep.axes import label_value
from ..sweep.execute import run_sweep
from ..sweep.plan import SweepPlan, SweepPoint
from ..sweep.result import SweepReporter
from .models import Model, relative, unit_factor
from .spec import DataSet, FitSpec

#: The index of the runs a fit made (fingerprint -> directory), in the fit's directory.
RUNS_INDEX = "runs.json"
#: The folder of the fit's sweeps.
RUNS_DIR = "runs"


class Interrupted(Exception):
    """A batch's sweep was stopped by a signal; ``--resume`` continues the fit."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def layer_observables(directory: Path) -> dict[str, Any]:
    """The observables of one finished run directory, ``settled`` and ``status``."""
    summary = read_summary(directory)
    if summary is None:
        return {"status": "failed", "reason": "no summary.json"}
    status = summary.get("status")
    if status != "finished":
        return {"status": status, "reason": summary.get("reason") or status}
    segment = summary["segments"]["by_segment"][-1]
    settled = bool(segment.get("settled"))
    prefix = "" if settled else "final_"
    width = segment.get(f"{prefix}band_width")
    out: dict[str, Any] = {
        "status": "finished",
        "settled": settled,
        "strain": segment.get("final_strain"),
        "dilation": float(segment[f"{prefix}dilation"]),
        "s_over_p": float(segment[f"{prefix}stress"]),
        "band_width": float("nan") if width is None else float(width),
        "chi": float(summary["final"]["mean_chi"]),
    }
    import netCDF4

    with netCDF4.Dataset(str(directory / "fields.nc")) as fields:
        v = np.ma.filled(fields.variables["v"][-1, :].astype(float), np.nan)
    out["v_over_v0"] = float(np.mean(v))
    return out


class LayerModel(Model):
    """Predictions of steady runs of the layer (see the module docstring)."""

    kind = "layer"

    def __init__(
        self,
        spec: FitSpec,
        out_dir: Path,
        *,
        workers: int = 1,
        scheduler: str | None = None,
        reporter: SweepReporter | None = None,
    ):
        super().__init__(spec)
        self.out_dir = Path(out_dir)
        self.workers = workers
        self.scheduler = scheduler
        self.reporter = reporter
        self.index: dict[str, dict[str, Any]] = self._read_index()
        self.calls = 0
        #: runs this fit started (new or resumed), and points it read from finished runs
        self.started = 0
        self.reused = 0
        self.sweeps = 0
        self.unsettled: set[str] = set()
        self._observed: dict[str, dict[str, Any]] = {}
        self.factors = [unit_factor(d, native_mm=False) for d in spec.datasets]

    def _read_index(self) -> dict[str, dict[str, Any]]:
        path = self.out_dir / RUNS_INDEX
        if not path.is_file():
            return {}
        try:
            data = read_json(path)
        except CorruptFile as exc:
            raise InputError(f"{exc}: cannot tell which runs are done; use --force", source=str(self.out_dir)) from None
        return dict(data.get("runs", {})) if isinstance(data, dict) else {}

    def _write_index(self) -> None:
        atomic_write_json(self.out_dir / RUNS_INDEX, {"written_by": "shearband", "runs": self.index}, follow=False)

    def point_case(self, v: Sequence[float] | np.ndarray, d: DataSet, row: int) -> Case:
        key = "loading.omega" if d.table.control == "omega" else "loading.q"
        changes: dict[str, Any] = {**self.changes(v, d), key: float(d.table.x[row]), "numerics.stop_when_steady": True}
        return d.case.updated(changes)

    def _label_values(self, case: Case, d: DataSet, v: Sequence[float] | np.ndarray, row: int) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for key, given in d.changes.items():
            section, _, name = key.partition(".")
            values[key] = case.raw.get(section, {}).get(name, given)
        values.update(self.changes(v, d))
        values["loading.omega" if d.table.control == "omega" else "loading.q"] = float(d.table.x[row])
        return values

    def _run(self, wanted: dict[str, tuple[Case, dict[str, Any]]]) -> None:
        """Run the points of ``wanted`` (fingerprint -> case, label values) as one sweep."""
        self.calls += 1
        keys: list[str] = []
        for _, values in wanted.values():
            keys.extend(k for k in values if k not in keys)
        prints = sorted(wanted)
        digest = hashlib.sha256("".join(prints).encode()).hexdigest()[:10]
        name = f"e{self.calls:04d}-{digest}"
        points = []
        for i, fp in enumerate(prints):
            case, values = wanted[fp]
            label = ",".join(f"{k}={label_value(values[k])}" for k in keys if k in values)
            points.append(
                SweepPoint(index=i, label=label, values={k: values[k] for k in keys if k in values}, case=case)
            )
        plan = SweepPlan(source=self.spec.source, keys=tuple(keys), points=tuple(points))
        directory = self.out_dir / RUNS_DIR / name
        resume = directory.is_dir()
        (self.out_dir / RUNS_DIR).mkdir(exist_ok=True)
        result = run_sweep(
            plan, directory, resume=resume, workers=self.workers, scheduler=self.scheduler, reporter=self.reporter
        )
        self.sweeps += 1
        self.started += len(points)
        for fp, outcome in zip(prints, result.points):
            if outcome.status == "finished" or (outcome.status == "stopped" and not outcome.resumable):
                self.index[fp] = {
                    "directory": str(outcome.directory.relative_to(self.out_dir)),
                    "status": outcome.status,
                    "label": outcome.label,
                }
        self._write_index()
        if result.signal is not None:
            raise Interrupted(result.signal)

    def _observe(self, fp: str) -> dict[str, Any]:
        found = self._observed.get(fp)
        if found is None:
            entry = self.index[fp]
            found = layer_observables(self.out_dir / entry["directory"])
            found["directory"] = entry["directory"]
            self._observed[fp] = found
        return found

    def predict(self, V: np.ndarray) -> np.ndarray:
        V = np.atleast_2d(np.asarray(V, dtype=float))
        self.evaluations += len(V)
        plan: list[list[str | None]] = []
        wanted: dict[str, tuple[Case, dict[str, Any]]] = {}
        requested = 0
        for v in V:
            prints: list[str | None] = []
            for d in self.datasets:
                for row in range(len(d.table)):
                    try:
                        case = self.point_case(v, d, row)
                    except InputError as err:
                        self.fail(f"parameters outside their ranges ({err.key}: {err.message})")
                        prints.append(None)
                        continue
                    fp = case.fingerprint()
                    prints.append(fp)
                    requested += 1
                    if fp not in self.index and fp not in wanted:
                        wanted[fp] = (case, self._label_values(case, d, v, row))
            plan.append(prints)
        if wanted:
            self._run(wanted)
        self.reused += requested - len(wanted)
        out = np.full((len(V), self.rows), np.nan)
        for m, prints in enumerate(plan):
            row_values = np.full(self.rows, np.nan)
            for j, key in enumerate(prints):
                if key is None or key not in self.index:
                    continue
                observed = self._observe(key)
                if observed["status"] != "finished":
                    self.fail(f"a run {observed['status']}: {observed.get('reason')} ({observed['directory']})")
                    continue
                if not observed["settled"]:
                    self.unsettled.add(observed["directory"])
                row_values[j] = self._native(j, observed)
            for i, d in enumerate(self.datasets):
                part = row_values[self.offsets[i] : self.offsets[i + 1]]
                if not np.all(np.isfinite(part)):
                    if d.table.observable == "band_width":
                        self.fail(f"no band in a run of data set {d.name}")
                    row_values[:] = np.nan
                    break
                row_values[self.offsets[i] : self.offsets[i + 1]] = relative(part, d)
            out[m] = row_values
        return out

    def _native(self, j: int, observed: dict[str, Any]) -> float:
        i = int(np.searchsorted(self.offsets, j, side="right") - 1)
        d = self.datasets[i]
        name = d.table.observable
        if name == "thickness_change":
            return self.factors[i] * observed["dilation"]
        if name == "band_width":
            return self.factors[i] * observed["band_width"]
        return float(observed[name])

    def directories(self, v: Sequence[float] | np.ndarray) -> list[str | None]:
        """The run directory of each row at parameter values ``v`` (relative to the fit's directory)."""
        out: list[str | None] = []
        for d in self.datasets:
            for row in range(len(d.table)):
                fp = self.point_case(v, d, row).fingerprint()
                out.append(self.index.get(fp, {}).get("directory"))
        return out

    def counters(self) -> dict[str, Any]:
        return {
            "evaluations": self.evaluations,
            "runs_started": self.started,
            "points_reused": self.reused,
            "sweeps": self.sweeps,
            "runs_in_index": len(self.index),
        }
