"""The 1D layer: finite-volume semi-discretization of chi(y, t) and s(t).

Unknowns ``u = [chi_0, ..., chi_{N-1}, s]`` on N cells of width
``dy = L/N`` (cell centres ``y_i = (i + 1/2) dy``).  The system is written
as ``M du/dt = F(u, t)`` with a diagonal mass ``M``::

    c0 dchi_i/dt = S(s, chi_i)                                       (source, see shearband.physics.source)
                   + [D_{i+1/2} (chi_{i+1} - chi_i) - D_{i-1/2} (chi_i - chi_{i-1})] / dy^2
    M_s ds/dt    = scale (q_b - <q>)                                 (the loading, see shearband.model.loading)

with ``<q>`` the layer average of ``q(s, chi_i)``.  Face diffusivities are
the arithmetic mean of the neighbouring cells' ``ell^2 |q|``::

    D_{i+1/2} = ell^2 (|q_i| + |q_{i+1}|) / 2,      D_{-1/2} = D_{N-1/2} = 0 (no-flux walls).

Where nothing flows nothing diffuses, so a band edge stays sharp.  The
Jacobian ``dF/du`` is tridiagonal in chi plus a dense column (d/ds) and a
dense row (the stress equation): see :class:`BorderedMatrix`.  The
equations are those of ``docs/model.md`` ("The layer equations").

Under an overburden ``G`` (:mod:`shearband.model.overburden`) the pressure is
``p(y) = p_w [1 + G (L - y)/L]``; ``q``, ``S`` and ``D`` above are then each
cell's in units of ``p_w`` and ``tau_w``: ``q = sqrt(P) q_loc(s/P, chi)``,
``S = sqrt(P) S_loc(s/P, chi)``, ``D = ell^2 |q|`` (``P = p(y)/p_w``), and
the Jacobian follows by the chain rule.  ``G = 0`` is the uniform layer bit
for bit.

An optional ``forcing(t) -> (f_chi, f_s)`` is added to ``F``; it is how the
method of manufactured solutions makes a chosen field exact.

``F`` and ``dF/du`` come from the compiled kernel of :mod:`shearband.model.kernel`
(the cells on one thread or shared among ``threads``, then the faces);
:meth:`LayerModel.flow`, :meth:`~LayerModel.rates` and
:meth:`~LayerModel.source_terms` from the same compiled cell functions over
arrays (:mod:`shearband.physics.arrays`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import StepFailed
from ..physics import cell
from ..physics.chihat_table import chihat_table
from ..physics.params import Parameters
from ..physics.rheology import LocalState
from ..physics.source import SourceTerms
from . import kernel as compiled
from .bordered import BorderedMatrix
from .grid import Grid
from .loading import Loading
from .overburden import Overburden

Forcing = Callable[[float], tuple[np.ndarray, float]]

#: How ``F`` and ``dF/du`` are evaluated (``numerics.kernel``): the compiled kernel, the one there is.
KERNELS: tuple[str, ...] = ("compiled",)
#: ``numerics.threads`` that lets the layer's size decide (:func:`~shearband.model.kernel.resolve_threads`).
AUTO_THREADS = "auto"
_NO_BLOCK = np.empty(0)


class LayerModel:
    """Rate ``F(u, t)``, Jacobian and mass of the layer (no time stepping here).

    Parameters
    ----------
    params : Parameters
    grid : Grid
    loading : Loading
        The drive (:class:`~shearband.model.loading.ElasticLoading` or
        :class:`~shearband.model.loading.RigidLoading`): the stress row.
    c0, ell : float
        Heat capacity of chi and the diffusion length (grain diameters).
    forcing : callable, optional
        Manufactured source added to ``F``.
    source : bool
        Include the noise-coupling source (off only to study transport alone).
    diffusivity : float, optional
        A constant ``D`` in place of ``ell^2 |q|`` (for checks against the
        analytic solutions of linear diffusion).
    overburden : float
        ``G``: the pressure grows from ``p_w`` at the moving wall ``y = L`` to
        ``p_w (1 + G)`` at ``y = 0`` (0: uniform).
    kernel : str
        ``"compiled"``, the one evaluation (:data:`KERNELS`).
    threads : int or "auto"
        Threads the kernel's cell pass shares the cells among
        (:func:`~shearband.model.kernel.resolve_threads`); :attr:`threads` is the
        number resolved at set-up.
    """

    def __init__(
        self,
        params: Parameters,
        grid: Grid,
        loading: Loading,
        c0: float = 1.0,
        ell: float = 1.0,
        forcing: Forcing | None = None,
        source: bool = True,
        diffusivity: float | None = None,
        overburden: float = 0.0,
        kernel: str = "compiled",
        threads: int | str = AUTO_THREADS,
    ):
        if not isinstance(loading, Loading):
            raise TypeError(f"loading must be a Loading, got {type(loading).__name__}")
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
        counted = isinstance(threads, int) and not isinstance(threads, bool) and threads >= 1
        if not (threads == AUTO_THREADS or counted):
            raise ValueError(f"threads must be {AUTO_THREADS!r} or an integer >= 1, got {threads!r}")
        self.params = params
        self.grid = grid
        self.loading = loading
        self.c0 = float(c0)
        self.ell = float(ell)
        self.forcing = forcing
        self.source_on = source
        self.diffusivity = diffusivity
        #: ``P = p(y_i)/p_w`` and ``sqrt(P)`` at the cell centres
        self.pressure = Overburden.across(grid, overburden)
        n = grid.cells
        self.mass = np.full(n + 1, self.c0)
        self.mass[n] = loading.mass
        #: rows with a time derivative (the rigid stress row is algebraic)
        self.differential = self.mass > 0.0
        self.rate_evaluations = 0
        self.jacobian_evaluations = 0
        #: the evaluation in use (summary.json ``run.kernel``)
        self.kernel = "compiled"
        #: threads of the kernel's cell pass, resolved once from ``threads`` and N
        self.threads = compiled.resolve_threads(threads, n)
        self._packed: tuple | None = None
        self._cells = np.zeros((compiled.ROWS, n))
        self._s_cells = np.empty(n)

    @property
    def q_b(self) -> float:
        return self.loading.q_b

    @property
    def size(self) -> int:
        return self.grid.cells + 1

    def split(self, u: np.ndarray) -> tuple[np.ndarray, float]:
        return u[:-1], float(u[-1])

    def check(self, u: np.ndarray) -> None:
        """Raise :class:`StepFailed` if ``u`` is not a physical state."""
        if not np.all(np.isfinite(u)):
            raise StepFailed("non-finite values")
        if np.any(u[:-1] <= 0.0):
            raise StepFailed("compactivity left chi > 0")
        self.loading.check(u[:-1], self.params, pressure=self.pressure)

    @property
    def overburden(self) -> float:
        """``G`` of ``p(y) = p_w [1 + G (L - y)/L]``."""
        return self.pressure.gradient

    # -- the pieces of F ---------------------------------------------------
    def flow(self, s: float, chi: np.ndarray) -> LocalState:
        """The local rheology of each cell at the stress ``s``, ``q`` in units of ``1/tau_w``."""
        return self.pressure.flow(s, chi, self.params, self.threads)

    def rates(self, s: float, chi: np.ndarray) -> np.ndarray:
        """``q`` of every cell per ``tau_w``: the ``q`` of :meth:`flow`."""
        return self.flow(s, chi).q

    def source_terms(self, s: float, chi: np.ndarray) -> SourceTerms:
        """The noise-coupling source and its derivatives (zero when ``source`` is off)."""
        src = self.pressure.source(s, chi, self.params, self.threads)
        if self.source_on:
            return src
        zero = np.zeros_like(chi)
        return SourceTerms(zero, zero, zero, src.chihat, src.local)

    def face_diffusivity(self, aq: np.ndarray) -> np.ndarray:
        """``D`` on the N-1 interior faces: the mean of the neighbours' ``ell^2 |q|``."""
        if self.diffusivity is not None:
            return np.full(aq.size - 1, self.diffusivity)
        return 0.5 * self.ell**2 * (aq[:-1] + aq[1:])

    def _force(self, out: np.ndarray, t: float) -> None:
        if self.forcing is not None:
            f_chi, f_s = self.forcing(t)
            out[:-1] += f_chi
            out[-1] += f_s

    def _kernel_inputs(self) -> tuple:
        """The kernel's constants and table for the current parameters (rebuilt when they change)."""
        key = (self.params, self.ell, self.grid.dy, self.diffusivity)
        packed = self._packed
        if packed is None or packed[0][0] is not key[0] or packed[0][1:] != key[1:]:
            table = chihat_table(self.params)
            c = compiled.constants(cell.constants(self.params), self.ell, self.grid.dy, self.diffusivity)
            packed = (key, (c, (table.rows, table.seg_scale, table.seg_base, table.exact)))
            self._packed = packed
        return packed[1]

    def _run_kernel(
        self, chi: np.ndarray, s: float, f: np.ndarray, jacobian: bool, blocks: tuple[np.ndarray, ...]
    ) -> tuple[float, float]:
        """The compiled kernel into ``f`` (and ``blocks``: lower, diag, upper, column, dq/dchi),
        its cells on :attr:`threads`; returns the kernel's sums."""
        if not (chi.flags.c_contiguous and chi.flags.writeable and chi.dtype == np.float64):
            chi = cell.column(chi)
        cells = self._cells
        if self.source_on:
            mode = cell.LAYER
        else:
            mode = cell.RHEOLOGY
            cells[cell.VALUE :] = 0.0
        c, table = self._kernel_inputs()
        s_cells = self._s_cells
        s_cells.fill(s)
        p = self.pressure
        return compiled.layer_kernel(
            self.threads, mode, chi, s_cells, p.ratio, p.root, c, table, cells, f, jacobian, blocks
        )

    def rate(self, u: np.ndarray, t: float) -> np.ndarray:
        """``F(u, t)``: the right-hand side of ``M du/dt = F`` (no derivative is computed)."""
        self.rate_evaluations += 1
        chi, s = self.split(u)
        out = np.empty(self.size)
        sum_q, _ = self._run_kernel(chi, s, out[:-1], False, (_NO_BLOCK,) * 5)
        out[-1] = self.loading.stress_rate(sum_q / chi.size)
        self._force(out, t)
        return out

    def rate_and_jacobian(self, u: np.ndarray, t: float) -> tuple[np.ndarray, BorderedMatrix]:
        """``F(u, t)`` and ``dF/du`` as a :class:`BorderedMatrix`.

        With ``a_i = ell^2 sign(q_i) dq_i/dchi_i``, ``b_i = ell^2 sign(q_i) dq_i/ds``
        and ``g_{i+1/2} = chi_{i+1} - chi_i``::

            dDiv_i/dchi_{i+1} = (a_{i+1} g_{i+1/2} / 2 + D_{i+1/2}) / dy^2
            dDiv_i/dchi_{i-1} = (D_{i-1/2} - a_{i-1} g_{i-1/2} / 2) / dy^2
            dDiv_i/dchi_i     = (a_i (g_{i+1/2} - g_{i-1/2}) / 2 - D_{i+1/2} - D_{i-1/2}) / dy^2
            dDiv_i/ds         = ((b_i + b_{i+1}) g_{i+1/2} - (b_{i-1} + b_i) g_{i-1/2}) / (2 dy^2)

        and the stress row ``scale (q_b - <q>)`` gives ``-scale dq_i/dchi_i / N``
        and ``-scale <dq/ds>``.
        """
        self.rate_evaluations += 1
        self.jacobian_evaluations += 1
        chi, s = self.split(u)
        n = chi.size
        scale = self.loading.scale
        out = np.empty(self.size)
        lower, diag, upper, column, dq_dchi = np.empty((5, n))
        sum_q, sum_dq_ds = self._run_kernel(chi, s, out[:-1], True, (lower, diag, upper, column, dq_dchi))
        out[-1] = self.loading.stress_rate(sum_q / n)
        self._force(out, t)
        return out, BorderedMatrix(lower, diag, upper, column, -scale * dq_dchi / n, -scale * (sum_dq_ds / n))

    # -- the stress row solved at fixed chi ----------------------------------
    def stress_of_step(self, chi: np.ndarray, s_old: float, s_guess: float, h: float, t: float) -> float:
        """The stress solving the stress row of an implicit step at fixed ``chi``.

        ``M_s (s - s_old) = h F_s(s, chi, t)``; for rigid loading (``M_s = 0``)
        the stress that carries ``q_b`` plus the row's forcing, whatever ``h``.
        """
        extra = float(self.forcing(t)[1]) if self.forcing is not None else 0.0
        return self.loading.stress(
            chi, self.params, s_old, s_guess, h if self.loading.mass else 1.0, extra, self.pressure
        )
