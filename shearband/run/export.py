"""The exports of an existing run, rebuilt from its store: ``shearband export RUN --vtk|--csv``.

A run directory's ``fields.nc`` holds every frame (:mod:`shearband.io.netcdf`);
:func:`export_run` writes its exports again from it: ``history.csv``
(``csv``) and the VTU/PVD series with the kymograph (``vtk``), also for a
run made with ``output.vtk = false``.  The directory is locked while it is
written, and kept as a run directory is: no link is followed, and only the
run's own files are written or removed.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError, one_line
from ..io.layout import FIELDS_NC, FRAMES_DIR, LOCK, MANIFEST, RUN_FILES, CorruptFile, read_manifest
from ..io.netcdf import FieldsDataset
from .files import exports
from .lock import RunLock
from .outcome import output_failure
from .ownership import check_out_dir, refuse_links, refuse_odd_kinds


def export_run(run_dir: str | Path, *, vtk: bool = True, csv: bool = True) -> list[Path]:
    """Write the exports of the run in ``run_dir`` again from its ``fields.nc``; returns the files
    written (frames, ``fields.pvd``, ``kymograph.vtr`` with ``vtk``; ``history.csv`` with ``csv``).

    Every record of ``fields.nc`` is exported; frame files of the run past them
    are removed.  Raises :class:`~shearband.errors.InputError` (exit 2) if
    ``run_dir`` is not a run directory of shearband (no manifest, a link where
    a run's file goes, another process writing it) or its ``fields.nc`` is
    missing or unreadable, :class:`~shearband.errors.OutputFailed` (exit 4)
    if a file cannot be written.
    """
    run_dir = Path(run_dir)
    check_out_dir(run_dir)
    if not run_dir.is_dir():
        raise InputError("is not a run directory (no such directory)", source=str(run_dir))
    refuse_links(run_dir, (*RUN_FILES, MANIFEST, LOCK, FRAMES_DIR))
    refuse_odd_kinds(run_dir, (*RUN_FILES, MANIFEST, LOCK), (FRAMES_DIR,))
    try:
        manifest = read_manifest(run_dir)
    except CorruptFile as exc:
        raise InputError(f"{exc}; not a run directory to export") from None
    if manifest is None:
        raise InputError(f"was not written by shearband run (no {MANIFEST})", source=str(run_dir))
    with RunLock(run_dir):
        try:
            store = FieldsDataset.existing(run_dir / FIELDS_NC)
        except ValueError as exc:
            raise InputError(f"cannot export: {one_line(str(exc))}", source=str(run_dir)) from None
        planned = manifest.get("frames")
        limit = planned if isinstance(planned, int) and not isinstance(planned, bool) else store.records
        written: list[str] = []
        try:
            for export in exports(run_dir, store.layout, vtk=vtk, csv=csv, limit=max(limit, store.records)):
                written += export.sync(store, store.records, force=True)
        except ValueError as exc:
            raise InputError(f"cannot export: {one_line(str(exc))}", source=str(run_dir / FIELDS_NC)) from None
        except OSError as exc:
            raise output_failure(exc) from None
    return [run_dir / name for name in written]
