"""The study and figure scripts: each answers ``--help``, uses the public interface only, and reads the files.

Every ``postprocess/*.py`` but the shared ``_common.py`` is a script run as
``python postprocess/NAME.py``; the glob below picks up a new one.  A script
imports the standard library, numpy, matplotlib, xarray, ``_common`` and of
the package only ``shearband``, ``shearband.api`` and ``shearband.errors``:
everything else it knows of a run it reads from the run's files.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shearband

ROOT = Path(__file__).resolve().parent.parent
POSTPROCESS = ROOT / "postprocess"
COMMON = POSTPROCESS / "_common.py"
MODULES = sorted(POSTPROCESS.glob("*.py"))
SCRIPTS = [p for p in MODULES if not p.name.startswith("_")]
#: what a postprocess module may import of the package
PUBLIC = {"shearband", "shearband.api", "shearband.errors"}


def imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at any depth of its code (``from a.b import c``: ``a.b``)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}:{node.lineno}: a relative import"
            names.add(str(node.module))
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
    assert {"kymograph", "band_figures", "paper_figures", "refinement_study"} <= names
    assert "_common" not in names and COMMON.is_file()
    assert not any(name.startswith("benchmark") for name in names)  # benchmarks live in benchmarks/


@pytest.mark.parametrize("path", MODULES, ids=[p.stem for p in MODULES])
def test_only_the_public_interface_is_imported(path):
    """Of the package, a script imports ``shearband``, ``shearband.api``, ``shearband.errors`` only."""
    found = imports(path)
    package = {name for name in found if name.split(".")[0] == "shearband"}
    assert package <= PUBLIC, f"{path.name} imports {sorted(package - PUBLIC)}: use the public API or the files"
    local = {name for name in found if (POSTPROCESS / f"{name}.py").is_file()}
    assert local <= {"_common"}, f"{path.name} imports the scripts {sorted(local - {'_common'})}"


def test_the_import_check_can_fail(tmp_path):
    """The check above sees an internal import wherever it is written."""
    script = tmp_path / "x.py"
    script.write_text("def f():\n    from shearband.run.simulation import Simulation\n    import shearband.io\n")
    assert imports(script) == {"shearband.run.simulation", "shearband.io"}
    assert not imports(script) <= PUBLIC


@pytest.mark.system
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
                assert (node.value.id, node.attr) != ("matplotlib", "use"), f"{path.name}:{node.lineno}"


def test_band_only_leaves_gaps_where_no_band_exists(common):
    history = {"band": np.array([False, True, True, False]), "band_width": np.array([np.nan, 4.0, 5.0, 7.0])}
    width = common.band_only(history)
    assert np.isnan(width[[0, 3]]).all() and width[1:3].tolist() == [4.0, 5.0]
    assert history["band_width"][3] == 7.0  # the history itself is not changed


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
    path = common.save_figure(fig, tmp_path / "sub" / "kymograph_p0.5", args.format, quiet=True)
    plt.close(fig)
    assert path.name == f"kymograph_p0.5.{fmt}" and path.is_file()
    assert path.read_bytes().startswith({"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}[fmt])
    with pytest.raises(SystemExit):
        parser.parse_args(["--format", "jpg"])


def write_points(sweep: Path, entries: list[tuple[str, str, dict]]) -> None:
    points = [{"directory": d, "index": k, "label": lab, "values": v} for k, (d, lab, v) in enumerate(entries)]
    sweep.mkdir(parents=True, exist_ok=True)
    (sweep / "points.json").write_text(json.dumps({"source": "s.toml", "extract_strains": [0.1], "points": points}))


def test_sweep_points_are_found_through_points_json(common, tmp_path):
    """A point's directory is the one points.json names, never rebuilt from its values."""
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
    write_points(tmp_path, entries)
    assert common.run_directory(tmp_path, "tapping.preset=on").name == "p001_q-1e-3_tapping-on"
    assert common.run_directory(tmp_path, "loading.q=1e-3,tapping.preset=off").name == "p000_q-1e-3_tapping-off"
    with pytest.raises(SystemExit, match="2 points"):
        common.run_directory(tmp_path, "loading.q=0.001")
    with pytest.raises(SystemExit, match="0 points"):
        common.run_directory(tmp_path, "tapping.preset=strong")
    with pytest.raises(SystemExit, match="summary.json"):
        common.run_directory(tmp_path)  # a sweep directory is no run without --point
    with pytest.raises(SystemExit, match="KEY=VALUE"):
        common.run_directory(tmp_path, "tapping.preset")


