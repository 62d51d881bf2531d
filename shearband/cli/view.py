"""``shearband view DIR``: a run directory as ParaView shows it, in one command.

Writes ``DIR/paraview_view.py``, a ParaView Python state (ParaView 5.10 or
later: ``paraview --script=DIR/paraview_view.py``, or *File > Load State*, or
``pvbatch DIR/paraview_view.py --screenshot PNG``) of four views:

* the layer as two strips, coloured by ``chi`` and by ``log10_q``, at the
  strain of the time slider (the series' time value is the nominal strain);
* ``chi`` (left axis) and ``log10_q`` (right axis) over ``y`` at that strain;
* the kymograph ``kymograph.vtr`` (``log10_q`` over strain and ``y``; its x
  is the strain times the file's ``strain_scale``, labelled in strain);
* the stress ``s/p`` and the band width ``W/L`` against strain, from
  ``history.csv`` (no band: a gap).

The colour ranges are fixed to the whole run's range of each field, so a
frame is never saturated (``log10_q``'s spans at most :data:`LOG10_Q_DECADES`
below the run's highest rate; where ``q = 0`` it is NaN, no colour of the range).  ``--screenshot PNG`` renders the
view with
``pvbatch`` (under ``xvfb-run`` without a display) where ParaView is
installed, else with pyvista off screen (:func:`render_pyvista`: the strips,
the kymograph, ``chi`` over ``y`` and the stress against strain).  A
missing ``kymograph.vtr`` (or one of fewer frames than ``fields.pvd``
lists) is written first.
"""

from __future__ import annotations

import os
import pprint
import shutil
import stat
import subprocess
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, import_failure
from ..io import atomic
from ..io.history import read_history
from ..io.kymograph import ASPECT, read_frame, read_kymograph, write_kymograph
from ..io.kymograph import kymograph_scale as file_scale
from ..io.layout import FIELDS_NC, HISTORY, KYMOGRAPH, PVD, frame_entry
from ..io.vtk import STRIP_WIDTH, read_pvd
from .paraview_state import RESOLUTION

#: The state's file name, beside the run's files.
SCRIPT = "paraview_view.py"
#: The extra that installs pyvista (and VTK), the renderer where ParaView is missing.
RENDER_EXTRA = "render"
#: The state's code, package data beside this module (the run's settings are appended to it).
STATE = "paraview_state.py"
#: Decades of ``log10_q`` the colour range spans at most (below: the low colour).
LOG10_Q_DECADES = 8.0
#: The kymograph's drawn width over its height (the layer's thickness): the file's own.
KYMOGRAPH_WIDTH = ASPECT


@dataclass(frozen=True)
class ViewSetup:
    """What the view of a run needs: its files, extent, ranges and the strain shown first."""

    run_dir: Path
    strains: tuple[float, ...]
    y_low: float
    length: float
    chi_range: tuple[float, float]
    log10_q_range: tuple[float, float]
    curves_range: tuple[float, float]
    strain: float


