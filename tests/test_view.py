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
from shearband.cli import main, paraview_state, view
from shearband.io import layout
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
    high = np.nanmax(log10_q)  # (NaN where q = 0)
    assert setup.log10_q_range == (max(np.nanmin(log10_q), high - view.LOG10_Q_DECADES), high)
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


def script_settings(text: str) -> dict:
    """The ``SETTINGS = {...}`` the writer appended to the state's code."""
    import ast

    (assignment,) = [
        node
        for node in ast.parse(text).body
        if isinstance(node, ast.Assign) and [getattr(n, "id", None) for n in node.targets] == ["SETTINGS"]
    ]
    return ast.literal_eval(assignment.value)


def test_the_script_is_the_state_s_code_with_the_run_s_settings(run_dir: Path) -> None:
    setup = view.prepare(run_dir)
    script = view.write_script(setup, (1200, 800))
    assert script == run_dir / "paraview_view.py"
    text = script.read_text()
    compile(text, str(script), "exec")
    code = (Path(paraview_state.__file__)).read_text()
    assert text.startswith(code.rstrip())
    settings = script_settings(text)
    assert settings["files"] == {"pvd": layout.PVD, "history": layout.HISTORY, "kymograph": layout.KYMOGRAPH}
    assert tuple(settings["chi_range"]) == setup.chi_range and tuple(settings["log10_q_range"]) == setup.log10_q_range
    assert settings["run_dir"] == str(run_dir.resolve()) and settings["strain"] == setup.strain
    assert settings["strain_span"] == [setup.strains[0], setup.strains[-1]] and settings["resolution"] == [1200, 800]
    assert settings["kymograph_scale"] * (setup.strains[-1] - setup.strains[0]) == pytest.approx(
        view.KYMOGRAPH_WIDTH * setup.length
    )


def test_the_state_s_code_takes_the_run_s_file_names_from_the_layout() -> None:
    """The file names are the layout's, given in the settings: the state's code types none of them."""
    code = Path(paraview_state.__file__).read_text()
    for name in (layout.PVD, layout.HISTORY, layout.KYMOGRAPH, layout.FRAMES_DIR + "/"):
        assert name not in code, name


def test_the_state_s_helpers_run_without_paraview(tmp_path: Path) -> None:
    """Its arguments, the directory a moved run is found in, and the kymograph's strain labels."""
    settings = {"strain": 0.5, "resolution": [1600, 1000], "files": {"pvd": "fields.pvd"}, "run_dir": "/gone"}
    assert paraview_state.parse_arguments([], settings) == (None, 0.5, (1600, 1000))
    assert paraview_state.parse_arguments(
        ["--screenshot", "a.png", "--strain", "0.2", "--size", "800x600"], settings
    ) == (
        "a.png",
        0.2,
        (800, 600),
    )
    (tmp_path / "fields.pvd").write_text("")
    assert paraview_state.run_directory(settings, str(tmp_path / "paraview_view.py")) == str(tmp_path)
    assert paraview_state.run_directory(settings, None) == "/gone"
    assert paraview_state.nice_ticks(0.0, 1.0) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert paraview_state.nice_ticks(0.0, 0.02) == [0.0, 0.005, 0.01, 0.015, 0.02]
    assert paraview_state.nice_ticks(0.3, 2.9) == [0.5, 1.0, 1.5, 2.0, 2.5]
    assert paraview_state.nice_ticks(1.0, 1.0) == [1.0]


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


@pytest.mark.system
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


