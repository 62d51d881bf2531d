"""``shearband view DIR``: a run directory as ParaView shows it, in one command.

Writes ``DIR/paraview_view.py``, a ParaView Python state (ParaView 5.10 or
later: ``paraview --script=DIR/paraview_view.py``, or *File > Load State*, or
``pvbatch DIR/paraview_view.py --screenshot PNG``) of four views:

* the layer as two strips, coloured by ``chi`` and by ``log10_q``, at the
  strain of the time slider (the series' time value is the nominal strain);
* ``chi`` (left axis) and ``log10_q`` (right axis) over ``y`` at that strain;
* the kymograph ``kymograph.vtr`` (``log10_q`` over strain and ``y``; the
  strain axis stretched to the layer's thickness for display);
* the stress ``s/p`` and the band width ``W/L`` against strain, from
  ``history.csv`` (no band: a gap).

The colour ranges are fixed to the whole run's range of each field, so a
frame is never saturated (``log10_q``'s spans at most :data:`LOG10_Q_DECADES`
below the run's highest rate: a rate of exactly 0 is written as -30).  ``--screenshot PNG`` renders the view with
``pvbatch`` (under ``xvfb-run`` without a display) where ParaView is
installed, else with pyvista off screen (:func:`render_pyvista`: the strips,
the kymograph, ``chi`` over ``y`` and the stress against strain).  A
missing ``kymograph.vtr`` (or one of fewer frames than ``fields.pvd``
lists) is written first.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import atomic
from ..io.history import read_history
from ..io.kymograph import read_frame, read_kymograph, write_kymograph
from ..io.layout import HISTORY, KYMOGRAPH, PVD, frame_entry
from ..io.vtk import STRIP_WIDTH, read_pvd

#: The state's file name, beside the run's files.
SCRIPT = "paraview_view.py"
#: Decades of ``log10_q`` the colour range spans at most (below: the low colour).
LOG10_Q_DECADES = 8.0
#: Size of a screenshot in pixels.
RESOLUTION = (1600, 1000)


@dataclass(frozen=True)
class ViewSetup:
    """What the view of a run needs: its files, extent, ranges and the strain shown first."""

    run_dir: Path
    strains: tuple[float, ...]
    y_low: float
    length: float
    chi_range: tuple[float, float]
    log10_q_range: tuple[float, float]
    strain: float


def _range(values: np.ndarray, decades: float | None = None) -> tuple[float, float]:
    """The range of the finite ``values``; with ``decades``, its low end at most that far below
    the high end (a rate that is exactly 0 is written as ``log10_q = -30``)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    low, high = float(finite.min()), float(finite.max())
    if decades is not None:
        low = max(low, high - decades)
    return (low, high) if high > low else (low - 0.5, high + 0.5)


def shown_strain(run_dir: Path, strains: tuple[float, ...], length: float) -> float:
    """The frame strain of the narrowest band in ``history.csv`` (rows with a band), else the last."""
    try:
        history = read_history(run_dir / HISTORY)
        width = np.asarray(history["band_width"], dtype=float)
        has = np.isfinite(width) & (width > 0.0) & (width < length * (1.0 - 1e-9))
        if "band" in history:
            has &= np.asarray(history["band"], dtype=float) > 0.5
        if "band_contrast" in history:
            has &= np.asarray(history["band_contrast"], dtype=float) >= 2.0
        has &= np.arange(width.size) < len(strains)
    except (OSError, ValueError, KeyError):
        return strains[-1]
    if not np.any(has):
        return strains[-1]
    return strains[int(np.flatnonzero(has)[np.argmin(width[has])])]