def _range(values: np.ndarray, decades: float | None = None) -> tuple[float, float]:
    """The range of the finite ``values`` (``log10_q`` is NaN where ``q = 0``); with ``decades``, its
    low end at most that far below the high end (a subnormal rate's log10 is below -300)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    low, high = float(finite.min()), float(finite.max())
    if decades is not None:
        low = max(low, high - decades)
    return (low, high) if high > low else (low - 0.5, high + 0.5)


#: The columns of ``history.csv`` the view reads.
_HISTORY_COLUMNS = ("strain", "stress", "band", "band_width", "band_contrast")


def _history(run_dir: Path) -> dict[str, np.ndarray] | None:
    """``history.csv`` as arrays (None where it cannot be read: the view then shows less)."""
    try:
        table = read_history(run_dir / HISTORY)
        return {name: np.asarray(table[name], dtype=float) for name in _HISTORY_COLUMNS if name in table}
    except (OSError, ValueError, KeyError, TypeError):
        return None


def shown_strain(history: dict[str, np.ndarray] | None, strains: tuple[float, ...], length: float) -> float:
    """The frame strain of the narrowest band in ``history.csv`` (rows with a band), else the last."""
    if history is None or "band_width" not in history:
        return strains[-1]
    width = history["band_width"]
    has = np.isfinite(width) & (width > 0.0) & (width < length * (1.0 - 1e-9))
    if "band" in history:
        has &= history["band"] > 0.5
    if "band_contrast" in history:
        has &= history["band_contrast"] >= 2.0
    has &= np.arange(width.size) < len(strains)
    if not np.any(has):
        return strains[-1]
    return strains[int(np.flatnonzero(has)[np.argmin(width[has])])]


def curves_range(history: dict[str, np.ndarray] | None) -> tuple[float, float]:
    """The axis of the stress and W/L curves: from 0 (or the lowest stress) to 1 (W/L's top) or a
    little above the highest stress."""
    stress = history.get("stress") if history is not None else None
    if stress is None or not np.any(np.isfinite(stress)):
        return 0.0, 1.0
    low, high = min(0.0, float(np.nanmin(stress))), float(np.nanmax(stress))
    return low, max(1.0, high + 0.05 * (high - low))


def prepare(run_dir: Path, strain: float | None = None) -> ViewSetup:
    """Check ``run_dir`` (a run directory), write its kymograph if missing or short, and gather
    what the view needs; ``InputError`` naming the file if it is not a run directory."""
    run_dir = Path(run_dir)
    pvd = run_dir / PVD
    try:
        entries, whole = read_pvd(pvd)
    except FileNotFoundError:
        if (run_dir / FIELDS_NC).is_file():  # a run with output.vtk = false: the store, no frames
            raise InputError(
                f"no fields.pvd (a run with output.vtk = false): `shearband export {run_dir} --vtk` writes it",
                source=str(run_dir),
            ) from None
        raise InputError("no fields.pvd: not a run directory", source=str(run_dir)) from None
    except ValueError as exc:
        raise InputError(str(exc), source=str(pvd)) from None
    if not entries and not whole:
        raise InputError("is malformed: not the collection of frames a run writes", source=str(pvd))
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
    history = _history(run_dir)
    if strain is None:
        strain = shown_strain(history, strains, length)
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
        curves_range(history),
        float(strain),
    )


def settings(setup: ViewSetup, resolution: tuple[int, int] = RESOLUTION) -> dict[str, Any]:
    """What the state needs of ``setup``'s run: its file names (:mod:`shearband.io.layout`), extent,
    colour ranges and the curves' axis, the strain shown first and the screenshot's size."""
    return {
        "run_dir": str(setup.run_dir.resolve()),
        "files": {"pvd": PVD, "history": HISTORY, "kymograph": KYMOGRAPH},
        "chi_range": list(setup.chi_range),
        "log10_q_range": list(setup.log10_q_range),
        "curves_range": list(setup.curves_range),
        "strain": setup.strain,
        "strain_span": [setup.strains[0], setup.strains[-1]],
        "length": setup.length,
        "y_low": setup.y_low,
        "strip": STRIP_WIDTH,
        "kymograph_scale": kymograph_scale(setup),
        "resolution": list(resolution),
    }


def script_text(setup: ViewSetup, resolution: tuple[int, int] = RESOLUTION) -> str:
    """The ParaView Python state of ``setup``'s run: the state's code (:data:`STATE`, package data)
    with the run's settings and the call of its ``main`` appended."""
    code = resources.files(__package__).joinpath(STATE).read_text(encoding="utf-8")
    return (
        f"{code.rstrip()}\n\n\n"
        "# The run this state shows (written by `shearband view`).\n"
        "import sys  # noqa: E402\n\n"
        f"SETTINGS = {pprint.pformat(settings(setup, resolution), sort_dicts=False)}\n\n"
        'main(SETTINGS, sys.argv[1:], globals().get("__file__"))\n'
    )


def kymograph_scale(setup: ViewSetup) -> float:
    """The factor the kymograph's x is its strain times (its ``strain_scale``: drawn
    :data:`KYMOGRAPH_WIDTH` as wide as the layer is thick; its axis is labelled in strain)."""
    scale = file_scale(setup.run_dir / KYMOGRAPH)
    if scale is None:
        raise InputError(
            "is not a kymograph this version wrote (no strain_scale)", source=str(setup.run_dir / KYMOGRAPH)
        )
    return scale


def write_script(setup: ViewSetup, resolution: tuple[int, int] = RESOLUTION) -> Path:
    """Write ``paraview_view.py`` beside the run's files; returns its path."""
    target = setup.run_dir / SCRIPT
    atomic.atomic_write_text(target, script_text(setup, resolution), follow=False)
    return target


def paraview_tools() -> dict[str, str | None]:
    """Where ``paraview``, ``pvpython``, ``pvbatch`` and ``xvfb-run`` are (None: not installed)."""
    return {name: shutil.which(name) for name in ("paraview", "pvpython", "pvbatch", "xvfb-run")}


def display_prefix(tools: dict[str, str | None], size: tuple[int, int] = RESOLUTION) -> list[str] | None:
    """What runs pvbatch with a display: nothing where there is one, else ``xvfb-run`` with a screen
    larger than ``size`` (None: neither).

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
    screen = f"-screen 0 {max(1920, size[0] + 64)}x{max(1200, size[1] + 64)}x24"
    return [str(tools["xvfb-run"]), "-a", "-n", str(_free_display(99 + os.getpid() % 4000)), "-s", screen]


def _free_display(start: int) -> int:
    """The first X display number from ``start`` with neither a lock file nor a socket: xvfb-run's
    ``-a`` looks at the lock files only, and a socket left by a server that died makes the new
    server fail to start while xvfb-run runs pvbatch all the same (it then aborts)."""
    for number in range(start, start + 1000):
        if not os.path.exists(f"/tmp/.X{number}-lock") and not os.path.exists(f"/tmp/.X11-unix/X{number}"):
            return number
    return start


def batch_command(
    script: Path, png: Path, tools: dict[str, str | None], size: tuple[int, int] = RESOLUTION
) -> list[str] | None:
    """The command that renders ``script``'s view into ``png`` with pvbatch (None: cannot)."""
    prefix = display_prefix(tools, size)
    if tools.get("pvbatch") is None or prefix is None:
        return None
    return [*prefix, str(tools["pvbatch"]), str(script), "--screenshot", str(png), "--size", f"{size[0]}x{size[1]}"]


#: The first bytes of every PNG file.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _is_png(path: Path) -> bool:
    """Whether the regular file ``path`` is empty or starts as a PNG file does (not followed if a link)."""
    try:
        head = atomic.read_own_bytes(path)[: len(PNG_SIGNATURE)]
    except OSError:
        return False
    return head in (b"", PNG_SIGNATURE)


def screenshot_target(text: str) -> Path:
    """``--screenshot PATH`` checked before anything is written: a path that does not exist yet (in a
    directory that does), or a regular PNG file this command may replace.  Anything else (a
    directory, device, pipe, socket, link, or a file that is not a PNG) is refused with one line
    (exit 2) and left as it is."""
    path = Path(text)
    if not text.strip():
        raise InputError("is empty: give the path of the PNG file to write", source="--screenshot")
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise InputError(f"cannot be checked ({exc.strerror or exc})", source=text) from None
    if info is not None:
        if stat.S_ISLNK(info.st_mode):
            raise InputError("is a symbolic link: give the path of a PNG file (a link is not replaced)", source=text)
        atomic.writable_target(path, follow=False)  # a directory, device, pipe or socket: one line
        if path.suffix.lower() != ".png" or not _is_png(path):
            raise InputError(
                "is a file that is not a PNG image: the screenshot replaces only a PNG file (give a new path)",
                source=text,
            )
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"cannot be written: the directory {str(parent)!r} does not exist", source=text)
    return path


