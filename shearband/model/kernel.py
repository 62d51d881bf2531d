"""The layer kernel: the chi rows of ``F`` and the Jacobian blocks, in two compiled passes.

The cell pass is :func:`~shearband.physics.cell.cell_pass` (each cell on its
own: the rheology, ``w = 1/chihat``, the source, at the cell's pressure; the
equations of :mod:`shearband.physics.cell`), on one thread, or
:func:`~shearband.physics.cell.cell_pass_threaded` with the cells shared
among numba's threads (``numerics.threads``: :func:`resolve_threads`).  The
face pass then walks the faces in order on one thread: the diffusivities,
fluxes and their derivatives of
:meth:`~shearband.model.layer.LayerModel.rate_and_jacobian`, and the sums
``sum_i q_i``, ``sum_i dq_i/ds`` of the stress row, which the caller fills
(with a manufactured forcing).  So the result does not depend on the number
of threads, and each pass is compiled only when a run calls it.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import InputError
from ..physics import cell
from ..physics.cell import cell_pass, cell_pass_threaded, signum
from ..physics.jit import config, get_num_threads, jit, set_num_threads, source_file

# The layer's constants, after the physics' own (cell.constants).
DIFFUSIVITY, ELL2, HALF_ELL2, INV_DY2 = range(cell.SIZE, cell.SIZE + 4)
SIZE = cell.SIZE + 4
#: Rows of the cell pass the faces read.
ROWS = cell.ROWS[cell.SOURCE]

#: ``numerics.threads = "auto"``: the cells are shared among threads from this many cells on.
AUTO_THREAD_CELLS = 2000

_limit: int | None = None
_depends = (source_file("shearband.physics.cell"),)
_jit = jit(depends=_depends, error_model="numpy", nogil=True)


def constants(c: np.ndarray, ell: float, dy: float, diffusivity: float | None) -> np.ndarray:
    """The kernel's scalar inputs: the cell constants ``c``, then the transport (``ell``, a
    constant ``D`` or NaN) and ``1/dy^2`` (read-only)."""
    k = np.empty(SIZE)
    k[: cell.SIZE] = c
    k[DIFFUSIVITY] = np.nan if diffusivity is None else float(diffusivity)
    k[ELL2] = ell**2
    k[HALF_ELL2] = 0.5 * ell**2
    k[INV_DY2] = 1.0 / dy**2
    k.flags.writeable = False
    return k


def available_threads() -> int:
    """The threads a cell pass may have in this process: numba's (``NUMBA_NUM_THREADS``, by
    default the cores) within :func:`limit_kernel_threads`."""
    count = int(config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    return count if _limit is None else max(1, min(count, _limit))


def idle_cores() -> int:
    """Cores this process may use that no other process kept busy over the last minute: the
    cores less the 1-minute load average, rounded (all of them where the system gives no load)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return cores
    return max(1, min(cores, int(cores - load + 0.5)))


def limit_kernel_threads(count: int) -> None:
    """At most ``count`` threads (at least one) for every cell pass of this process from now on
    (a sweep worker's share of the cores): ``numerics.threads`` is clipped to it."""
    global _limit
    _limit = max(1, int(count))


def resolve_threads(setting: int | str, cells: int) -> int:
    """The threads of a layer of ``cells`` cells under ``numerics.threads = setting``.

    ``"auto"``: one thread below :data:`AUTO_THREAD_CELLS` cells, where a cell
    pass is too short for threads to pay for waking up, and from there on the
    available threads (:func:`available_threads`) that are idle at set-up
    (:func:`idle_cores`): a thread waiting for a core another process holds
    makes the pass cost more than one thread would.  A number is clipped to the
    available threads.  More than one thread starts numba's threading layer
    here, so a layer it cannot load is said at set-up (:class:`InputError`
    naming ``NUMBA_THREADING_LAYER``), not in a step.
    """
    available = available_threads()
    if setting == "auto":
        threads = 1 if cells < AUTO_THREAD_CELLS else min(available, idle_cores())
    else:
        threads = max(1, min(int(setting), available))
    if threads > 1:
        try:
            get_num_threads()
        except (ValueError, ImportError, RuntimeError) as err:
            raise InputError(
                f"numba cannot start its threads ({' '.join(str(err).split())})",
                key="NUMBA_THREADING_LAYER",
                source="environment",
            ) from None
    return threads


