"""ParaView state of a shearband run, written by ``shearband view`` (ParaView 5.10 or later).

Open:    paraview --script=paraview_view.py        (or File > Load State)
Render:  pvbatch paraview_view.py --screenshot view.png [--strain S] [--size 1600x1000]

Four views: chi and log10 q across the layer at the strain of the time slider (the series' time
value is the nominal strain); chi and log10 q over y at that strain; the kymograph (log10 q over
strain and y: its x is the strain times the file's strain_scale, labelled in strain); the stress
s/p and the band width W/L against strain (no band: a gap).  A line marks the strain shown on the kymograph and on the
curves, and follows the time slider.  Colour ranges are the whole run's, fixed.

This file is the state's code, shipped with the package; ``shearband view`` appends the run's
settings (its file names from :mod:`shearband.io.layout`, its ranges) and the call of
:func:`main`.  It runs in ParaView's own Python: it imports ``paraview`` inside :func:`main` only.
"""

from __future__ import annotations

import math
import os
from typing import Any

#: The programmable source that reads the run's history table (ParaView runs it on its server):
#: strain, stress s/p, and W/L where there is a band (else NaN, a gap in the curve).
HISTORY_SCRIPT = """
import csv, math
import numpy as np
from vtk.numpy_interface import dataset_adapter as dsa
with open({path!r}, newline="") as handle:
    rows = list(csv.DictReader(handle))
def column(name):
    return np.array([float(r[name]) if r.get(name) not in ("", None) else math.nan for r in rows])
strain, stress, width = column("strain"), column("stress"), column("band_width")
band = (width > 0) & (width < {length!r} * (1 - 1e-9))
if rows and "band" in rows[0]:
    band &= np.array([r["band"].strip().lower() in ("1", "1.0", "true") for r in rows])
if rows and "band_contrast" in rows[0]:
    band &= column("band_contrast") >= 2.0
table = dsa.WrapDataObject(output)
table.RowData.append(strain, "strain")
table.RowData.append(stress, "stress")
table.RowData.append(np.where(band, width / {length!r}, math.nan), "W_over_L")
"""

#: The strain of the frame shown (the input's time), for the markers below.
_SHOWN = """
from vtkmodules.vtkCommonDataModel import vtkDataObject
data = self.GetInputDataObject(0, 0)
shown = data.GetInformation().Get(vtkDataObject.DATA_TIME_STEP()) if data is not None else None
shown = {first!r} if shown is None else shown
"""
#: The kymograph's marker: a vertical line at the strain shown, across the layer.
MARKER_LINE = (
    _SHOWN
    + """
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
points = vtkPoints()
points.SetDataTypeToDouble()
points.InsertNextPoint(shown, {y_low!r}, {z!r})
points.InsertNextPoint(shown, {y_high!r}, {z!r})
lines = vtkCellArray()
lines.InsertNextCell(2)
lines.InsertCellPoint(0)
lines.InsertCellPoint(1)
line = vtkPolyData()
line.SetPoints(points)
line.SetLines(lines)
self.GetPolyDataOutput().ShallowCopy(line)
"""
)
#: The curves' marker: two rows (strain shown, bottom) and (strain shown, top) of the stress axis.
MARKER_ROWS = (
    _SHOWN
    + """
import numpy as np
from vtk.numpy_interface import dataset_adapter as dsa
table = dsa.WrapDataObject(self.GetTableOutput())
table.RowData.append(np.array([shown, shown]), "strain")
table.RowData.append(np.array([{low!r}, {high!r}]), "strain_shown")
"""
)


#: The screenshot's size in pixels unless ``--size`` says.
RESOLUTION = (1600, 1000)
#: How many view sizes a render view is framed at (the GUI's layout settling), before the camera is the user's.
REFRAMES = 4
#: Height of the kymograph's strain labels, in layer thicknesses.
LABEL_HEIGHT = 0.035
#: The font of every label (ParaView 5.11's Arial draws a faint second copy of chart labels in pvbatch).
FONT = "Times"


def nice_ticks(low: float, high: float, count: int = 5) -> list[float]:
    """About ``count`` round values from ``low`` to ``high``, apart by the 1, 2 or 5 times a power of
    ten nearest to ``(high - low) / count``."""
    span = high - low
    if not span > 0.0:
        return [low]
    raw = span / count
    power = 10.0 ** math.floor(math.log10(raw))
    step = min((m * power for m in (1.0, 2.0, 5.0, 10.0)), key=lambda s: abs(math.log(s / raw)))
    first = math.ceil(low / step - 1e-9)
    ticks = [round(k * step, 12) for k in range(first, int(math.floor(high / step + 1e-9)) + 1)]
    return [0.0 if v == 0.0 else v for v in ticks]


