"""What one frame's files cost: a ``fields.nc`` record (packed here, and through the netCDF library) and a VTU frame.

::

    python postprocess/benchmark_output.py --out DIR [--cells 200 3200] [--frames 40]

For each N, side by side in this one process, ``--frames`` frames of a
run's columns (every ``history.csv`` column of a frame, as numbers) and
every cell field (random values), written alternately by:

* ``fields.nc, packed``: :meth:`shearband.io.netcdf.FieldsDataset.append`
  as a run has it (the record's bytes packed here, written with the record
  count, fsynced);
* ``fields.nc, library``: the same writer made to write every record
  through the netCDF library (the way before the packing), fsynced;
* ``VTU frame``: :meth:`shearband.io.vtk.FieldWriter.write_frame` with the
  frame's columns as its scalars (the frame file written aside and renamed,
  the ``.pvd`` index rewritten).

Prints the mean wall time per frame of each and the library / packed
ratio, with the load before and after; writes ``DIR/benchmark_output.csv``.
The two netCDF files are checked to be byte for byte equal.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import load_text, write_table

from shearband.io.netcdf import FieldsDataset, Layout
from shearband.io.units import COLUMNS, FIELDS
from shearband.io.vtk import FieldWriter

WRITERS = ("fields.nc, packed", "fields.nc, library", "VTU frame")


def frame(k: int, cells: int, names: list[str], rng: np.random.Generator) -> tuple[dict, dict]:
    values = {name: float(rng.random()) for name in names}
    values.update({"frame": k, "strain": 1e-3 * (k + 1), "band": bool(k % 2)})
    return values, {name: rng.random(cells) for name in FIELDS}


def measure(cells: int, frames: int) -> dict[str, float]:
    faces = np.linspace(0.0, 50.0, cells + 1)
    names = [n for n in COLUMNS if n not in ("frame", "band")]
    columns = {"frame": "i4", "band": "i1", **dict.fromkeys(names, "f8")}
    layout = Layout(faces, tuple(FIELDS), columns, {"title": "benchmark_output"})
    rng = np.random.default_rng(0)
    records = [frame(k, cells, names, rng) for k in range(frames)]
    total = dict.fromkeys(WRITERS, 0.0)
    with tempfile.TemporaryDirectory(prefix="shearband-output-") as tmp:
        packed = FieldsDataset(Path(tmp) / "packed.nc", layout)
        library = FieldsDataset(Path(tmp) / "library.nc", layout)
        library._template = None  # every record through the netCDF library
        vtu = FieldWriter(Path(tmp) / "run", faces)
        for k, (values, fields) in enumerate(records):
            scalars = {n: v for n, v in values.items() if n not in ("time", "strain", "stress")}  # as a run has them
            writes = {
                "fields.nc, packed": (packed.append, (values, fields)),
                "fields.nc, library": (library.append, (values, fields)),
                "VTU frame": (vtu.write_frame, (k, float(k), values["strain"], 0.5, fields, scalars)),
            }
            for name, (write, arguments) in writes.items():
                start = time.perf_counter()
                write(*arguments)
                total[name] += time.perf_counter() - start
        same = (Path(tmp) / "packed.nc").read_bytes() == (Path(tmp) / "library.nc").read_bytes()
    assert same, "the packed file differs from the library's"
    return {name: total[name] / frames for name in WRITERS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--cells", type=int, nargs="+", default=[200, 3200], metavar="N")
    parser.add_argument("--frames", type=int, default=40, help="frames per writer (default 40)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    before = os.getloadavg()
    rows = [{"cells": n, **measure(n, args.frames)} for n in args.cells]
    after = os.getloadavg()
    print(
        f"mean wall time per frame (ms), {args.frames} frames; {os.cpu_count()} cores, load "
        f"{load_text(before)} before, {load_text(after)} after"
    )
    print(f"{'N':>6} " + " ".join(f"{w:>19}" for w in WRITERS) + f" {'library / packed':>17}")
    for r in rows:
        print(
            f"{r['cells']:>6} "
            + " ".join(f"{1e3 * r[w]:>19.2f}" for w in WRITERS)
            + f" {r['fields.nc, library'] / r['fields.nc, packed']:>17.1f}"
        )
    print("the packed and the library's fields.nc are byte for byte equal")
    write_table(
        args.out / "benchmark_output.csv",
        rows,
        f"mean wall seconds per frame; load {load_text(before)} before, {load_text(after)} after",
    )
    print(f"wrote {args.out / 'benchmark_output.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
