"""The compiled cell functions over arrays, for everything but the layer kernel.

:func:`evaluate` broadcasts its inputs, runs one
:func:`~shearband.physics.cell.cell_pass` and returns its rows in the inputs'
shape.  The public functions of :mod:`~shearband.physics.rheology`,
:mod:`~shearband.physics.source`, :mod:`~shearband.physics.vft` and
:mod:`~shearband.physics.volume`, and through them the frames, trackers, the
homogeneous theory, FiPy and the postprocessing, read these rows: the
equations themselves are in :mod:`~shearband.physics.cell` alone.
"""

from __future__ import annotations

import numpy as np

from . import cell
from .chihat_table import chihat_table
from .params import Parameters

#: Modes that read the chihat table.
_TABLED = (cell.SOURCE, cell.INVERT)


def evaluate(
    mode: int,
    p: Parameters,
    a: np.ndarray | float | None = None,
    b: np.ndarray | float | None = None,
    pressure: tuple[np.ndarray, np.ndarray] | None = None,
    newton: bool = False,
    threads: int = 1,
) -> np.ndarray:
    """The ``cell.ROWS[mode]`` rows of ``mode`` at the broadcast inputs, shape ``(rows, *shape)``.

    ``a``, ``b`` as :func:`~shearband.physics.cell.cell_pass` reads them (``s`` and ``chi``
    for the rheology and the source); ``pressure``: ``(P, sqrt(P))`` of each cell (None:
    ``P = 1``); ``newton``: invert eq:vft by Newton's method everywhere (not the table);
    ``threads``: the rheology and the source on that many of numba's threads (the same numbers).
    """
    given = [np.asarray(x, dtype=float) for x in (a, b) if x is not None]
    if pressure is not None:
        given += [np.asarray(pressure[0], dtype=float), np.asarray(pressure[1], dtype=float)]
    shape = np.broadcast_shapes(*(x.shape for x in given))

    def col(x: np.ndarray | float | None) -> np.ndarray:
        if x is None:
            return cell.EMPTY
        v = np.asarray(x, dtype=float)
        return cell.column(v if v.shape == shape else np.broadcast_to(v, shape))

    table = cell.NO_TABLE
    if mode in _TABLED and not newton:
        t = chihat_table(p)
        table = (t.rows, t.seg_scale, t.seg_base, t.exact)
    ratio, root = (None, None) if pressure is None else pressure
    out = cell.run(mode, cell.constants(p), col(a), col(b), col(ratio), col(root), table, threads)
    return out.reshape((out.shape[0], *shape))