def render_screenshot(
    setup: ViewSetup, script: Path, png: Path, tools: dict[str, str | None], size: tuple[int, int] = RESOLUTION
) -> str:
    """Render the view into ``png`` (checked by :func:`screenshot_target`): with pvbatch where it runs,
    else with pyvista, into a file beside ``png`` that is moved onto it once it is a whole PNG.
    Returns how it was rendered; ``InputError`` (one line) if neither could."""
    tmp = png.parent / atomic.temp_name(png.name, ".png")
    try:
        why = render_paraview(script, tmp, tools, size)
        how = "pvbatch"
        if why is not None:
            try:
                render_pyvista(setup, tmp, size)
            except ImportError as exc:
                raise InputError(
                    f"cannot render: {why}, and {import_failure('pyvista', RENDER_EXTRA, exc)}", source="--screenshot"
                ) from None
            how = f"pyvista, off screen: {why}"
        if not _is_png(tmp) or tmp.stat().st_size == 0:
            raise InputError(f"cannot render: {how} wrote no PNG image", source="--screenshot")
        screenshot_target(str(png))  # (still a new path or a PNG file)
        mode = stat.S_IMODE(os.lstat(png).st_mode) if png.exists() else None
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, png)
    finally:
        tmp.unlink(missing_ok=True)
    return how