@_jit
def faces(
    chi: np.ndarray,
    c: np.ndarray,
    cells: np.ndarray,
    f: np.ndarray,
    jacobian: bool,
    lower: np.ndarray,
    diag: np.ndarray,
    upper: np.ndarray,
    column: np.ndarray,
    dq_dchi: np.ndarray,
) -> tuple:
    """The face pass over the rows of the cell pass, ``cells``: the face ``i+1/2`` completes
    cell ``i``; the sums of ``div``, ``diag``, ``column`` and ``q`` in order, on one thread."""
    n = chi.size
    const_d = c[DIFFUSIVITY]
    constant = not math.isnan(const_d)
    inv_dy2, ell2, half_ell2 = c[INV_DY2], c[ELL2], c[HALF_ELL2]
    sum_q = 0.0
    sum_dq_ds = 0.0
    # cell i-1 (previous) carried into the next iteration
    p_value = p_dchi = p_ds = p_aq = p_a = p_b = 0.0
    value = d_chi = d_s = aq = a = b = 0.0
    p_div = 0.0  # -flux of the face left of the previous cell
    p_left = 0.0  # its diag term from the left face
    p_col = 0.0  # its column term from the left face
    for i in range(n + 1):
        if i < n:
            value, d_chi, d_s = cells[cell.VALUE, i], cells[cell.D_CHI, i], cells[cell.D_S, i]
            q, dqc, dqs = cells[cell.Q, i], cells[cell.DQ_DCHI, i], cells[cell.DQ_DS, i]
            sum_q += q
            sum_dq_ds += dqs
            aq = abs(q)
            sign = 0.0 if constant else signum(q)
            a = ell2 * sign * dqc
            b = ell2 * sign * dqs
            if jacobian:
                dq_dchi[i] = dqc
        if i == 0:
            pass
        elif i < n:  # the face between cells i-1 and i completes cell i-1
            grad = chi[i] - chi[i - 1]
            d_face = const_d if constant else half_ell2 * (p_aq + aq)
            flux = d_face * grad
            f[i - 1] = p_value + (p_div + flux) * inv_dy2
            if jacobian:
                upper[i - 1] = (0.5 * a * grad + d_face) * inv_dy2
                lower[i] = (d_face - 0.5 * p_a * grad) * inv_dy2
                right = (0.5 * p_a * grad - d_face) * inv_dy2
                diag[i - 1] = (p_dchi + right) + p_left if i > 1 else p_dchi + right
                face_b = 0.5 * (p_b + b) * grad * inv_dy2
                column[i - 1] = (p_ds + face_b) - p_col if i > 1 else p_ds + face_b
                p_left = (-0.5 * a * grad - d_face) * inv_dy2
                p_col = face_b
            p_div = -flux
        else:  # the last cell: no face on its right (a no-flux wall)
            f[n - 1] = p_value + p_div * inv_dy2
            if jacobian:
                upper[n - 1] = 0.0
                lower[0] = 0.0
                diag[n - 1] = p_dchi + p_left if n > 1 else p_dchi
                column[n - 1] = p_ds - p_col if n > 1 else p_ds
        if i < n:
            p_value, p_dchi, p_ds, p_aq, p_a, p_b = value, d_chi, d_s, aq, a, b
    return sum_q, sum_dq_ds


def layer_kernel(
    threads: int,
    mode: int,
    chi: np.ndarray,
    s: np.ndarray,
    ratio: np.ndarray,
    root: np.ndarray,
    c: np.ndarray,
    table: tuple[np.ndarray, ...],
    cells: np.ndarray,
    f: np.ndarray,
    jacobian: bool,
    blocks: tuple[np.ndarray, ...],
) -> tuple[float, float]:
    """Fill ``f`` (the chi rows of ``F``) and, with ``jacobian``, the ``blocks`` (lower, diag,
    upper, column, dq/dchi: N entries each, not touched without ``jacobian``); return
    ``(sum_i q_i, sum_i dq_i/ds)``.

    ``s``: the stress of every cell (N entries); ``mode``: ``cell.LAYER``, or
    ``cell.RHEOLOGY`` without the source (whose rows of ``cells``, ``(ROWS, N)``, must
    then hold zeros); ``threads``: one (:func:`~shearband.physics.cell.cell_pass`) or more
    (:func:`~shearband.physics.cell.cell_pass_threaded`, on as many of numba's threads).
    """
    if threads == 1:
        cell_pass(mode, s, chi, ratio, root, c, *table, cells)
        return faces(chi, c, cells, f, jacobian, *blocks)
    if get_num_threads() != threads:  # (numba's count is the calling thread's; reading it is cheaper)
        set_num_threads(threads)
    cell_pass_threaded(mode, s, chi, ratio, root, c, *table, cells)
    return faces(chi, c, cells, f, jacobian, *blocks)