def test_points_outside_the_sweep_are_refused(common, tmp_path):
    write_points(tmp_path / "sweep", [("../elsewhere", "a=1", {"a": 1.0})])
    with pytest.raises(SystemExit, match="points.json"):
        common.sweep_points(tmp_path / "sweep")
    (tmp_path / "sweep" / "points.json").write_text("{not json")
    with pytest.raises(SystemExit, match="points.json"):
        common.sweep_points(tmp_path / "sweep")


def test_ticks_at_labels_only_the_measured_values(common):
    plt = common.setup_matplotlib()
    fig, ax = plt.subplots()
    cells = [200, 400, 800, 1600, 3200]
    ax.loglog(cells, cells)
    assert common.ticks_at(ax.xaxis, cells) == ["200", "400", "800", "1600", "3200"]
    fig.canvas.draw()
    assert all(t.get_text() == "" for t in ax.xaxis.get_minorticklabels())
    plt.close(fig)


def test_nice_log_ticks_keep_to_the_data(common):
    plt = common.setup_matplotlib()
    fig, ax = plt.subplots()
    ax.semilogy([0, 1], [0.04, 0.35])
    ax.set_ylim(0.04, 0.35)
    assert common.nice_log_ticks(ax.yaxis) == ["0.05", "0.1", "0.2", "0.3"]
    plt.close(fig)


# -- the scripts on a real sweep ---------------------------------------------------------------------


SWEEP_SETS = [
    "layer.cells=40",
    "loading.strain=0.3",
    "output.every=0.01",
    "sweep.loading.q=[1e-3, 1e-2]",
    "sweep.extract.strains=[0.01, 0.1, 0.3]",
]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """A small band-life sweep (tapping off and on, two rates) written by ``shearband.run_sweep``."""
    out = tmp_path_factory.mktemp("sweep") / "band"
    result = shearband.run_sweep(ROOT / "cases" / "sweeps" / "band_life.toml", out, overrides=SWEEP_SETS)
    assert (out / "sweep.nc").is_file() and (out / "points.json").is_file(), result
    return out


