"""``shearband view``: the ParaView state of a run, its pyvista rendering, and ParaView's reading.

The pyvista tests always run (off screen); the ParaView ones run where
``pvbatch`` is installed (with a display or ``xvfb-run``) and are skipped
elsewhere.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import meshio
import numpy as np
import pytest
from PIL import Image

from shearband.case.validation import case_from_dict
from shearband.cli import main, view
from shearband.io.history import read_history
from shearband.run.directory import run_case

CELLS = 40
CASE = {
    "material": {"preset": "sand"},
    "layer": {"width": 20.0, "cells": CELLS},
    "loading": {"q": 1e-3, "strain": 0.02},
    "initial": {"chi": 0.1, "perturbation": 0.1, "center": 10.0, "width": 2.0},
    "output": {"every": 0.0025},
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("view") / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "fsync", lambda fd: None)
        outcome = run_case(case_from_dict(CASE), directory)
    assert outcome.status == "finished"
    return directory


def frame_values(run_dir: Path, name: str) -> np.ndarray:
    return np.array([meshio.read(p).cell_data[name][0] for p in sorted((run_dir / "frames").glob("*.vtu"))])


def test_prepare_gathers_the_whole_run_s_ranges_and_writes_the_kymograph(run_dir: Path) -> None:
    (run_dir / "kymograph.vtr").unlink(missing_ok=True)
    setup = view.prepare(run_dir)
    assert (run_dir / "kymograph.vtr").is_file()
    chi, log10_q = frame_values(run_dir, "chi"), frame_values(run_dir, "log10_q")
    assert setup.chi_range == (chi.min(), chi.max())
    high = log10_q.max()
    assert setup.log10_q_range == (max(log10_q.min(), high - view.LOG10_Q_DECADES), high)
    history = read_history(run_dir / "history.csv")
    assert list(setup.strains) == list(history["strain"])
    assert setup.strain in setup.strains and setup.length == 20.0
    assert view.prepare(run_dir, strain=0.005).strain == 0.005


def test_the_shown_strain_is_the_narrowest_band_s(run_dir: Path) -> None:
    history = read_history(run_dir / "history.csv")
    width = np.asarray(history["band_width"], dtype=float)
    has = (width > 0) & (width < 20.0) & (np.asarray(history["band_contrast"]) >= 2.0)
    assert np.any(has)
    expected = history["strain"][np.flatnonzero(has)[np.argmin(width[has])]]
    assert view.prepare(run_dir).strain == expected


def test_the_script_holds_the_run_s_numbers(run_dir: Path) -> None:
    setup = view.prepare(run_dir)
    script = view.write_script(setup)
    assert script == run_dir / "paraview_view.py"
    text = script.read_text()
    compile(text, str(script), "exec")
    assert "@" not in text.replace("%g x strain", "")
    assert f"CHI_RANGE = {setup.chi_range!r}" in text
    assert f"LOG10_Q_RANGE = {setup.log10_q_range!r}" in text
    assert f"RUN_DIR = {str(run_dir.resolve())!r}" in text
    assert f"STRAIN = {setup.strain!r}" in text


def _pyvista_renders() -> bool:
    """Whether pyvista can make an off-screen plotter here (an old pyvista with a newer VTK,
    or no libGL, cannot)."""
    try:
        import pyvista as pv

        pv.Plotter(off_screen=True).close()
    except Exception:  # ImportError, or VTK's own failures to open a context
        return False
    return True


needs_pyvista_rendering = pytest.mark.skipif(not _pyvista_renders(), reason="pyvista cannot render off screen here")


@needs_pyvista_rendering
def test_pyvista_renders_the_four_panels(run_dir: Path, tmp_path: Path) -> None:
    png = tmp_path / "view.png"
    view.render_pyvista(view.prepare(run_dir), png)
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (view.RESOLUTION[1], view.RESOLUTION[0], 3)
    quarters = [image[:500, :800], image[:500, 800:], image[500:, :800], image[500:, 800:]]
    for quarter in quarters:  # every panel draws something
        assert len(np.unique(quarter.reshape(-1, 3), axis=0)) > 20


def test_bad_run_directories_are_one_line_errors(tmp_path: Path, capsys) -> None:
    assert main(["view", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "missing" in err and "not a run directory" in err


def test_a_strain_outside_the_run_is_refused(run_dir: Path, capsys) -> None:
    assert main(["view", str(run_dir), "--strain", "5", "--no-open"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--strain" in err


@needs_pyvista_rendering
def test_without_paraview_the_script_is_written_and_pyvista_renders(
    run_dir: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setattr(view.shutil, "which", lambda name: None)
    (run_dir / "paraview_view.py").unlink(missing_ok=True)
    png = tmp_path / "shot.png"
    assert main(["view", str(run_dir), "--screenshot", str(png)]) == 0
    out, err = capsys.readouterr()
    assert err.strip().count("\n") == 0 and "ParaView is not installed" in err
    assert "pyvista" in out and png.is_file() and (run_dir / "paraview_view.py").is_file()


def _batch_prefix() -> list[str] | None:
    tools = view.paraview_tools()
    return None if tools["pvbatch"] is None else view.display_prefix(tools)


needs_paraview = pytest.mark.skipif(
    _batch_prefix() is None, reason="ParaView's pvbatch (and a display or xvfb-run) not installed"
)

CHECK = textwrap.dedent("""
    import runpy, sys
    script, png = sys.argv[1], sys.argv[2]
    sys.argv = [script, "--screenshot", png]
    runpy.run_path(script, run_name="__main__")
    from paraview import servermanager
    from paraview.simple import FindSource, GetAnimationScene, GetColorTransferFunction
    scene = GetAnimationScene()
    print("TIMES", repr(list(scene.TimeKeeper.TimestepValues)))
    print("NOW", repr(scene.AnimationTime))
    for name in ("chi", "log10_q"):
        points = GetColorTransferFunction(name).RGBPoints
        print("RANGE", name, repr((points[0], points[-4])))
    data = servermanager.Fetch(FindSource("fields.pvd"))
    block = data.GetBlock(0) if data.IsA("vtkMultiBlockDataSet") else data
    print("CELLS", block.GetNumberOfCells(), "BOUNDS", repr(block.GetBounds()))
    print("STRESS", repr(block.GetPointData().GetArray("stress").GetValue(0)))
    table = servermanager.Fetch(FindSource("history.csv"))
    print("ROWS", table.GetNumberOfRows())
    kymograph = servermanager.Fetch(FindSource("kymograph.vtr"))
    print("KYMOGRAPH", repr(kymograph.GetDimensions()))
    from paraview.simple import PlotDataOverTime
    over_time = servermanager.Fetch(PlotDataOverTime(Input=FindSource("fields.pvd"))).GetBlock(0).GetRowData()
    print("OVERTIME", repr([over_time.GetArray(n).GetValue(3) for n in ("Time", "avg(stress)")]))