def run_batch(command: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    """Run a pvbatch ``command`` (:func:`batch_command`), its output captured.  A pvbatch that
    aborts while it opens its window (the X server xvfb-run started not ready for it, seen now
    and then on an idle machine too) is started once more."""
    for _ in range(2):
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, check=False)
        if done.returncode == 0 or "OpenGLRenderWindow" not in done.stderr:
            break
        if "-n" in command:  # (the second time on another display: the first may be a dead one's)
            at = command.index("-n") + 1
            command = [*command[:at], str(_free_display(int(command[at]) + 1)), *command[at + 1 :]]
    return done


def render_paraview(
    script: Path, png: Path, tools: dict[str, str | None], size: tuple[int, int] = RESOLUTION
) -> str | None:
    """Render with pvbatch into ``png`` (a new path); None if done, else why not (one line)."""
    command = batch_command(script, png, tools, size)
    if command is None:
        return "pvbatch (or, without a display, xvfb-run) not found"
    try:
        done = run_batch(command)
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


def render_pyvista(setup: ViewSetup, png: Path, size: tuple[int, int] = RESOLUTION) -> None:
    """The view, rendered off screen with pyvista into ``png``: the strips and the kymograph as
    in ParaView, ``chi`` over ``y`` and the stress against strain."""
    import pyvista as pv

    run = setup.run_dir
    reader = pv.get_reader(str(run / PVD))
    reader.set_active_time_value(min(setup.strains, key=lambda e: abs(e - setup.strain)))
    frame = reader.read()[0]
    strains, y, fields, _ = read_kymograph(run / KYMOGRAPH)
    history = read_history(run / HISTORY)
    plotter = pv.Plotter(off_screen=True, shape=(2, 2), window_size=list(size), border=False)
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
        nan_color="black",
        clim=setup.log10_q_range,
        scalar_bar_args=_bar("log10 q"),
    )
    plotter.add_text(f"strain = {setup.strain:.4g}: chi | log10 q", font_size=12)
    plotter.view_xy()
    plotter.subplot(0, 1)
    scale = kymograph_scale(setup)
    grid = pv.RectilinearGrid(strains * scale, y, [0.0])
    grid.point_data["log10_q"] = fields["log10_q"].T.ravel()
    plotter.add_mesh(
        grid,
        scalars="log10_q",
        cmap="inferno",
        nan_color="black",
        clim=setup.log10_q_range,
        scalar_bar_args=_bar("log10 q"),
    )
    plotter.add_text("kymograph: log10 q over strain and y", font_size=12)
    plotter.show_bounds(  # labelled in strain (the grid is drawn stretched)
        grid="back",
        axes_ranges=[float(strains[0]), float(strains[-1]), float(y[0]), float(y[-1]), 0.0, 0.0],
        xtitle="strain",
        ytitle="y",
        font_size=10,
        fmt="%.3g",
    )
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
