"""What the postprocessing scripts share: the benchmark scene, the refinement study, reading runs, figures.

The scripts are run as ``python postprocess/NAME.py``: Python puts the
script's own folder first on ``sys.path``, so ``import _common`` finds this
module with no path edits.  It imports the installed package alone, never
another script (the leading underscore marks it as no script: it has no
command line).

* **The benchmark scene**, ``cases/benchmark_scene.toml`` (sand, no tapping,
  L = 50, elastic loading mu = 100, q_b = 1e-3, chi = 0.08 with a Gaussian
  seed 0.02 of width 2 at y = 25, the default numerics): :func:`benchmark_case`
  loads it with a benchmark's own cells, strain, numerics and frame spacing
  as ``--set`` overrides; :func:`run_native` runs it in this process and
  measures the participation width :func:`participation_width` of every frame.
  :func:`timed_run` (and :class:`LastState`) time any in-memory run and keep
  its final solver state.
* **The refinement study** on the README's localizing sand case
  (``cases/sand_localizing.toml``): :func:`study_case` and :func:`measure_study`.
* **Reading finished runs** for the band figures, from the files a run or
  sweep wrote: :func:`load_run`, :func:`load_sweep`, :func:`read_frames`.
  A *run directory* holds ``summary.json``, ``history.csv`` and
  ``fields.pvd`` + ``frames/``; a *sweep directory* holds one run directory
  per point and ``points.json`` (the swept values of each point; without it
  the values are read from the directory names ``key=value,key=value``).
  The run-level band events come from ``summary.json["band"]`` (every
  accepted step); a run written before that section existed gets them from
  its frames instead (the same event logic on the history rows, marked
  ``"from": "frames"``).
  :func:`band_width_or_nan` reads a history's band width with "no band"
  as NaN under either convention (a boolean ``band`` column and an empty
  ``band_width``, or the older ``band_width = L`` / ``0``), so figures draw
  gaps where no band exists.
* **Figures**: :func:`setup_matplotlib`, the one place the backend is chosen
  and the figures' look (fonts readable at the printed size);
  :func:`add_format_argument` and :func:`save_figure`, the ``--format
  png|pdf|svg`` every figure script offers.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shearband.case.validation import Case, load_case
from shearband.io.history import read_history
from shearband.io.layout import HISTORY, PVD, SUMMARY, SWEEP_POINTS

try:  # the one reader of where a sweep's points are; older installs have only points.json's field
    from shearband.io.layout import read_sweep_points
except ImportError:  # pragma: no cover - depends on the installed package
    read_sweep_points = None  # type: ignore[assignment]
from shearband.physics.observables import band_margin
from shearband.physics.params import Parameters, make_parameters
from shearband.run.band import BandEvents, Sample
from shearband.run.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"

# -- the benchmark scene ---------------------------------------------------------------------------

BENCHMARK_CASE = CASES / "benchmark_scene.toml"
#: time-converged W of the benchmark scene (native rodas4p at a very tight rtol), measured earlier on
#: N = 3200 and N = 200: ``CONVERGED_W[cells][strain]``, printed and compared with by the benchmarks
CONVERGED_W: dict[int, dict[float, float]] = {
    3200: {0.5: 12.849, 1.0: 25.59},
    200: {0.1: 6.136, 0.2: 8.594, 0.5: 13.089},
}


def scene_overrides(
    cells: int, strain: float, numerics: dict[str, object] | None = None, every: float | None = None
) -> list[str]:
    """The ``--set`` strings that turn the benchmark case into one benchmark's run."""
    sets = [f"layer.cells={cells}", f"loading.strain={strain!r}"]
    if every is not None:
        sets.append(f"output.every={every!r}")
    sets += [f"numerics.{key}={json.dumps(value)}" for key, value in (numerics or {}).items()]
    return sets


