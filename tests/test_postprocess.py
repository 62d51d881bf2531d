"""The postprocessing scripts: each answers ``--help`` without running, and they share one module.

Every ``postprocess/*.py`` but the shared ``_common.py`` is a script run as
``python postprocess/NAME.py``; the glob below picks up a new one.  The
scripts import the installed package and ``_common`` (found because Python
puts a script's own folder on its path), never edit ``sys.path``, choose the
matplotlib backend only through ``_common.setup_matplotlib``, and import
each other without a circle.  The benchmark scene is one case file,
``cases/benchmark_scene.toml``, loaded with each benchmark's overrides.
"""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from shearband.case.validation import case_from_dict, load_case

ROOT = Path(__file__).resolve().parent.parent
POSTPROCESS = ROOT / "postprocess"
COMMON = POSTPROCESS / "_common.py"
MODULES = sorted(POSTPROCESS.glob("*.py"))
SCRIPTS = [p for p in MODULES if not p.name.startswith("_")]
BENCHMARK_CASE = ROOT / "cases" / "benchmark_scene.toml"


def scene(cells: int, strain: float, numerics: dict | None = None, every: float = 0.1) -> dict:
    """The benchmark scene as the README's "Performance" section describes it."""
    data: dict[str, dict] = {
        "material": {"preset": "sand"},
        "tapping": {"preset": "off"},
        "layer": {"width": 50.0, "cells": cells},
        "loading": {"q": 1e-3, "mode": "elastic", "mu": 100.0, "s_initial": 0.0, "strain": strain},
        "initial": {"chi": 0.08, "perturbation": 0.02, "center": 25.0, "width": 2.0},
        "transport": {"c0": 1.0, "ell": 1.0},
        "output": {"every": every},
    }
    if numerics:
        data["numerics"] = dict(numerics)
    return data


def imported_names(path: Path) -> set[str]:
    """Top-level names of every module ``path`` imports (at any depth of its code)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.fixture(scope="module")
def common():
    """``postprocess/_common.py`` as a module, loaded from its file (no path edits)."""
    spec = importlib.util.spec_from_file_location("_common", COMMON)
    module = importlib.util.module_from_spec(spec)
    saved = sys.modules.get("_common")
    sys.modules["_common"] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        if saved is None:
            sys.modules.pop("_common", None)
        else:
            sys.modules["_common"] = saved


def test_scripts_are_found():
    """The glob sees the scripts (a wrong path would test nothing) and leaves the shared module out."""
    names = {p.stem for p in SCRIPTS}
    assert {"benchmark_speed", "benchmark_controller", "kymograph", "scipy_mol"} <= names
    assert "_common" not in names and COMMON.is_file()
    assert len(names) >= 17


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_help_prints_usage_and_runs_nothing(script, tmp_path):
    """``python postprocess/X.py --help`` exits 0 at once with its usage, and writes no file."""
    result = subprocess.run(
        [sys.executable, str(script), "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: {script.name}"), result.stdout[:200]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("path", MODULES, ids=[p.stem for p in MODULES])
def test_no_path_edits_and_one_backend_switch(path):
    """No module touches ``sys.path``; only ``_common.setup_matplotlib`` calls ``matplotlib.use``."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            assert (node.value.id, node.attr) != ("sys", "path"), f"{path.name}:{node.lineno} edits sys.path"
            if path != COMMON:
                assert (node.value.id, node.attr) != ("matplotlib", "use"), (
                    f"{path.name}:{node.lineno} switches the backend itself: use setup_matplotlib"
                )


def test_no_import_circle():
    """The imports among postprocess modules form no circle; ``_common`` imports no script."""
    local = {p.stem for p in MODULES}
    graph = {p.stem: imported_names(p) & local for p in MODULES}
    assert any(graph.values())  # the graph is read: scripts do import each other
    state: dict[str, str] = {}

    def visit(name: str, trail: list[str]) -> None:
        state[name] = "open"
        for other in sorted(graph[name]):
            assert state.get(other) != "open", "import circle: " + " -> ".join([*trail, name, other])
            if other not in state:
                visit(other, [*trail, name])
        state[name] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert graph["_common"] == set()