""")


@pytest.mark.slow  # 20-60 s: pvbatch under xvfb-run
@needs_paraview
def test_pvbatch_reads_the_run_and_renders_the_view(run_dir: Path, tmp_path: Path) -> None:
    """ParaView itself: the time steps are the strains, the colour ranges the run's, the strip and
    the per-frame scalars read back (Plot Data Over Time plots the stress against the strain),
    and the screenshot is written."""
    setup = view.prepare(run_dir)
    script = view.write_script(setup)
    check, png = tmp_path / "check.py", tmp_path / "pv.png"
    check.write_text(CHECK)
    prefix = _batch_prefix()
    assert prefix is not None
    done = subprocess.run(
        [*prefix, shutil.which("pvbatch") or "pvbatch", str(check), str(script), str(png)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = {line.split(" ", 1)[0]: line.split(" ", 1)[1] for line in done.stdout.splitlines() if " " in line}
    history = read_history(run_dir / "history.csv")
    assert eval(lines["TIMES"]) == list(history["strain"])
    assert eval(lines["NOW"]) == setup.strain
    ranges = [line.split(" ", 2)[1:] for line in done.stdout.splitlines() if line.startswith("RANGE")]
    luts = {name: eval(value) for name, value in ranges}  # (the top end as ParaView rounds it)
    assert luts == {
        "chi": pytest.approx(setup.chi_range, rel=1e-12),
        "log10_q": pytest.approx(setup.log10_q_range, rel=1e-12),
    }
    cells, bounds = lines["CELLS"].split(" BOUNDS ")
    assert int(cells) == CELLS
    assert eval(bounds) == pytest.approx((0.0, 0.25 * 20.0, 0.0, 20.0, 0.0, 0.0))
    row = list(history["strain"]).index(setup.strain)
    assert eval(lines["STRESS"]) == history["stress"][row]
    assert int(lines["ROWS"]) == len(history["strain"])
    assert eval(lines["KYMOGRAPH"]) == (len(history["strain"]), CELLS, 1)
    assert eval(lines["OVERTIME"]) == [history["strain"][3], history["stress"][3]]  # Plot Data Over Time
    image = Image.open(png)
    assert image.size == view.RESOLUTION
    assert len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 100


@pytest.mark.slow
@needs_paraview
def test_the_cli_renders_with_pvbatch(run_dir: Path, tmp_path: Path, capsys) -> None:
    png = tmp_path / "cli.png"
    assert main(["view", str(run_dir), "--screenshot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "(pvbatch)" in out and Image.open(png).size == view.RESOLUTION


def test_without_paraview_nor_pyvista_a_screenshot_is_a_one_line_error(
    run_dir: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    import builtins

    real_import = builtins.__import__

    def no_pyvista(name, *args, **kwargs):
        if name == "pyvista":
            raise ImportError("no pyvista")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(view.shutil, "which", lambda name: None)
    monkeypatch.setattr(builtins, "__import__", no_pyvista)
    assert main(["view", str(run_dir), "--screenshot", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "pyvista is not installed" in err[-1] and "--screenshot" in err[-1]
    assert not (tmp_path / "x.png").exists()