def benchmark_case(
    cells: int, strain: float, numerics: dict[str, object] | None = None, every: float | None = None
) -> Case:
    """The benchmark scene on ``cells`` cells to ``strain``; ``numerics`` changes the default numerics."""
    return load_case(BENCHMARK_CASE, scene_overrides(cells, strain, numerics, every))


class LastState:
    """An ``on_step`` callback of ``Simulation.run_in_memory`` that keeps the last accepted step's state.

    The run calls it after every accepted step with the state it advances,
    so once the run has returned (or been abandoned from ``then``, which is
    called next) :attr:`state` holds its time ``t`` and its counters
    (``state.stats()``: steps, rejected steps, Newton iterations or sweeps).
    """

    def __init__(self, then: Callable[[Any], None] | None = None) -> None:
        self.state: Any = None
        self.then = then

    def __call__(self, state: Any) -> None:
        self.state = state
        if self.then is not None:
            self.then(state)


def timed_run(sim: Simulation) -> tuple[list[Any], Any, float]:
    """Run ``sim`` in memory: its frames, the state after its last step, and the wall time."""
    last = LastState()
    start = time.perf_counter()
    frames = sim.run_in_memory(last)
    return frames, last.state, time.perf_counter() - start


def participation_width(q: np.ndarray, dy: float) -> float:
    """``W = (sum |q| dy)^2 / sum q^2 dy``: the width of the flowing region."""
    aq = np.abs(q)
    return float((aq.sum() * dy) ** 2 / max(float((aq**2).sum()) * dy, 1e-300))


def run_native(
    cells: int,
    strain: float,
    numerics: dict[str, object] | None = None,
    adjust: Callable[[Simulation], None] | None = None,
) -> dict[str, Any]:
    """Run the scene in this process; W per frame (participation and the ``band_width`` observable).

    W is computed here from each frame's q, so a change of the ``band_width``
    observable does not move the benchmarks' numbers.  ``adjust`` may change
    the simulation (its integrator) before it runs.
    """
    sim = Simulation(benchmark_case(cells, strain, numerics))
    if adjust is not None:
        adjust(sim)
    frames, state, wall = timed_run(sim)
    dy = sim.case.layer.width / cells
    return {
        "wall_time": wall,
        **state.stats(),
        "strain": [round(f.strain, 6) for f in frames],
        "W": [participation_width(f.fields["q"], dy) for f in frames],
        "band_width": [float(f.observables.get("band_width", np.nan)) for f in frames],
    }


def at(run: dict[str, Any], strain: float, key: str = "W") -> float:
    """``run[key]`` at the frame nearest ``strain``."""
    k = int(np.argmin(np.abs(np.array(run["strain"]) - strain)))
    return float(run[key][k])


def slope(cells: list[int], values: list[float]) -> float:
    """Least-squares slope of log(value) against log(N)."""
    if len(cells) < 2:
        return float("nan")
    return float(np.polyfit(np.log(cells), np.log(values), 1)[0])


# -- the refinement study --------------------------------------------------------------------------

#: the README's default case: angular sand, a compact layer with a weak spot
LOCALIZING_CASE = CASES / "sand_localizing.toml"
#: nominal strains at which band width, band chi and stress are compared (the band's life)
STUDY_STRAINS = (0.01, 0.02, 0.05)


@dataclass
class Measured:
    """One run of the study: its grid and tolerance, cost, and the band at :data:`STUDY_STRAINS`."""

    cells: int
    rtol: float
    wall_time: float
    steps: int
    band_width: np.ndarray
    band_chi: np.ndarray
    stress: np.ndarray


def study_case(changes: dict[str, object], strains: tuple[float, ...] = STUDY_STRAINS) -> Case:
    """The localizing case with ``changes``, saving frames exactly at ``strains``."""
    base = load_case(LOCALIZING_CASE)
    every = np.gcd.reduce(np.round(np.array(strains) * 1e6).astype(int)) / 1e6
    return base.updated({"loading.strain": max(strains), "output.every": float(every), **changes})