def test_common_imports_on_its_own():
    """``import _common`` from the scripts' folder works in a fresh interpreter."""
    result = subprocess.run(
        [sys.executable, "-c", "import _common; print(_common.BENCHMARK_CASE.name)"],
        cwd=POSTPROCESS,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == BENCHMARK_CASE.name


def test_benchmark_case_is_the_scene():
    """The case file is a valid case giving the scene described, with the default numerics."""
    case = load_case(BENCHMARK_CASE)
    data = tomllib.loads(BENCHMARK_CASE.read_text())
    assert "numerics" not in data  # the benchmarks measure the default numerics
    assert case.raw == case_from_dict(scene(case.layer.cells, case.loading.strain)).raw
    assert (case.layer.width, case.loading.mu, case.loading.q) == (50.0, 100.0, 1e-3)
    assert (case.initial.chi, case.initial.perturbation, case.initial.center, case.initial.width) == (
        0.08,
        0.02,
        25.0,
        2.0,
    )


def test_benchmark_overrides(common):
    """``benchmark_case`` sets a benchmark's cells, strain, numerics and frame spacing, nothing else."""
    numerics = {"backend": "native", "stepper": "bdf2", "rtol": 1e-7, "atol": 1e-11}
    case = common.benchmark_case(3200, 1.0, numerics, every=1.0 / 1999)
    assert (case.layer.cells, case.loading.strain, case.output.every) == (3200, 1.0, 1.0 / 1999)
    assert (case.numerics.stepper, case.numerics.rtol, case.numerics.atol) == ("bdf2", 1e-7, 1e-11)
    assert case.raw == case_from_dict(scene(3200, 1.0, numerics, every=1.0 / 1999)).raw
    assert common.benchmark_case(200, 2.0).raw == case_from_dict(scene(200, 2.0)).raw


# -- the shared figure helpers ----------------------------------------------------------------------


def test_no_band_is_nan_under_both_conventions(common):
    """Old rows (W = L or 0 for no band) and new rows (a ``band`` column, W empty) give the same gaps."""
    import numpy as np

    length = 50.0
    old = {"band_width": np.array([0.0, 50.0, 6.0, 4.5, 50.0]), "band_contrast": np.array([1.0, 1.5, 30.0, 1.9, 1.2])}
    new = {
        "band_width": np.array([np.nan, np.nan, 6.0, np.nan, np.nan]),
        "band": np.array(["false", "false", "true", "false", "false"]),
    }
    numeric = {"band_width": new["band_width"], "band": np.array([0, 0, 1, 0, 0])}
    expected = [False, False, True, False, False]
    for history in (old, new, numeric):
        assert common.band_mask(history, length).tolist() == expected
        width = common.band_width_or_nan(history, length)
        assert np.isnan(width[[0, 1, 3, 4]]).all() and width[2] == 6.0
    assert not common.band_mask({"band_width": np.array([50.0])}, length).any()  # W = L, no contrast column


@pytest.mark.parametrize("fmt", ["png", "pdf", "svg"])
def test_save_figure_writes_the_format(common, tmp_path, fmt):
    """``--format`` reaches the file: its suffix, its magic bytes; a stem's own dots are kept."""
    import argparse

    parser = argparse.ArgumentParser()
    common.add_format_argument(parser)
    args = parser.parse_args(["--format", fmt])
    plt = common.setup_matplotlib()
    fig, ax = plt.subplots(figsize=(common.SINGLE_COLUMN, 2.4))
    ax.plot([0, 1], [0, 1], label="a line")
    common.legend_outside(ax)
    path = common.save_figure(fig, tmp_path / "sub" / "kymograph_tapping.preset=off", args.format, quiet=True)
    plt.close(fig)
    assert path.name == f"kymograph_tapping.preset=off.{fmt}" and path.is_file()
    magic = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}[fmt]
    assert path.read_bytes().startswith(magic)
    with pytest.raises(SystemExit):
        parser.parse_args(["--format", "jpg"])


def write_points(sweep, entries: list[tuple[str, str, dict]]) -> None:
    """A ``points.json`` as a sweep writes it: one (directory, label, values) per point."""
    import json

    points = [
        {"directory": d, "index": k, "label": label, "values": values} for k, (d, label, values) in enumerate(entries)
    ]
    (sweep / "points.json").write_text(
        json.dumps(
            {"source": "s.toml", "keys": ["loading.q", "tapping.preset"], "extract_strains": [0.1], "points": points}
        )
    )