def test_a_run_without_vtk_output_is_told_how_to_export_it(tmp_path: Path, capsys) -> None:
    """A run with output.vtk = false has the store and no fields.pvd: view names the export
    that writes it, and after `shearband export --vtk` it writes the state."""
    out = tmp_path / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "fsync", lambda fd: None)
        run_case(case_from_dict({**CASE, "output": {"every": 0.0025, "vtk": False}}), out)
    assert main(["view", str(out), "--no-open"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "output.vtk = false" in err and f"shearband export {out} --vtk" in err
    assert main(["export", str(out), "--vtk"]) == 0
    assert main(["view", str(out), "--no-open"]) == 0
    assert (out / "paraview_view.py").is_file()


def test_pvbatch_that_aborts_opening_its_window_is_started_once_more(tmp_path: Path, monkeypatch) -> None:
    """An abort inside vtkXOpenGLRenderWindow (the X server not up yet) is retried once; any other
    failure is reported at once, with pvbatch's last line."""
    png, calls = tmp_path / "s.png", []
    tools = {"pvbatch": "/usr/bin/pvbatch", "xvfb-run": "/usr/bin/xvfb-run"}
    aborted = "5 vtkXOpenGLRenderWindow::WindowInitialize() + 37\nAborted"

    def fake_run(command, **_):
        calls.append(command)
        if len(calls) == 2:
            png.write_bytes(b"\x89PNG")
            return subprocess.CompletedProcess(command, 0, "", "")
        return subprocess.CompletedProcess(command, 134, "", aborted)

    monkeypatch.setattr(view.subprocess, "run", fake_run)
    monkeypatch.delenv("DISPLAY", raising=False)
    assert view.render_paraview(tmp_path / "v.py", png, tools) is None and len(calls) == 2
    first, second = (int(c[c.index("-n") + 1]) for c in calls)  # (the second on another display)
    assert second > first and calls[0][calls[0].index("-n") + 2 :] == calls[1][calls[1].index("-n") + 2 :]
    calls.clear()
    png.unlink()
    monkeypatch.setattr(
        view.subprocess, "run", lambda c, **_: calls.append(c) or subprocess.CompletedProcess(c, 1, "", "bad")
    )
    assert view.render_paraview(tmp_path / "v.py", png, tools) == "pvbatch exited with 1: bad" and len(calls) == 1


def test_a_display_with_a_dead_server_s_socket_is_not_taken(monkeypatch) -> None:
    """xvfb-run -a skips displays with a lock file only; a socket left without one is skipped too."""
    taken = {"/tmp/.X500-lock", "/tmp/.X11-unix/X501"}
    monkeypatch.setattr(view.os.path, "exists", lambda path: path in taken)
    assert view._free_display(500) == 502 and view._free_display(503) == 503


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
    # the markers of the strain shown follow the time slider
    later = scene.TimeKeeper.TimestepValues[2]
    scene.AnimationTime = later
    line = servermanager.Fetch(FindSource("strain shown (kymograph)"))
    rows = servermanager.Fetch(FindSource("strain shown (curves)"))
    print("MARKER", repr((later, line.GetPoint(0)[0], line.GetPoint(1)[0], rows.GetColumnByName("strain").GetValue(0))))
""")


@pytest.mark.slow  # 20-60 s: pvbatch under xvfb-run
@pytest.mark.system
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
    done = view.run_batch([*prefix, shutil.which("pvbatch") or "pvbatch", str(check), str(script), str(png)])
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
    later, *marked = eval(lines["MARKER"])
    assert later == history["strain"][2] and marked == [later] * 3
    image = Image.open(png)
    assert image.size == view.RESOLUTION
    assert len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 100


@pytest.mark.slow
@pytest.mark.system
@needs_paraview
@pytest.mark.parametrize("size", [(1600, 1000), (1000, 640)])
def test_the_cli_renders_with_pvbatch_at_its_size(run_dir: Path, tmp_path: Path, capsys, size) -> None:
    png = tmp_path / "cli.png"
    assert main(["view", str(run_dir), "--screenshot", str(png), "--size", f"{size[0]}x{size[1]}"]) == 0
    out = capsys.readouterr().out
    assert f"screenshot {png} (pvbatch)" in out and Image.open(png).size == size


@pytest.mark.slow
@pytest.mark.system
@needs_paraview
def test_a_screenshot_path_without_png_suffix_is_the_file_written_and_named(
    run_dir: Path, tmp_path: Path, capsys
) -> None:
    """pvbatch renders beside the target; the file written is PATH itself, and the message names it."""
    shot = tmp_path / "shot"
    assert main(["view", str(run_dir), "--screenshot", str(shot)]) == 0
    out = capsys.readouterr().out
    assert f"screenshot {shot} (pvbatch)" in out
    assert shot.read_bytes().startswith(view.PNG_SIGNATURE) and sorted(os.listdir(tmp_path)) == ["shot"]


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
    assert "pyvista cannot be imported" in err[-1] and "--screenshot" in err[-1]
    assert err[-1].startswith("shearband: error: ")
    assert not (tmp_path / "x.png").exists()


# --- the screenshot's target -------------------------------------------------------------------


def _state(path: Path) -> tuple:
    """What a refused target must keep: its kind, inode, size and (for a file) its bytes."""
    info = os.lstat(path)
    content = path.read_bytes() if path.is_file() and not path.is_symlink() else None
    return (info.st_mode, info.st_ino, info.st_size, content)


def _targets(tmp_path: Path) -> dict[str, Path]:
    import stat

    made = {}
    made["notes.txt"] = tmp_path / "notes.txt"
    made["notes.txt"].write_text("notes\n")
    made["fake.png"] = tmp_path / "fake.png"
    made["fake.png"].write_text("not an image\n")
    made["fifo"] = tmp_path / "fifo"
    os.mkfifo(made["fifo"])
    made["directory"] = tmp_path / "directory"
    made["directory"].mkdir()
    real = tmp_path / "real.png"
    real.write_bytes(view.PNG_SIGNATURE + b"\0" * 8)
    made["link.png"] = tmp_path / "link.png"
    made["link.png"].symlink_to(real)
    if os.geteuid() == 0:  # a device node of our own (the null device's numbers), never the system's
        made["device"] = tmp_path / "device"
        os.mknod(made["device"], stat.S_IFCHR | 0o600, os.makedev(1, 3))
    return made


@pytest.mark.parametrize("kind", ["notes.txt", "fake.png", "fifo", "directory", "link.png", "device"])
def test_a_screenshot_never_replaces_what_is_not_a_png_file(run_dir: Path, tmp_path: Path, capsys, kind) -> None:
    """A FIFO, device, directory, link or a file that is not a PNG is refused with one line, exit 2,
    and left exactly as it was (and nothing is written beside it)."""
    targets = _targets(tmp_path)
    if kind not in targets:
        pytest.skip("making a device node needs root")
    target = targets[kind]
    before = {p.name: _state(p) for p in tmp_path.iterdir()}
    assert main(["view", str(run_dir), "--screenshot", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("shearband: error: ") and str(target) in err
    assert {p.name: _state(p) for p in tmp_path.iterdir()} == before


def test_a_screenshot_into_a_missing_directory_is_refused(run_dir: Path, tmp_path: Path, capsys) -> None:
    assert main(["view", str(run_dir), "--screenshot", str(tmp_path / "no" / "shot.png")]) == 2
    assert "does not exist" in capsys.readouterr().err and not (tmp_path / "no").exists()


@needs_pyvista_rendering
def test_a_screenshot_replaces_a_png_file_whole(run_dir: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    """An existing PNG is replaced (its mode kept) by a whole new image; no temporary is left."""
    monkeypatch.setattr(view.shutil, "which", lambda name: None)
    png = tmp_path / "old.png"
    png.write_bytes(view.PNG_SIGNATURE + b"old")
    png.chmod(0o640)
    assert main(["view", str(run_dir), "--screenshot", str(png), "--size", "800x500"]) == 0
    assert f"screenshot {png} (pyvista" in capsys.readouterr().out
    assert Image.open(png).size == (800, 500) and (png.stat().st_mode & 0o777) == 0o640
    assert sorted(os.listdir(tmp_path)) == ["old.png"]


def test_a_malformed_fields_pvd_is_called_malformed(run_dir: Path, tmp_path: Path, capsys) -> None:
    broken = tmp_path / "run"
    shutil.copytree(run_dir, broken)
    (broken / "fields.pvd").write_text("<VTKFile garbage")
    assert main(["view", str(broken), "--no-open"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "malformed" in err and "no frame yet" not in err


def test_a_size_that_is_not_two_numbers_is_refused(run_dir: Path, capsys) -> None:
    assert main(["view", str(run_dir), "--size", "big", "--no-open"]) == 2
    assert "--size" in capsys.readouterr().err


def _fake_paraview(monkeypatch, display: str | None) -> list:
    """ParaView "installed" (a path on PATH) and a display or none; the processes started, recorded."""
    started: list = []
    monkeypatch.setattr(view.shutil, "which", lambda name: f"/opt/pv/{name}" if name == "paraview" else None)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
    else:
        monkeypatch.setenv("DISPLAY", display)
    monkeypatch.setattr(subprocess, "Popen", lambda argv, **kw: started.append(argv))
    return started


@pytest.mark.system
def test_view_without_a_display_says_why_paraview_did_not_open(run_dir: Path, monkeypatch, capsys) -> None:
    started = _fake_paraview(monkeypatch, None)
    assert main(["view", str(run_dir)]) == 0
    err = capsys.readouterr().err.strip()
    assert not started and err.count("\n") == 0 and "no display" in err and "DISPLAY" in err


@pytest.mark.system
def test_opening_paraview_explains_its_welcome_dialog(run_dir: Path, monkeypatch, capsys) -> None:
    started = _fake_paraview(monkeypatch, ":0")
    assert main(["view", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert started == [["/opt/pv/paraview", f"--script={run_dir / 'paraview_view.py'}"]]
    assert "Welcome dialog" in out