def measure_study(case: Case, strains: tuple[float, ...] = STUDY_STRAINS, repeats: int = 1) -> Measured:
    """Run ``case`` (best wall time of ``repeats``) and pick the frames at ``strains``."""
    best = np.inf
    for _ in range(repeats):
        frames, state, wall = timed_run(Simulation(case))
        best = min(best, wall)
    picked = [min(frames, key=lambda f: abs(f.strain - e)) for e in strains]
    return Measured(
        cells=case.layer.cells,
        rtol=case.numerics.rtol,
        wall_time=best,
        steps=state.steps,
        band_width=np.array([f.observables["band_width"] for f in picked]),
        band_chi=np.array([f.observables["band_chi"] for f in picked]),
        stress=np.array([f.stress for f in picked]),
    )


# -- reading finished runs -------------------------------------------------------------------------

#: theory columns of history.csv hold this when the theory has no value
NO_THEORY = 0.0


@dataclass
class Run:
    """One finished (or stopped) run, read from its directory."""

    path: Path
    values: dict[str, Any]
    summary: dict[str, Any]
    history: dict[str, np.ndarray]
    params: Parameters
    band: dict[str, Any] = field(default_factory=dict)

    @property
    def q_b(self) -> float:
        return float(self.summary["q_b"])

    @property
    def length(self) -> float:
        return float(self.summary["case"]["layer"]["width"])

    @property
    def tapping(self) -> str:
        return str(self.summary["case"]["tapping"]["preset"])

    @property
    def chi_initial(self) -> float:
        return float(self.summary["case"]["initial"]["chi"])

    @property
    def final_strain(self) -> float:
        return float(self.history["strain"][-1])

    @property
    def status(self) -> str:
        return str(self.summary.get("status", "?"))

    def at_strain(self, key: str, strain: float) -> float:
        """``key`` of the history row at ``strain`` (NaN if the run has no frame there)."""
        k = int(np.argmin(np.abs(self.history["strain"] - strain)))
        if abs(self.history["strain"][k] - strain) > 1e-9 * max(strain, 1e-12):
            return math.nan
        return float(self.history[key][k])

    def label(self, *keys: str) -> str:
        """A legend entry, e.g. ``q_b = 1e-3, tapping on``."""
        parts = []
        for key in keys:
            if key == "q_b":
                parts.append(f"q_b = {self.q_b:.3g}")
            elif key == "tapping":
                parts.append(f"tapping {self.tapping}")
            elif key == "chi_i":
                parts.append(f"chi_i = {self.chi_initial:.3g}")
        return ", ".join(parts)


def params_of(summary: dict[str, Any]) -> Parameters:
    """The run's parameters, from the resolved case in its summary."""
    case = summary["case"]
    material, tapping = case["material"], case["tapping"]
    values = {k: v for k, v in material.items() if k not in ("preset", "misalignment")}
    values |= {k: tapping[k] for k in ("rho", "theta") if k in tapping}
    p = make_parameters(material["preset"], tapping["preset"], values)
    if "misalignment" in material:
        p = p.with_values(misalignment=bool(material["misalignment"]))
    return p


def events_from_frames(history: dict[str, np.ndarray], length: float) -> dict[str, Any]:
    """The band events of ``run.band`` from the frames alone (coarser than every step)."""
    events = BandEvents()
    for strain, stress, contrast, width, qmax in zip(
        history["strain"], history["stress"], history["band_contrast"], history["band_width"], history["band_rate"]
    ):
        margin = band_margin(1.0 / contrast, 1.0) if qmax > 0.0 else -1.0
        events.add(Sample(float(strain), float(stress), margin, float(width)))
    report = events.report(length)
    report["from"] = "frames"
    return report