def test_sweep_points_are_found_through_points_json(common, tmp_path):
    """A point's directory is the one points.json names (safe or old names), never rebuilt from values."""
    entries = [
        (
            "p000_q-1e-3_tapping-off",
            "loading.q=0.001,tapping.preset=off",
            {"loading.q": 0.001, "tapping.preset": "off"},
        ),
        ("p001_q-1e-3_tapping-on", "loading.q=0.001,tapping.preset=on", {"loading.q": 0.001, "tapping.preset": "on"}),
    ]
    for name, _, _ in entries:
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text("{}")
    (tmp_path / "loading.q=0.001,tapping.preset=on").mkdir()  # a decoy in the old naming: not listed
    write_points(tmp_path, entries)
    found = common.sweep_point_directories(tmp_path)
    assert [(p.name, v) for p, v in found] == [(d, v) for d, _, v in entries]
    assert common.run_directory(tmp_path, "tapping.preset=on").name == "p001_q-1e-3_tapping-on"
    assert common.run_directory(tmp_path, "loading.q=1e-3,tapping.preset=off").name == "p000_q-1e-3_tapping-off"
    with pytest.raises(SystemExit, match="2 points"):
        common.run_directory(tmp_path, "loading.q=0.001")
    with pytest.raises(SystemExit, match="0 points"):
        common.run_directory(tmp_path, "tapping.preset=strong")
    with pytest.raises(SystemExit, match="summary.json"):
        common.run_directory(tmp_path)  # a sweep directory is no run without --point


def test_old_sweeps_without_points_json_read_their_names(common, tmp_path):
    """A sweep written before points.json existed: the values come from ``key=value,...`` names."""
    (tmp_path / "loading.q=0.01,tapping.preset=on").mkdir()
    [(path, values)] = common.sweep_point_directories(tmp_path)
    assert values == {"loading.q": 0.01, "tapping.preset": "on"} and path.is_dir()


def test_corrupt_points_json_is_one_line_naming_the_file(common, tmp_path):
    """points.json naming a path outside the sweep is refused with the file's name."""
    write_points(tmp_path, [("../elsewhere", "a=1", {"a": 1.0})])
    if common.read_sweep_points is None:
        pytest.skip("the installed package has no read_sweep_points")
    with pytest.raises(SystemExit, match="points.json"):
        common.sweep_point_directories(tmp_path)


def test_ticks_at_labels_only_the_measured_values(common):
    """One plain label per measured N on a log axis, and no minor labels to collide with them."""
    plt = common.setup_matplotlib()
    fig, ax = plt.subplots()
    cells = [200, 400, 800, 1600, 3200, 6400, 12800]
    ax.loglog(cells, cells)
    assert common.ticks_at(ax.xaxis, cells) == ["200", "400", "800", "1600", "3200", "6400", "12800"]
    fig.canvas.draw()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["200", "400", "800", "1600", "3200", "6400", "12800"]
    assert all(t.get_text() == "" for t in ax.xaxis.get_minorticklabels())
    plt.close(fig)