def prepare(run_dir: Path, strain: float | None = None) -> ViewSetup:
    """Check ``run_dir`` (a run directory), write its kymograph if missing or short, and gather
    what the view needs; ``InputError`` naming the file if it is not a run directory."""
    run_dir = Path(run_dir)
    pvd = run_dir / PVD
    try:
        entries, _ = read_pvd(pvd)
    except FileNotFoundError:
        raise InputError("no fields.pvd: not a run directory", source=str(run_dir)) from None
    except ValueError as exc:
        raise InputError(str(exc), source=str(pvd)) from None
    if not entries:
        raise InputError("lists no frame yet", source=str(pvd))
    try:
        strains = tuple(float(t) for t, _ in entries)
        faces, _, _ = read_frame(run_dir / frame_entry(0))
    except ValueError as exc:
        raise InputError(f"cannot read the frames: {exc}", source=str(pvd)) from None
    kymograph = run_dir / KYMOGRAPH
    try:
        fields, run_frames = read_kymograph(kymograph)[2:]
    except (OSError, ValueError):
        run_frames = -1
    if run_frames != len(entries):
        try:
            write_kymograph(run_dir)
            fields = read_kymograph(kymograph)[2]
        except ValueError as exc:
            raise InputError(f"cannot write the kymograph: {exc}", source=str(kymograph)) from None
    length = float(faces[-1] - faces[0])
    if strain is None:
        strain = shown_strain(run_dir, strains, length)
    elif not (strains[0] <= strain <= strains[-1]):
        raise InputError(
            f"{strain!r} is outside the run's strains {strains[0]!r} .. {strains[-1]!r}", source="--strain"
        )
    return ViewSetup(
        run_dir,
        strains,
        float(faces[0]),
        length,
        _range(fields["chi"]),
        _range(fields["log10_q"], LOG10_Q_DECADES),
        float(strain),
    )


def script_text(setup: ViewSetup) -> str:
    """The ParaView Python state of ``setup``'s run (the template with the run's numbers)."""
    values = {
        "RUN_DIR": repr(str(setup.run_dir.resolve())),
        "CHI_RANGE": repr(setup.chi_range),
        "LOG10_Q_RANGE": repr(setup.log10_q_range),
        "STRAIN": repr(setup.strain),
        "LENGTH": repr(setup.length),
        "Y_LOW": repr(setup.y_low),
        "STRIP": repr(STRIP_WIDTH),
        "KYMOGRAPH_SCALE": repr(kymograph_scale(setup)),
        "RESOLUTION": repr(list(RESOLUTION)),
    }
    text = TEMPLATE
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    return text


def kymograph_scale(setup: ViewSetup) -> float:
    """The power of ten closest to ``L / strain span``: the kymograph's strain is drawn times it."""
    span = max(setup.strains[-1] - setup.strains[0], 1e-12)
    return float(10.0 ** round(np.log10(setup.length / span)))


def write_script(setup: ViewSetup) -> Path:
    """Write ``paraview_view.py`` beside the run's files; returns its path."""
    target = setup.run_dir / SCRIPT
    atomic.atomic_write_text(target, script_text(setup), follow=False)
    return target


def paraview_tools() -> dict[str, str | None]:
    """Where ``paraview``, ``pvpython``, ``pvbatch`` and ``xvfb-run`` are (None: not installed)."""
    return {name: shutil.which(name) for name in ("paraview", "pvpython", "pvbatch", "xvfb-run")}


def display_prefix(tools: dict[str, str | None]) -> list[str] | None:
    """What runs pvbatch with a display: nothing where there is one, else ``xvfb-run`` (None: neither).

    ``xvfb-run -a`` takes the first free X server number from its start, 99
    unless given: two renders started at the same moment can both take the
    same one, and one of them then renders on the other's server, which may
    end under it.  So each process starts its search at a number of its own
    (from its pid).
    """
    if os.environ.get("DISPLAY"):
        return []
    if tools.get("xvfb-run") is None:
        return None
    start = 99 + os.getpid() % 4000
    return [str(tools["xvfb-run"]), "-a", "-n", str(start), "-s", "-screen 0 1920x1200x24"]


def batch_command(script: Path, png: Path, tools: dict[str, str | None]) -> list[str] | None:
    """The command that renders ``script``'s view into ``png`` with pvbatch (None: cannot)."""
    prefix = display_prefix(tools)
    if tools.get("pvbatch") is None or prefix is None:
        return None
    return [*prefix, str(tools["pvbatch"]), str(script), "--screenshot", str(png)]