def load_run(path: Path, values: dict[str, Any] | None = None) -> Run:
    """The run in directory ``path`` (``values``: its swept values, if a sweep point)."""
    path = Path(path)
    summary = json.loads((path / SUMMARY).read_text())
    history = read_history(path / HISTORY)
    run = Run(path, dict(values or {}), summary, history, params_of(summary))
    band = summary.get("band")
    run.band = band if isinstance(band, dict) else events_from_frames(history, run.length)
    return run


def _values_from_name(name: str) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for part in name.split(","):
        if "=" in part:
            key, text = part.split("=", 1)
            try:
                values[key] = float(text)
            except ValueError:
                values[key] = text
    return values


@dataclass(frozen=True)
class PointsIndex:
    """What a sweep's ``points.json`` says: its sweep file, extract strains, and (directory, label, values)."""

    source: str
    extract_strains: tuple[float, ...]
    points: tuple[tuple[str, str, dict[str, Any]], ...]


def sweep_points_index(directory: Path) -> PointsIndex | None:
    """``points.json`` of a sweep directory (None if absent), through ``read_sweep_points`` where it exists."""
    directory = Path(directory)
    if read_sweep_points is not None:
        try:
            points = read_sweep_points(directory)
        except ValueError as exc:  # CorruptFile: one line naming the file
            raise SystemExit(str(exc)) from None
        if points is None:
            return None
        return PointsIndex(
            points.source,
            tuple(points.extract_strains),
            tuple((p.directory, p.label, dict(p.values)) for p in points.points),
        )
    index = directory / SWEEP_POINTS  # pragma: no cover - an install without read_sweep_points
    if not index.is_file():
        return None
    data = json.loads(index.read_text())
    return PointsIndex(
        str(data.get("source", "")),
        tuple(float(e) for e in data.get("extract_strains", ())),
        tuple((p["directory"], str(p.get("label", p["directory"])), dict(p.get("values", {}))) for p in data["points"]),
    )


def sweep_point_directories(directory: Path) -> list[tuple[Path, dict[str, Any]]]:
    """``(run directory, swept values)`` of every point of a sweep directory, in the points' order.

    Where the points are is read from ``points.json`` (:func:`sweep_points_index`,
    through :func:`shearband.io.layout.read_sweep_points`: its ``directory``
    field, whether a point is named ``p003_q-1e-3_tapping-off`` or, in older
    sweeps, ``loading.q=0.001,tapping.preset=off``), never rebuilt from the
    values.  Without ``points.json`` (a sweep written before it existed) the
    values are parsed from the directory names ``key=value,key=value``.
    """
    directory = Path(directory)
    index = sweep_points_index(directory)
    if index is not None:
        return [(directory / name, values) for name, _, values in index.points]
    return [(p, _values_from_name(p.name)) for p in sorted(directory.iterdir()) if p.is_dir()]


def parse_point(text: str) -> dict[str, Any]:
    """``"tapping.preset=off,loading.q=0.001"`` as swept values (numbers as floats)."""
    values = _values_from_name(text)
    if not values:
        raise SystemExit(f"--point {text!r}: expected KEY=VALUE[,KEY=VALUE], e.g. tapping.preset=off")
    return values


def run_directory(path: Path, point: str | None = None) -> Path:
    """A run directory: ``path`` itself, or the point ``point`` (``KEY=VALUE,...``) of the sweep ``path``.

    The point is found through ``points.json`` (:func:`sweep_point_directories`):
    its swept values must include every ``KEY=VALUE`` of ``point``, and only one may.
    """
    path = Path(path)
    if point is None:
        if not (path / SUMMARY).is_file():
            raise SystemExit(f"{path}: no {SUMMARY} (a run directory, or a sweep with --point KEY=VALUE)")
        return path
    wanted = parse_point(point)

    def same(a: Any, b: Any) -> bool:
        try:
            return math.isclose(float(a), float(b), rel_tol=1e-9)
        except (TypeError, ValueError):
            return str(a) == str(b)

    found = [
        p
        for p, values in sweep_point_directories(path)
        if all(k in values and same(values[k], v) for k, v in wanted.items())
    ]
    if len(found) != 1:
        raise SystemExit(f"{path / SWEEP_POINTS}: {len(found)} points have {point} (expected exactly one)")
    return found[0]


