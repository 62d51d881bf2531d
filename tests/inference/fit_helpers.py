"""Fit files and data made by the model itself, for the inference tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from shearband.inference.spec import FitSpec, load_fit
from shearband.inference.synthetic import synthesize, write_csv

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "cases" / "fits" / "rheometer_scene.toml"
#: 20 rates across the experiment's omega range (the rheometer study's 0.01 .. 100 rad/s).
OMEGA = np.geomspace(0.01, 100.0, 20)
TABLE_I = {
    "material.xi0": 1.2,
    "material.beta": 20.0,
    "material.eps_a": 0.1,
    "material.eps1": 0.3,
    "material.s0": 0.4,
    "tapping.theta": 0.18,
    "tapping.rho": 5e-4,
}


def toml_value(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f'"{k}" = {toml_value(v)}' for k, v in value.items()) + " }"
    return repr(value)


def write_fit(
    directory: Path,
    datasets: Sequence[Mapping],
    parameters: Mapping[str, Mapping],
    *,
    model: str = "homogeneous",
    case: Path = SCENE,
    method: Mapping | None = None,
    extra_model: Mapping | None = None,
) -> Path:
    """A fit file: ``datasets`` are [[data]] tables (their files written as placeholders if absent)."""
    directory.mkdir(parents=True, exist_ok=True)
    lines = ["[model]", f'kind = "{model}"', f'case = "{case}"']
    lines += [f"{k} = {toml_value(v)}" for k, v in (extra_model or {}).items()]
    for d in datasets:
        d = dict(d)
        x = d.pop("x", OMEGA)
        observable, unit = d.get("observable", "thickness_change"), d.pop("unit", "mm")
        if not (directory / d["file"]).exists():
            write_csv(directory / d["file"], "omega", x, observable, unit, np.zeros(len(x)), np.ones(len(x)))
        lines += ["", "[[data]]", *(f"{k} = {toml_value(v)}" for k, v in d.items())]
    lines += ["", "[parameters]"]
    lines += [f'"{k}" = {toml_value(v)}' for k, v in parameters.items()]
    if method:
        lines += ["", "[method]", *(f"{k} = {toml_value(v)}" for k, v in method.items())]
    path = directory / "fit.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def fill_with_model(
    spec: FitSpec, truth: Mapping[str, float], seed: int, fraction: float = 0.01, exact=None
) -> FitSpec:
    """Overwrite the spec's data files with the model at ``truth`` plus noise; the reloaded spec."""
    data = synthesize(spec, truth, fraction, np.random.default_rng(seed), exact=exact)
    for d, (y, sigma) in zip(spec.datasets, data):
        write_csv(d.table.path, d.table.control, d.table.x, d.table.observable, d.table.unit, y, sigma)
    return load_fit(spec.source)


def tapping_sets(material: str, observable: str = "thickness_change", unit: str = "mm") -> list[dict]:
    """Tapping off and on, each relative to its lowest rate (as the rheometer reads)."""
    return [
        {
            "file": f"{observable}_{t}.csv",
            "name": f"{observable}_{t}" if observable != "thickness_change" else t,
            "observable": observable,
            "unit": unit,
            "relative_to": "lowest" if observable == "thickness_change" else "none",
            "set": {"material.preset": material, "tapping.preset": t},
        }
        for t in ("off", "on")
    ]