def render_paraview(script: Path, png: Path, tools: dict[str, str | None]) -> str | None:
    """Render with pvbatch; None if done, else why not (one line)."""
    command = batch_command(script, png, tools)
    if command is None:
        return "pvbatch (or, without a display, xvfb-run) not found"
    png.unlink(missing_ok=True)
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"pvbatch failed ({type(exc).__name__})"
    if done.returncode != 0 or not png.is_file():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return f"pvbatch exited with {done.returncode}: {last}"
    return None


def _bar(title: str, position_x: float = 0.82) -> Any:
    """pyvista's scalar bar arguments of a panel."""
    return {
        "title": title,
        "vertical": True,
        "position_x": position_x,
        "height": 0.7,
        "position_y": 0.15,
        "title_font_size": 18,
        "label_font_size": 14,
        "fmt": "%.3g",
    }


def render_pyvista(setup: ViewSetup, png: Path) -> None:
    """The view, rendered off screen with pyvista into ``png``: the strips and the kymograph as
    in ParaView, ``chi`` over ``y`` and the stress against strain."""
    import pyvista as pv

    run = setup.run_dir
    reader = pv.get_reader(str(run / PVD))
    reader.set_active_time_value(min(setup.strains, key=lambda e: abs(e - setup.strain)))
    frame = reader.read()[0]
    strains, y, fields, _ = read_kymograph(run / KYMOGRAPH)
    history = read_history(run / HISTORY)
    plotter = pv.Plotter(off_screen=True, shape=(2, 2), window_size=list(RESOLUTION), border=False)
    plotter.subplot(0, 0)
    plotter.add_mesh(
        frame.copy(),
        scalars="chi",
        preference="cell",
        cmap="viridis",
        clim=setup.chi_range,
        scalar_bar_args=_bar("chi", 0.05),
    )
    shifted = frame.translate((2 * STRIP_WIDTH * setup.length, 0.0, 0.0), inplace=False)
    plotter.add_mesh(
        shifted,
        scalars="log10_q",
        preference="cell",
        cmap="inferno",
        clim=setup.log10_q_range,
        scalar_bar_args=_bar("log10 q"),
    )
    plotter.add_text(f"strain = {setup.strain:.4g}: chi | log10 q", font_size=12)
    plotter.view_xy()
    plotter.subplot(0, 1)
    scale = kymograph_scale(setup)
    grid = pv.RectilinearGrid(strains * scale, y, [0.0])
    grid.point_data["log10_q"] = fields["log10_q"].T.ravel()
    plotter.add_mesh(grid, scalars="log10_q", cmap="inferno", clim=setup.log10_q_range, scalar_bar_args=_bar("log10 q"))
    plotter.add_text(f"kymograph: log10 q over {scale:g} x strain and y", font_size=12)
    plotter.show_grid(xtitle=f"{scale:g} x strain", ytitle="y", font_size=10)
    plotter.view_xy()
    centres = 0.5 * (
        np.asarray(frame.points[: frame.n_cells + 1, 1])[1:] + np.asarray(frame.points[: frame.n_cells + 1, 1])[:-1]
    )
    panels = [
        ((1, 0), "y (grain diameters)", "chi", centres, np.asarray(frame.cell_data["chi"])),
        ((1, 1), "strain", "stress s/p", np.asarray(history["strain"]), np.asarray(history["stress"])),
    ]
    for (row, col), x_label, y_label, x, values in panels:
        plotter.subplot(row, col)
        chart = pv.Chart2D(x_label=x_label, y_label=y_label)
        chart.line(x, values, color="b", width=2.0)
        plotter.add_chart(chart)
    plotter.screenshot(str(png))
    plotter.close()