def load_sweep(directory: Path) -> list[Run]:
    """Every point of a sweep directory that has a summary.json (see :func:`sweep_point_directories`)."""
    directory = Path(directory)
    runs = [load_run(p, v) for p, v in sweep_point_directories(directory) if (p / SUMMARY).is_file()]
    if not runs:
        raise SystemExit(f"{directory}: no run directories with a summary.json")
    return runs


def read_frames(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(strains, y_centres, fields)`` of a run's frames; ``fields[name]`` is (frames, cells)."""
    import xml.etree.ElementTree as ET

    import meshio

    path = Path(path)
    files = [d.get("file") for d in ET.parse(path / PVD).getroot().iter("DataSet")]
    strains, fields = [], {}
    y = None
    for name in files:
        mesh = meshio.read(path / name)
        strains.append(float(np.asarray(mesh.field_data["strain"]).ravel()[0]))
        if y is None:  # cell centres, whether the layer is written as line cells or as a strip of quads
            y = mesh.points[mesh.cells[0].data, 1].mean(axis=1)
        for key, blocks in mesh.cell_data.items():
            fields.setdefault(key, []).append(np.asarray(blocks[0], dtype=float))
    return np.array(strains), y, {k: np.array(v) for k, v in fields.items()}


def band_mask(history: dict[str, np.ndarray], length: float) -> np.ndarray:
    """True at the history rows that have a band, under either convention of ``history.csv``.

    With a ``band`` column (boolean: ``1``/``0`` or ``true``/``false``) that
    column decides; without it (older runs) a row has no band where
    ``band_width`` is missing (NaN), ``0`` (nothing flows, frame 0) or ``L``
    (the whole layer flows), or where ``band_contrast`` is below 2.
    """
    width = np.asarray(history["band_width"], dtype=float)
    if "band" in history:
        flags = np.asarray(history["band"])
        if flags.dtype.kind in ("U", "S", "O"):
            flags = np.isin(np.char.lower(flags.astype(str)), ("1", "1.0", "true", "yes"))
        return flags.astype(bool) & np.isfinite(width)
    has = np.isfinite(width) & (width > 0.0) & (width < length * (1.0 - 1e-9))
    if "band_contrast" in history:
        has &= np.asarray(history["band_contrast"], dtype=float) >= 2.0
    return has


def band_width_or_nan(history: dict[str, np.ndarray], length: float, key: str = "band_width") -> np.ndarray:
    """``history[key]`` (default the band width) with NaN at the rows without a band (:func:`band_mask`).

    A line plotted through it has gaps where no band exists, not cliffs to
    ``W = L`` or ``0``.
    """
    values = np.asarray(history[key], dtype=float).copy()
    values[~band_mask(history, length)] = np.nan
    return values


def theory_or_nan(values: np.ndarray) -> np.ndarray:
    """A history theory column with NO_THEORY turned into NaN (for plotting)."""
    values = np.asarray(values, dtype=float)
    return np.where(values == NO_THEORY, np.nan, values)


# -- figures ---------------------------------------------------------------------------------------

#: file formats of ``--format``: a raster for screens and notes, two vector formats for papers
FORMATS = ("png", "pdf", "svg")
#: raster resolution of ``png`` figures: sharp at the printed width, small in the repository
DPI = 150
#: printed widths (inches) the figures are sized for, so that their fonts are read at their point size
SINGLE_COLUMN, DOUBLE_COLUMN = 3.4, 7.0
#: the figures' look: 9 pt text and 8 pt ticks and legends at the printed size, a light grid, no
#: legend box over the data (legends sit outside the axes, see :func:`legend_outside`)
PAPER_STYLE: dict[str, Any] = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.4,
    "lines.markersize": 4,
    "figure.dpi": 100,
    "savefig.dpi": DPI,
    "pdf.fonttype": 42,
    "svg.fonttype": "none",
}