def parse_arguments(args: list[str], settings: dict[str, Any]) -> tuple[str | None, float, tuple[int, int]]:
    """``--screenshot PNG``, ``--strain S`` and ``--size WxH`` of pvbatch's command line."""

    def value(flag: str) -> str | None:
        return args[args.index(flag) + 1] if flag in args and args.index(flag) + 1 < len(args) else None

    strain = value("--strain")
    size = value("--size")
    width, height = (int(n) for n in size.lower().split("x")) if size else settings["resolution"]
    return value("--screenshot"), float(strain) if strain else settings["strain"], (width, height)


def run_directory(settings: dict[str, Any], script: str | None) -> str:
    """The run's directory: the script's own if the run moved with it, else the one it was written for."""
    here = os.path.dirname(os.path.abspath(script or "."))
    return here if os.path.isfile(os.path.join(here, settings["files"]["pvd"])) else settings["run_dir"]


def main(settings: dict[str, Any], args: list[str], script: str | None = None) -> None:
    """Build the four views of the run ``settings`` describe; with ``--screenshot``, save them."""
    from paraview import simple as pv

    screenshot, strain, size = parse_arguments(args, settings)
    run = run_directory(settings, script)
    files = settings["files"]
    length, y_low = settings["length"], settings["y_low"]
    y_high = y_low + length
    chi_range, log10_q_range = settings["chi_range"], settings["log10_q_range"]
    first, last = settings["strain_span"]
    scale = settings["kymograph_scale"]

    def colour(display: Any, view: Any, association: str, name: str, title: str, x: float) -> None:
        pv.ColorBy(display, (association, name))
        display.SetScalarBarVisibility(view, True)
        bar = pv.GetScalarBar(pv.GetColorTransferFunction(name), view)
        bar.Title, bar.ComponentTitle = title, ""
        bar.TitleFontSize, bar.LabelFontSize, bar.RangeLabelFormat = 14, 12, "%-#.3g"
        bar.TitleFontFamily = bar.LabelFontFamily = FONT
        bar.WindowLocation, bar.Position, bar.ScalarBarLength = "Any Location", [x, 0.1], 0.7

    def fixed_colours(name: str, value_range: list[float], preset: str, nan_low: bool = False) -> None:
        lut = pv.GetColorTransferFunction(name)
        lut.ApplyPreset(preset, True)
        if nan_low:  # NaN (log10 q where q = 0: nothing flows) drawn as the lowest rate's colour
            lut.NanColor = list(lut.RGBPoints[1:4])
        lut.AutomaticRescaleRangeMode = "Never"
        lut.RescaleTransferFunction(*value_range)
        pv.GetOpacityTransferFunction(name).RescaleTransferFunction(*value_range)

    def chart(view: Any, title: str, bottom: str, left: str, right: str) -> None:
        view.ChartTitle, view.ChartTitleFontSize, view.ChartTitleFontFamily = title, 14, FONT
        view.BottomAxisTitle, view.LeftAxisTitle, view.RightAxisTitle = bottom, left, right
        for axis in ("Bottom", "Left", "Right"):
            for part, size in (("Title", 13), ("Label", 12)):
                setattr(view, f"{axis}Axis{part}FontSize", size)
                setattr(view, f"{axis}Axis{part}FontFamily", FONT)
        view.LegendFontSize, view.LegendFontFamily = 12, FONT

    def series(display: Any, x: str, names: list[str], labels: list[str], corners: list[str]) -> None:
        display.UseIndexForXAxis = 0
        display.XArrayName = x
        display.SeriesVisibility = names
        display.SeriesLabel = [item for pair in zip(names, labels, strict=True) for item in pair]
        display.SeriesPlotCorner = [item for pair in zip(names, corners, strict=True) for item in pair]

    def keep_framed(view: Any, frame: Any) -> None:
        """Frame ``view`` again when it is first drawn at a new size: the GUI lays the views out (and
        resets their cameras on bounds not yet known) after this script has run."""
        sizes: list[tuple[int, int]] = []

        def on_render(_caller: Any, _event: str) -> None:
            size = (int(view.ViewSize[0]), int(view.ViewSize[1]))
            if not sizes or sizes[-1] != size:
                sizes.append(size)
                frame()
            if len(sizes) >= REFRAMES:
                view.SMProxy.RemoveObserver(tag)

        tag = view.SMProxy.AddObserver("StartEvent", on_render)

    def words(view: Any, text: str, x: float, y: float, height: float) -> None:
        """``text`` centred on ``(x, y)`` in the plane of a render view, ``height`` high."""
        glyphs = pv.a3DText(registrationName=f"label {text}", Text=text)
        glyphs.UpdatePipeline()
        x0, x1, y0, y1 = glyphs.GetDataInformation().GetBounds()[:4]
        placed = pv.Transform(registrationName=f"label {text} placed", Input=glyphs)
        placed.Transform = "Transform"
        placed.Transform.Scale = [height / (y1 - y0 or 1.0)] * 2 + [1.0]
        size = height / (y1 - y0 or 1.0)
        placed.Transform.Translate = [x - 0.5 * (x0 + x1) * size, y - 0.5 * (y0 + y1) * size, 0.0]
        shown = pv.Show(placed, view)
        shown.AmbientColor = shown.DiffuseColor = [0.85, 0.85, 0.85]

    def frame_camera(
        view: Any, x_range: tuple[float, float], y_range: tuple[float, float], margin: float, shift: float = 0.0
    ) -> None:
        """A parallel camera on the box, its height with ``margin`` around and the box ``shift`` of
        its height left of the centre (set from the data's own bounds, so the GUI frames it the
        same whenever it lays the views out)."""
        cx = 0.5 * (x_range[0] + x_range[1]) + shift * (y_range[1] - y_range[0])
        cy = 0.5 * (y_range[0] + y_range[1])
        view.CameraParallelProjection = 1
        view.CameraFocalPoint = [cx, cy, 0.0]
        view.CameraPosition = [cx, cy, 10.0 * length]
        view.CameraViewUp = [0.0, 1.0, 0.0]
        view.CameraParallelScale = 0.5 * (y_range[1] - y_range[0]) * margin

    fields = pv.PVDReader(registrationName=files["pvd"], FileName=os.path.join(run, files["pvd"]))
    right = pv.Transform(registrationName="log10_q strip", Input=fields)
    right.Transform = "Transform"
    strip = settings["strip"] * length
    right.Transform.Translate = [2.0 * strip, 0.0, 0.0]
    centres = pv.CellCenters(registrationName="cell centres", Input=fields)
    kymograph = pv.XMLRectilinearGridReader(
        registrationName=files["kymograph"], FileName=[os.path.join(run, files["kymograph"])]
    )
    history = pv.ProgrammableSource(registrationName=files["history"])
    history.OutputDataSetType = "vtkTable"
    history.Script = HISTORY_SCRIPT.format(path=os.path.join(run, files["history"]), length=length)
    marker = pv.ProgrammableFilter(registrationName="strain shown (kymograph)", Input=fields)
    marker.OutputDataSetType = "vtkPolyData"
    marker.Script = MARKER_LINE.format(first=first, y_low=y_low, y_high=y_high, z=0.01 * length)
    rows = pv.ProgrammableFilter(registrationName="strain shown (curves)", Input=fields)
    rows.OutputDataSetType = "vtkTable"
    curves_range = settings["curves_range"]
    rows.Script = MARKER_ROWS.format(first=first, low=curves_range[0], high=curves_range[1])

    # the GUI's own first layout and view when there is one (CreateLayout can hang in a starting GUI)
    strips = pv.GetActiveViewOrCreate("RenderView")
    layout = pv.GetLayout(strips)
    if layout is None:
        layout = pv.CreateLayout(name="shearband")
        pv.AssignViewToLayout(view=strips, layout=layout, hint=0)
    layout.SplitHorizontal(0, 0.5)  # the view in cell 0 moves to cell 1, then to cell 3
    layout.SplitVertical(1, 0.55)
    layout.SplitVertical(2, 0.55)
    strips.OrientationAxesVisibility = 0
    strips.InteractionMode = "2D"
    colour(pv.Show(fields, strips), strips, "CELLS", "chi", "chi", 0.06)
    colour(pv.Show(right, strips), strips, "CELLS", "log10_q", "log10 q", 0.8)
    label = pv.AnnotateTimeFilter(registrationName="strain", Input=fields)
    label.Format = "strain = {time:.4g}: chi (left strip), log10 q (right)"
    label_display = pv.Show(label, strips)
    label_display.FontSize, label_display.WindowLocation, label_display.FontFamily = 14, "Upper Center", FONT

    profiles = pv.CreateView("XYChartView")
    pv.AssignViewToLayout(view=profiles, layout=layout, hint=4)
    series(pv.Show(centres, profiles), "Points_Y", ["chi", "log10_q"], ["chi", "log10 q (right axis)"], ["0", "1"])
    chart(profiles, "chi and log10 q over y", "y (grain diameters)", "chi", "")
    profiles.LeftAxisUseCustomRange = profiles.RightAxisUseCustomRange = profiles.BottomAxisUseCustomRange = 1
    profiles.LeftAxisRangeMinimum, profiles.LeftAxisRangeMaximum = chi_range
    profiles.RightAxisRangeMinimum, profiles.RightAxisRangeMaximum = log10_q_range
    profiles.BottomAxisRangeMinimum, profiles.BottomAxisRangeMaximum = y_low, y_high

    image = pv.CreateView("RenderView")
    pv.AssignViewToLayout(view=image, layout=layout, hint=5)
    image.OrientationAxesVisibility = 0
    image.InteractionMode = "2D"
    image_display = pv.Show(kymograph, image)  # (its x is already the strain times `scale`)
    colour(image_display, image, "POINTS", "log10_q", "log10 q", 0.8)
    grid = image_display.DataAxesGrid
    grid.GridAxesVisibility = 1
    grid.FacesToRender, grid.AxesToLabel = 0x04, 0x01  # the x-y face; y labelled on its low-x edge
    grid.YTitle, grid.YTitleFontSize, grid.YLabelFontSize = "y", 13, 12
    grid.YTitleFontFamily = grid.YLabelFontFamily = FONT
    # the grid would label the scaled coordinate: the strain is labelled in the image's plane
    height = LABEL_HEIGHT * length
    for tick in nice_ticks(first, last):
        words(image, f"{tick:g}", tick * scale, y_low - 1.2 * height, height)
    words(image, "strain", 0.5 * (first + last) * scale, y_low - 2.7 * height, height)
    line = pv.Show(marker, image)
    line.Scale = [scale, 1.0, 1.0]
    line.AmbientColor = line.DiffuseColor = [0.2, 0.9, 1.0]
    line.LineWidth = 2.0
    title = pv.Text(registrationName="kymograph title", Text="kymograph: log10 q over strain and y (grain diameters)")
    title_display = pv.Show(title, image)
    title_display.FontSize, title_display.WindowLocation, title_display.FontFamily = 14, "Upper Center", FONT

    curves = pv.CreateView("XYChartView")
    pv.AssignViewToLayout(view=curves, layout=layout, hint=6)
    series(
        pv.Show(history, curves),
        "strain",
        ["stress", "W_over_L"],
        ["stress s/p", "band width W/L"],
        ["0", "0"],
    )
    now = pv.Show(rows, curves)
    series(now, "strain", ["strain_shown"], ["strain shown"], ["0"])
    now.SeriesColor = ["strain_shown", "0.2", "0.7", "0.8"]
    now.SeriesLineStyle = ["strain_shown", "2"]
    # one axis for both (each dimensionless, W/L in [0, 1]): a right axis at the layout's edge is clipped
    chart(curves, "stress and band width against strain", "strain", "s/p and W/L", "")
    curves.LeftAxisUseCustomRange = curves.BottomAxisUseCustomRange = 1
    curves.LeftAxisRangeMinimum, curves.LeftAxisRangeMaximum = curves_range
    curves.BottomAxisRangeMinimum, curves.BottomAxisRangeMaximum = first, last

    fixed_colours("chi", chi_range, "Viridis (matplotlib)")
    fixed_colours("log10_q", log10_q_range, "Inferno (matplotlib)", nan_low=True)
    scene = pv.GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = strain
    if screenshot:
        layout.SetSize(*size)  # drawn at the image's own size: no tiles, no scaled fonts
    for view in (strips, image, profiles, curves):
        pv.Render(view)  # (every view updated before its camera is set)
    framed = {
        strips: lambda: frame_camera(strips, (0.0, 3.0 * strip), (y_low, y_high), 1.15),
        image: lambda: frame_camera(
            image, (first * scale, last * scale), (y_low - 3.4 * LABEL_HEIGHT * length, y_high), 1.2, 0.05
        ),
    }
    for view, frame in framed.items():
        frame()
        keep_framed(view, frame)
    pv.SetActiveView(strips)
    for view in (strips, image):
        pv.Render(view)
    if screenshot:
        pv.SaveScreenshot(screenshot, layout, SaveAllViews=1, ImageResolution=list(size))