def run_script(name: str, *args: str) -> str:
    result = subprocess.run(
        [sys.executable, str(POSTPROCESS / name), *args], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.mark.system
def test_runs_are_read_from_fields_nc(common, sweep):
    """A point read through _common equals the same run in memory (the files hold what the run computed)."""
    run = common.Run(common.run_directory(sweep, "tapping.preset=off,loading.q=1e-2"))
    plan = shearband.load_sweep(ROOT / "cases" / "sweeps" / "band_life.toml", SWEEP_SETS)
    [case] = [p.case for p in plan.points if p.values == {"tapping.preset": "off", "loading.q": 0.01}]
    again = shearband.run_case(case)
    assert np.array_equal(run.history["strain"], again.strain)
    assert np.array_equal(run.history["stress"], again.history["stress"])
    assert np.array_equal(run.field("chi"), again.field("chi"))
    assert run.q_b == 1e-2 and run.tapping == "off" and run.length == 50.0
    assert run.band == dict(again.band)


@pytest.mark.system
def test_band_figures_and_study_draw_from_the_sweep(sweep, tmp_path):
    """band_figures.py prints W/L at the extract strains from sweep.nc (nan: no band) and draws its figures."""
    out = run_script("band_figures.py", str(sweep), "--out", str(tmp_path), "--format", "svg")
    rows = {tuple(line.split()[:2]): line.split() for line in out.splitlines() if line.startswith(("off ", "on "))}
    assert len(rows) >= 4
    for name in ("band_width_vs_rate", "band_lifetime_vs_rate", "band_vs_theory"):
        assert (tmp_path / f"{name}.svg").read_text().lstrip().startswith("<?xml")
    run_script("band_study.py", str(sweep), "--out", str(tmp_path), "--tapping", "on", "--format", "pdf")
    assert (tmp_path / "band_study_on.pdf").read_bytes().startswith(b"%PDF")
    assert (tmp_path / "dilation_on.pdf").is_file()


@pytest.mark.system
def test_band_figures_widths_match_the_points(common, sweep, tmp_path):
    """The widths band_figures.py reads from sweep.nc are those of each point's fields.nc."""
    spec = importlib.util.spec_from_file_location("band_figures", POSTPROCESS / "band_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # finds _common through the fixture's sys.modules entry
    runs = common.load_sweep(sweep)
    table = module.widths(sweep, runs)
    checked = 0
    for run in runs:
        for strain in (0.01, 0.1, 0.3):
            expected = run.at_strain("band_width", strain) / run.length
            got = table[(run.path.name, strain)]
            assert got == pytest.approx(expected, nan_ok=True)
            checked += np.isfinite(expected)
    assert checked >= 4


@pytest.mark.system
def test_run_figures_draw_one_point(sweep, tmp_path):
    """kymograph, profiles and the layer strip draw one point found by its swept values."""
    point = ["--point", "tapping.preset=off,loading.q=0.001"]
    out = run_script("kymograph.py", str(sweep), *point, "--out", str(tmp_path))
    assert "band from strain" in out
    run_script("render_spacetime.py", str(sweep), *point, "--out", str(tmp_path))
    run_script("profiles.py", str(sweep), "--out", str(tmp_path), "--strains", "0.01", "0.1")
    names = {p.name for p in tmp_path.iterdir()}
    assert {"profiles.png", "band_history.png"} <= names
    assert any(n.startswith("kymograph_p") for n in names) and any(n.startswith("layer_strip_chi") for n in names)


def test_band_study_thins_rates_keeping_both_ends(common):
    """At most six rates, in order, the slowest and the fastest always among them."""
    spec = importlib.util.spec_from_file_location("band_study", POSTPROCESS / "band_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)

    class Point:
        def __init__(self, q_b: float) -> None:
            self.q_b = q_b

    for count in (3, 6, 7, 10, 14):
        rates = [10.0 ** (-4 + 3 * k / (count - 1)) for k in range(count)]
        kept = [p.q_b for p in module.pick_rates([Point(q) for q in reversed(rates)])]
        assert len(kept) <= module.MAX_RATES and kept == sorted(kept)
        assert kept[0] == rates[0] and kept[-1] == rates[-1]


def test_linear_prediction_classifies_a_compact_and_a_loose_layer():
    """The deformation map's prediction: a compact seeded layer localizes, a loose one flows uniformly."""
    plan = shearband.load_sweep(ROOT / "cases" / "sweeps" / "deformation_map.toml", ["layer.cells=40"])
    case = plan.points[0].case
    compact = case.updated({"initial.chi": 0.1, "loading.q": 0.1})
    loose = case.updated({"initial.chi": 0.26, "loading.q": 1e-3})
    band = shearband.api.linear_prediction(compact)
    assert band.kind in ("transient", "persistent") and band.start is not None and band.strain[0] == 0.0
    none = shearband.api.linear_prediction(loose)
    assert none.kind == "uniform" and none.start is None and none.end is None and not none.banded.any()


def test_yield_stress_is_where_the_jammed_layer_starts_to_flow():
    """``s_y`` solves ``(s_y/s0) T(s_y, chi) = 1``: above s0, falling to s0 as chi -> 0, and rising with chi."""
    s_y = shearband.api.yield_stress([0.05, 0.1, 0.3])
    assert np.all(s_y >= 0.4) and np.all(np.diff(s_y) > 0.0)
    assert s_y[0] == pytest.approx(0.4, abs=1e-6)
