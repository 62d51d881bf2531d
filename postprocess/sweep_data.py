"""Reading finished runs for the band figures: only the files a run or sweep wrote.

A *run directory* holds ``summary.json``, ``history.csv`` and
``fields.pvd`` + ``frames/``; a *sweep directory* holds one run directory per
point and ``points.json`` (the swept values of each point; without it the
values are read from the directory names ``key=value,key=value``).

The run-level band events come from ``summary.json["band"]`` (every
accepted step); a run written before that section existed gets them from
its frames instead (the same event logic on the history rows, marked
``"from": "frames"``).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shearband.io.history import read_history
from shearband.physics.observables import band_margin
from shearband.physics.params import Parameters, make_parameters
from shearband.run.band import BandEvents, Sample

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
    for strain, stress, contrast, width, qmax in zip(history["strain"], history["stress"],
                                                     history["band_contrast"], history["band_width"],
                                                     history["band_rate"]):
        margin = band_margin(1.0 / contrast, 1.0) if qmax > 0.0 else -1.0
        events.add(Sample(float(strain), float(stress), margin, float(width)))
    report = events.report(length)
    report["from"] = "frames"
    return report


def load_run(path: Path, values: dict[str, Any] | None = None) -> Run:
    path = Path(path)
    summary = json.loads((path / "summary.json").read_text())
    history = read_history(path / "history.csv")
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


def load_sweep(directory: Path) -> list[Run]:
    """Every point of a sweep directory that has a summary.json."""
    directory = Path(directory)
    index = directory / "points.json"
    if index.is_file():
        points = json.loads(index.read_text())["points"]
        pairs = [(directory / p["directory"], p["values"]) for p in points]
    else:
        pairs = [(p, _values_from_name(p.name)) for p in sorted(directory.iterdir()) if p.is_dir()]
    runs = [load_run(p, v) for p, v in pairs if (p / "summary.json").is_file()]
    if not runs:
        raise SystemExit(f"{directory}: no run directories with a summary.json")
    return runs


def read_frames(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(strains, y_centres, fields)`` of a run's frames; ``fields[name]`` is (frames, cells)."""
    import xml.etree.ElementTree as ET

    import meshio

    path = Path(path)
    files = [d.get("file") for d in ET.parse(path / "fields.pvd").getroot().iter("DataSet")]
    strains, fields = [], {}
    y = None
    for name in files:
        mesh = meshio.read(path / name)
        strains.append(float(np.asarray(mesh.field_data["strain"]).ravel()[0]))
        if y is None:
            faces = mesh.points[:, 1]
            y = 0.5 * (faces[1:] + faces[:-1])
        for key, blocks in mesh.cell_data.items():
            fields.setdefault(key, []).append(np.asarray(blocks[0], dtype=float))
    return np.array(strains), y, {k: np.array(v) for k, v in fields.items()}


def theory_or_nan(values: np.ndarray) -> np.ndarray:
    """A history theory column with NO_THEORY turned into NaN (for plotting)."""
    values = np.asarray(values, dtype=float)
    return np.where(values == NO_THEORY, np.nan, values)


def setup_matplotlib():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.grid": True, "grid.alpha": 0.3, "legend.fontsize": 8})
    return plt
