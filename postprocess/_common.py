"""What the study and figure scripts share: reading a run or a sweep from its files, and the figures' look.

The scripts run as ``python postprocess/NAME.py``; Python puts the script's
folder first on ``sys.path``, so ``import _common`` finds this module.  It
reads only what a run or a sweep wrote (``docs/data.md``): ``fields.nc`` and
``sweep.nc`` through xarray, ``summary.json`` and ``points.json`` as JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

#: the files of a run and a sweep (``docs/data.md``)
FIELDS, SUMMARY, POINTS, SWEEP_NC = "fields.nc", "summary.json", "points.json", "sweep.nc"


def open_dataset(path: Path) -> Any:
    """``xarray.open_dataset(path)``, loaded into memory and the file closed."""
    import xarray as xr

    with xr.open_dataset(path) as ds:
        return ds.load()


@dataclass
class Run:
    """One run directory: its ``summary.json`` and, read when first asked for, its ``fields.nc``."""

    path: Path
    values: dict[str, Any] = field(default_factory=dict)

    @cached_property
    def summary(self) -> dict[str, Any]:
        return json.loads((self.path / SUMMARY).read_text())

    @cached_property
    def dataset(self) -> Any:
        """``fields.nc`` as an ``xarray.Dataset``: the fields over (frame, y), one scalar per frame."""
        return open_dataset(self.path / FIELDS)

    @property
    def frames(self) -> str:
        """The name of the frame dimension of ``fields.nc``."""
        return str(self.dataset["chi"].dims[0])

    @cached_property
    def history(self) -> dict[str, np.ndarray]:
        """Every per-frame variable of ``fields.nc`` (the columns of ``history.csv``), as arrays."""
        ds = self.dataset
        return {str(k): np.asarray(v.values) for k, v in ds.variables.items() if v.dims == (self.frames,)}

    @property
    def y(self) -> np.ndarray:
        return np.asarray(self.dataset["y"].values, dtype=float)

    def field(self, name: str) -> np.ndarray:
        """A cell field at every frame, shape (frames, cells)."""
        return np.asarray(self.dataset[name].values, dtype=float)

    @property
    def band(self) -> dict[str, Any]:
        """The band's life, found on every accepted step (``summary.json["band"]``)."""
        return dict(self.summary.get("band") or {})

    @property
    def case(self) -> dict[str, Any]:
        return dict(self.summary["case"])

    @property
    def q_b(self) -> float:
        return float(self.summary["q_b"])

    @property
    def length(self) -> float:
        return float(self.case["layer"]["width"])

    @property
    def material(self) -> str:
        return str(self.case["material"]["preset"])

    @property
    def tapping(self) -> str:
        return str(self.case["tapping"]["preset"])

    @property
    def chi_initial(self) -> float:
        return float(self.case["initial"]["chi"])

    @property
    def final_strain(self) -> float:
        return float(self.history["strain"][-1])

    @property
    def status(self) -> str:
        return str(self.summary.get("status", "?"))

    def frame_at(self, strain: float) -> int | None:
        """The index of the frame at ``strain`` (None if the run has no frame there)."""
        strains = self.history["strain"]
        k = int(np.argmin(np.abs(strains - strain)))
        return k if abs(strains[k] - strain) <= 1e-9 * max(strain, 1e-12) else None

    def at_strain(self, key: str, strain: float) -> float:
        """``key`` at the frame at ``strain`` (NaN if the run has no frame there)."""
        k = self.frame_at(strain)
        return math.nan if k is None else float(self.history[key][k])

    def label(self, *keys: str) -> str:
        """A key entry, e.g. ``q_b = 0.001, tapping on``."""
        names = {"q_b": f"q_b = {self.q_b:.3g}", "tapping": f"tapping {self.tapping}"}
        names["chi_i"] = f"chi_i = {self.chi_initial:.3g}"
        return ", ".join(names[k] for k in keys)


def band_only(history: dict[str, np.ndarray], key: str = "band_width") -> np.ndarray:
    """``history[key]`` with NaN at the frames without a band, so that a line has gaps there."""
    values = np.asarray(history[key], dtype=float).copy()
    values[~np.asarray(history["band"]).astype(bool)] = np.nan
    return values


@dataclass(frozen=True)
class Point:
    """One point of a sweep, as ``points.json`` lists it."""

    directory: Path
    label: str
    values: dict[str, Any]