def load_text(load: tuple[float, float, float] | None = None) -> str:
    """The 1, 5 and 15 minute load averages as ``"a b c"`` (now, without an argument)."""
    return " ".join(f"{x:.2f}" for x in (os.getloadavg() if load is None else load))


def write_table(path: Path, rows: list[dict[str, Any]], *comments: str) -> None:
    """``rows`` as a CSV file (the columns of the first row), then each comment as a ``# `` line."""
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        for comment in comments:
            fh.write(f"# {comment}\n")


def setup_matplotlib(style: bool = True):
    """``matplotlib.pyplot`` on the non-interactive Agg backend (files only, no display).

    ``style``: the figures' look, :data:`PAPER_STYLE` (fonts of 8-9 pt at the
    printed size, a light grid); ``False`` keeps
    matplotlib's defaults.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if style:
        plt.rcParams.update(PAPER_STYLE)
    return plt


def add_format_argument(parser: Any, default: str = "png") -> None:
    """Add ``--format png|pdf|svg`` (the figures' file format) to an ``argparse`` parser."""
    parser.add_argument(
        "--format",
        choices=FORMATS,
        default=default,
        help=f"figure file format (default {default}; png at {DPI} dpi, pdf and svg vector)",
    )


def figure_path(path_stem: Path | str, fmt: str) -> Path:
    """``path_stem`` + ``.fmt`` (a stem's own dots, as in ``tapping.preset=off``, are kept)."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return Path(f"{path_stem}.{fmt}")


def save_figure(fig: Any, path_stem: Path | str, fmt: str = "png", dpi: int = DPI, quiet: bool = False) -> Path:
    """Save ``fig`` as ``path_stem.fmt`` (creating its folder), print and return the path.

    Saved with a tight bounding box, so a legend placed outside the axes is
    kept; ``pdf`` and ``svg`` carry no creation date (the same figure gives
    the same file).
    """
    path = figure_path(path_stem, fmt)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.03, metadata=metadata)
    if not quiet:
        print(f"wrote {path}")
    return path


def legend_outside(ax: Any, where: str = "right", **kwargs: Any) -> Any:
    """A legend beside the axes (``right``) or below them (``below``), never over the data."""
    if where == "below":
        return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), **kwargs)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)


def ticks_at(axis: Any, values: Any) -> list[str]:
    """Major ticks of a (log) ``axis`` at ``values`` only, labelled in plain numbers, no minor labels.

    A log axis over 200 .. 12800 labels its minor ticks (2x10^2, 3x10^2, ...)
    and they collide; one labelled tick per measured value does not.  Returns
    the labels.
    """
    from matplotlib.ticker import NullFormatter

    values = sorted({float(v) for v in values})
    labels = [f"{v:g}" if abs(v) < 1e5 else f"{v:.0e}" for v in values]
    axis.set_ticks(values, labels)
    axis.set_minor_formatter(NullFormatter())
    return labels


def save_figure_as(fig: Any, path: Path | str, quiet: bool = False) -> Path:
    """:func:`save_figure` to ``path`` whose suffix (``.png``, ``.pdf``, ``.svg``) is the format."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    return save_figure(fig, path.parent / path.stem, fmt, quiet=quiet)


#: plain labels for log axes of widths, compactivities and strains (1-2-3-5 per decade)
NICE_TICKS = tuple(m * 10.0**e for e in range(-4, 3) for m in (1, 2, 3, 5))


def nice_log_ticks(axis: Any, candidates: tuple[float, ...] = NICE_TICKS) -> list[str]:
    """:func:`ticks_at` the ``candidates`` inside the (already drawn) data limits of a log ``axis``."""
    low, high = axis.get_view_interval()
    return ticks_at(axis, [t for t in candidates if min(low, high) <= t <= max(low, high)])