#: The ParaView Python state (``@NAME@``: the run's numbers, filled in by :func:`script_text`).
TEMPLATE = r'''# ParaView state of a shearband run, written by `shearband view`.
# Open:   paraview --script=paraview_view.py     (or File > Load State, ParaView >= 5.10)
# Render: pvbatch paraview_view.py --screenshot view.png [--strain S]
# Views: chi and log10 q across the layer at the strain of the time slider (the series' time value
# is the nominal strain), chi and log10 q over y, the kymograph (log10 q over strain and y),
# the stress s/p and the band width W/L against strain (history.csv; no band: a gap).
# Colour ranges: the whole run's (fixed; log10 q at most 8 decades below its highest value).
import os
import sys

from paraview.simple import (AnnotateTimeFilter, AssignViewToLayout, CellCenters, ColorBy, CreateLayout,
                             CreateView, GetActiveViewOrCreate, GetAnimationScene, GetColorTransferFunction,
                             GetLayout, GetOpacityTransferFunction, GetScalarBar, PVDReader,
                             ProgrammableSource, Render, SaveScreenshot, SetActiveView, Show, Text,
                             Transform, XMLRectilinearGridReader)

RUN_DIR = @RUN_DIR@
_here = os.path.dirname(os.path.abspath(globals().get("__file__", "") or "."))
if os.path.isfile(os.path.join(_here, "fields.pvd")):
    RUN_DIR = _here  # the directory moved with its state
CHI_RANGE = @CHI_RANGE@
LOG10_Q_RANGE = @LOG10_Q_RANGE@
STRAIN = @STRAIN@  # the strain shown first
LENGTH = @LENGTH@  # L, grain diameters
Y_LOW = @Y_LOW@
STRIP = @STRIP@ * LENGTH  # the strip's width
KYMOGRAPH_SCALE = @KYMOGRAPH_SCALE@  # strain stretched about to L for display (the x labels: scale x strain)
RESOLUTION = @RESOLUTION@
args = sys.argv[1:]
SCREENSHOT = args[args.index("--screenshot") + 1] if "--screenshot" in args else None
if "--strain" in args:
    STRAIN = float(args[args.index("--strain") + 1])


def fixed_colours(name, value_range, preset):
    lut = GetColorTransferFunction(name)
    lut.ApplyPreset(preset, True)
    lut.AutomaticRescaleRangeMode = "Never"
    lut.RescaleTransferFunction(*value_range)
    GetOpacityTransferFunction(name).RescaleTransferFunction(*value_range)
    return lut


def colour(display, view, association, name, title):
    ColorBy(display, (association, name))
    display.SetScalarBarVisibility(view, True)
    bar = GetScalarBar(GetColorTransferFunction(name), view)
    bar.Title, bar.ComponentTitle = title, ""
    bar.TitleFontSize, bar.LabelFontSize, bar.RangeLabelFormat = 16, 14, "%-#.3g"


fields = PVDReader(registrationName="fields.pvd", FileName=os.path.join(RUN_DIR, "fields.pvd"))
right = Transform(registrationName="log10_q strip", Input=fields)
right.Transform = "Transform"
right.Transform.Translate = [2.0 * STRIP, 0.0, 0.0]
centres = CellCenters(registrationName="cell centres", Input=fields)
kymograph = XMLRectilinearGridReader(registrationName="kymograph.vtr",
                                     FileName=[os.path.join(RUN_DIR, "kymograph.vtr")])
history = ProgrammableSource(registrationName="history.csv")
history.OutputDataSetType = "vtkTable"
history.Script = """
import csv, math, os
import numpy as np
from vtk.numpy_interface import dataset_adapter as dsa
with open(os.path.join(%r, "history.csv"), newline="") as handle:
    rows = list(csv.DictReader(handle))
def column(name):
    return np.array([float(r[name]) if r.get(name, "") not in ("", None) else math.nan for r in rows])
strain, stress, width = column("strain"), column("stress"), column("band_width")
band = (width > 0) & (width < %r * (1 - 1e-9))
if rows and "band" in rows[0]:
    band &= np.array([r["band"].strip().lower() in ("1", "1.0", "true") for r in rows])
if rows and "band_contrast" in rows[0]:
    band &= column("band_contrast") >= 2.0
table = dsa.WrapDataObject(output)
table.RowData.append(strain, "strain")
table.RowData.append(stress, "stress")
table.RowData.append(np.where(band, width / %r, math.nan), "W_over_L")
""" % (RUN_DIR, LENGTH, LENGTH)

# the GUI's own first layout and view when there is one (CreateLayout can hang in a starting GUI)
strips = GetActiveViewOrCreate("RenderView")
layout = GetLayout(strips)
if layout is None:
    layout = CreateLayout(name="shearband")
    AssignViewToLayout(view=strips, layout=layout, hint=0)
layout.SplitHorizontal(0, 0.5)  # the view in cell 0 moves to cell 1, then to cell 3
layout.SplitVertical(1, 0.55)
layout.SplitVertical(2, 0.55)
strips.OrientationAxesVisibility = 0
strips.InteractionMode = "2D"
left_display = Show(fields, strips)
right_display = Show(right, strips)
colour(left_display, strips, "CELLS", "chi", "chi")
colour(right_display, strips, "CELLS", "log10_q", "log10 q")
strain_label = AnnotateTimeFilter(registrationName="strain", Input=fields)
strain_label.Format = "strain = {time:.4g}   (left: chi, right: log10 q)"
Show(strain_label, strips).FontSize = 16

profiles = CreateView("XYChartView")
AssignViewToLayout(view=profiles, layout=layout, hint=4)
profile = Show(centres, profiles)
profile.UseIndexForXAxis = 0
profile.XArrayName = "Points_Y"
profile.SeriesVisibility = ["chi", "log10_q"]
profile.SeriesPlotCorner = ["chi", "0", "log10_q", "1"]
profile.SeriesLabel = ["chi", "chi", "log10_q", "log10 q (right)"]
profiles.ChartTitle = "chi and log10 q over y"
profiles.BottomAxisTitle, profiles.LeftAxisTitle, profiles.RightAxisTitle = "y (grain diameters)", "chi", "log10 q"
profiles.LeftAxisUseCustomRange = profiles.RightAxisUseCustomRange = 1
profiles.LeftAxisRangeMinimum, profiles.LeftAxisRangeMaximum = CHI_RANGE
profiles.RightAxisRangeMinimum, profiles.RightAxisRangeMaximum = LOG10_Q_RANGE
profiles.BottomAxisUseCustomRange = 1
profiles.BottomAxisRangeMinimum, profiles.BottomAxisRangeMaximum = Y_LOW, Y_LOW + LENGTH

image = CreateView("RenderView")
AssignViewToLayout(view=image, layout=layout, hint=5)
image.OrientationAxesVisibility = 0
image.InteractionMode = "2D"
image_display = Show(kymograph, image)
image_display.Scale = [KYMOGRAPH_SCALE, 1.0, 1.0]
colour(image_display, image, "POINTS", "log10_q", "log10 q")
grid = image_display.DataAxesGrid
grid.GridAxesVisibility = 1
grid.XTitle, grid.YTitle = "%g x strain" % KYMOGRAPH_SCALE, "y (grain diameters)"
grid.XTitleFontSize = grid.YTitleFontSize = 16
grid.XLabelFontSize = grid.YLabelFontSize = 14
title = Text(registrationName="kymograph title", Text="kymograph: log10 q over strain and y")
Show(title, image).FontSize = 16

curves = CreateView("XYChartView")
AssignViewToLayout(view=curves, layout=layout, hint=6)
curve = Show(history, curves)
curve.UseIndexForXAxis = 0
curve.XArrayName = "strain"
curve.SeriesVisibility = ["stress", "W_over_L"]
curve.SeriesPlotCorner = ["stress", "0", "W_over_L", "1"]
curve.SeriesLabel = ["stress", "stress s/p", "W_over_L", "band width W/L (right)"]
curves.ChartTitle = "stress and band width against strain"
curves.BottomAxisTitle, curves.LeftAxisTitle, curves.RightAxisTitle = "strain", "s/p", "W/L"
curves.RightAxisUseCustomRange = 1
curves.RightAxisRangeMinimum, curves.RightAxisRangeMaximum = 0.0, 1.0

fixed_colours("chi", CHI_RANGE, "Viridis (matplotlib)")
fixed_colours("log10_q", LOG10_Q_RANGE, "Inferno (matplotlib)")
scene = GetAnimationScene()
scene.UpdateAnimationUsingDataTimeSteps()
scene.AnimationTime = STRAIN
for view in (strips, image):
    view.ResetCamera(False)
    view.CameraParallelProjection = 1
SetActiveView(strips)
Render(strips)
if SCREENSHOT:
    SaveScreenshot(SCREENSHOT, layout, SaveAllViews=1, ImageResolution=RESOLUTION)
'''