def sweep_points(directory: Path) -> tuple[list[Point], dict[str, Any]]:
    """The points of a sweep directory (``points.json``) and the file's other fields."""
    directory = Path(directory)
    index = directory / POINTS
    try:
        data = json.loads(index.read_text())
        points = [Point(directory / p["directory"], str(p["label"]), dict(p["values"])) for p in data["points"]]
    except FileNotFoundError:
        raise SystemExit(f"{directory}: no {POINTS} (give a sweep directory, or a run directory)") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"{index}: not a sweep's points file ({exc})") from None
    root = directory.resolve()
    for p in points:
        if p.directory.resolve().parent != root:
            raise SystemExit(f"{index}: point directory {p.directory.name!r} is not inside the sweep")
    return points, data


def load_sweep(directory: Path) -> list[Run]:
    """Every point of a sweep that has a ``summary.json``, in the points' order."""
    runs = [Run(p.directory, p.values) for p in sweep_points(directory)[0] if (p.directory / SUMMARY).is_file()]
    if not runs:
        raise SystemExit(f"{directory}: no point with a {SUMMARY}")
    return runs


def runs_of(paths: list[Path]) -> list[Run]:
    """Run directories as given, sweep directories as their points."""
    runs: list[Run] = []
    for path in paths:
        runs.extend([Run(path)] if (path / SUMMARY).is_file() else load_sweep(path))
    return runs


def sweep_table(directory: Path) -> Any:
    """``sweep.nc`` without its profiles as a ``pandas.DataFrame``: one row per point and extract strain."""
    ds = open_dataset(Path(directory) / SWEEP_NC)
    profiles = [k for k, v in ds.data_vars.items() if "y" in v.dims]
    return ds.drop_vars(profiles).to_dataframe().reset_index()


def parse_point(text: str) -> dict[str, Any]:
    """``"tapping.preset=off,loading.q=0.001"`` as swept values (numbers as floats)."""
    values: dict[str, Any] = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        if not sep or not key:
            raise SystemExit(f"--point {text!r}: expected KEY=VALUE[,KEY=VALUE], e.g. tapping.preset=off")
        try:
            values[key] = float(value)
        except ValueError:
            values[key] = value
    return values


def run_directory(path: Path, point: str | None = None) -> Path:
    """``path`` itself (a run directory), or the one point of the sweep ``path`` whose values match ``point``."""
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

    found = [p.directory for p in sweep_points(path)[0] if all(same(p.values.get(k), v) for k, v in wanted.items())]
    if len(found) != 1:
        raise SystemExit(f"{path / POINTS}: {len(found)} points have {point} (expected exactly one)")
    return found[0]


# -- figures ---------------------------------------------------------------------------------------

FORMATS = ("png", "pdf", "svg")
DPI = 150
#: printed widths (inches) the figures are sized for, so that their fonts are read at their point size
SINGLE_COLUMN, DOUBLE_COLUMN = 3.4, 7.0
#: 9 pt text, 8 pt ticks and keys at the printed size, a light grid, keys outside the axes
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


def setup_matplotlib() -> Any:
    """``matplotlib.pyplot`` on the file-only Agg backend, with :data:`PAPER_STYLE`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(PAPER_STYLE)
    return plt


def add_format_argument(parser: Any) -> None:
    """``--format png|pdf|svg``."""
    parser.add_argument("--format", choices=FORMATS, default="png", help=f"figure format (png at {DPI} dpi)")


def save_figure(fig: Any, path_stem: Path | str, fmt: str = "png", quiet: bool = False) -> Path:
    """Save ``fig`` as ``path_stem.fmt`` (tight box, no dates in pdf/svg) and print the path."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    path = Path(f"{path_stem}.{fmt}")
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    fig.savefig(path, dpi=DPI, bbox_inches="tight", pad_inches=0.03, metadata=metadata)
    if not quiet:
        print(f"wrote {path}")
    return path


def legend_outside(ax: Any, where: str = "right", **kwargs: Any) -> Any:
    """A key beside the axes (``right``) or below them (``below``), never over the data."""
    if where == "below":
        return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), **kwargs)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)


def ticks_at(axis: Any, values: Any) -> list[str]:
    """Major ticks of a log ``axis`` at ``values`` only, in plain numbers, without minor labels."""
    from matplotlib.ticker import NullFormatter

    values = sorted({float(v) for v in values})
    labels = [f"{v:g}" if abs(v) < 1e5 else f"{v:.0e}" for v in values]
    axis.set_ticks(values, labels)
    axis.set_minor_formatter(NullFormatter())
    return labels


def nice_log_ticks(axis: Any) -> list[str]:
    """:func:`ticks_at` the 1-2-3-5 values inside the (drawn) limits of a log ``axis``."""
    low, high = sorted(axis.get_view_interval())
    candidates = [m * 10.0**e for e in range(-4, 3) for m in (1, 2, 3, 5)]
    return ticks_at(axis, [t for t in candidates if low <= t <= high])