def synthetic_sweep(root: Path) -> Path:
    """A two-point sweep (tapping off, on) as ``shearband sweep`` writes it, with made-up histories.

    Each point has a band for strain < 0.2 (W = 5 + 20 strain, contrast 10) and none after it,
    written in the older convention (``band_width = L``, contrast < 2) that every reader accepts.
    """
    import csv
    import json

    sweep = root / "sweep"
    entries = []
    for k, tapping in enumerate(("off", "on")):
        name = f"p{k:03d}_tapping-{tapping}"
        point = sweep / name
        point.mkdir(parents=True)
        rows = []
        for i in range(51):
            strain = 0.01 * i
            band = 0.0 < strain < 0.2
            rows.append(
                {
                    "frame": i,
                    "time": strain / 1e-3,
                    "strain": strain,
                    "stress": 0.4 + 0.1 * (i == 1),
                    "band_width": 5.0 + 20.0 * strain if band else 50.0,
                    "participation_width": 8.0,
                    "band_contrast": 10.0 if band else 1.2,
                    "band_rate": 4e-3 if band else 1e-3,
                    "band_chi": 0.25 + 0.1 * strain,
                    "band_v": 0.9,
                    "hom_chi_qband": 0.26,
                    "hom_v_qband": 0.91,
                    "dilation": 2.0 * strain,
                }
            )
        with open(point / "history.csv", "w", newline="") as handle:
            writer = csv.DictWriter(handle, list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        summary = {
            "status": "finished",
            "q_b": 1e-3,
            "case": {
                "layer": {"width": 50.0},
                "tapping": {"preset": tapping},
                "initial": {"chi": 0.1},
                "material": {"preset": "sand"},
            },
            "band": {
                "band_start_strain": 0.005,
                "band_end_strain": 0.2,
                "peak_stress": 0.55,
                "peak_stress_strain": 0.003,
                "narrowest_band_width_over_L": 0.1,
                "narrowest_band_strain": 0.01,
            },
            "homogeneous_theory": {
                "at_q_b": {"chi_ss": 0.28, "s_over_p": 0.4, "v_over_v0": 0.93},
                "dilation_uniform_at_q_b": 4.0,
            },
        }
        (point / "summary.json").write_text(json.dumps(summary))
        entries.append((name, f"tapping.preset={tapping}", {"tapping.preset": tapping}))
    write_points(sweep, entries)
    data = json.loads((sweep / "points.json").read_text())
    data["extract_strains"] = [0.01, 0.1, 0.3]
    (sweep / "points.json").write_text(json.dumps(data))
    return sweep


def test_band_figures_draw_no_band_as_missing(tmp_path):
    """band_figures.py and band_study.py read a sweep through points.json and print 'no band' as nan."""
    sweep = synthetic_sweep(tmp_path)
    out = tmp_path / "figures"
    result = subprocess.run(
        [sys.executable, str(POSTPROCESS / "band_figures.py"), str(sweep), "--out", str(out), "--format", "svg"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    rows = {
        line.split()[0]: line.split()
        for line in result.stdout.splitlines()
        if line.startswith(("off ", "on ")) and line.split()[-1] == "finished"
    }
    assert set(rows) == {"off", "on"}
    assert rows["off"][2:5] == ["0.104", "0.140", "nan"]  # (5 + 20 strain)/50 while the band lives
    for name in ("band_width_vs_rate", "band_lifetime_vs_rate", "band_vs_theory"):
        assert (out / f"{name}.svg").read_text().lstrip().startswith("<?xml")
    result = subprocess.run(
        [
            sys.executable,
            str(POSTPROCESS / "band_study.py"),
            str(sweep),
            "--out",
            str(out),
            "--tapping",
            "on",
            "--format",
            "pdf",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert (out / "band_study_on.pdf").read_bytes().startswith(b"%PDF")
    assert (out / "dilation_on.pdf").is_file()


def test_nice_log_ticks_keep_to_the_data(common):
    """1-2-3-5 labels inside the axis' limits only, in plain numbers."""
    plt = common.setup_matplotlib()
    fig, ax = plt.subplots()
    ax.semilogy([0, 1], [0.04, 0.35])
    ax.set_ylim(0.04, 0.35)
    assert common.nice_log_ticks(ax.yaxis) == ["0.05", "0.1", "0.2", "0.3"]
    plt.close(fig)


def test_band_study_thins_rates_keeping_both_ends(common):
    """At most six rates, in order, the slowest and the fastest always among them."""
    spec = importlib.util.spec_from_file_location("band_study", POSTPROCESS / "band_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # finds _common through the fixture's sys.modules entry

    class Point:
        def __init__(self, q_b: float) -> None:
            self.q_b = q_b

    for count in (3, 6, 7, 10, 14):
        rates = [10.0 ** (-4 + 3 * k / (count - 1)) for k in range(count)]
        kept = [p.q_b for p in module.pick_rates([Point(q) for q in reversed(rates)])]
        assert len(kept) <= module.MAX_RATES and kept == sorted(kept)
        assert kept[0] == rates[0] and kept[-1] == rates[-1]
        assert len(kept) == count if count <= module.MAX_RATES else len(kept) >= 4
