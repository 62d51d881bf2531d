"""The resolved sections of a validated case, as frozen dataclasses."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..solvers.settings import SolverSettings, StepControl, Sweeps, Tolerances


@dataclass(frozen=True)
class LayerSpec:
    """The layer: width ``L`` (grain diameters), ``cells`` N, ``resolve``.

    A uniform layer (no seed, no noise) is integrated as one cell unless
    ``resolve`` is true (see :attr:`Case.effective_cells`).
    """

    width: float
    cells: int
    resolve: bool
    #: ``G`` of ``p(y) = p_w [1 + G (L - y)/L]`` (``layer.overburden``, or from ``experiment.gravity``)
    overburden: float = 0.0


@dataclass(frozen=True)
class LoadingSpec:
    """The drive: nominal rate ``q`` (= q_b, always resolved), ``mode``
    (``"elastic"`` or ``"rigid"``), modulus ``mu``, initial stress
    ``s_initial``, final nominal ``strain``; ``omega`` (rad/s) when the rate
    came from the experiment's rotation rate, and ``q_source`` (``"q"`` or
    ``"omega"``)."""

    q: float
    mode: str
    mu: float
    s_initial: float
    strain: float
    omega: float | None = None
    q_source: str = "q"

    @property
    def rigid(self) -> bool:
        return self.mode == "rigid"


@dataclass(frozen=True)
class ExperimentSpec:
    """Physical numbers converting a rotation rate to ``q`` (SI units)."""

    grain_size: float
    grain_density: float
    pressure: float
    cell_radius: float
    band_height: float
    #: m/s^2 (None: no overburden from the grains' weight)
    gravity: float | None = None
    #: the packing fraction phi of the grains' weight
    packing_fraction: float = 0.6

    @property
    def tau(self) -> float:
        """Time unit ``tau = grain_size * sqrt(grain_density / pressure)``, s."""
        return self.grain_size * math.sqrt(self.grain_density / self.pressure)

    def q_from_omega(self, omega: float) -> float:
        """``q = tau * cell_radius * omega / band_height``."""
        return self.tau * self.cell_radius * omega / self.band_height

    def overburden(self, width: float) -> float:
        """``G = phi rho_G g (L a) / p`` of a layer ``width = L`` grain diameters thick
        (``L a`` its thickness in m): the weight of the layer over the wall's pressure."""
        gravity = 0.0 if self.gravity is None else self.gravity
        return self.packing_fraction * self.grain_density * gravity * width * self.grain_size / self.pressure


@dataclass(frozen=True)
class TransportSpec:
    """Diffusion of chi: prefactor ``c0`` and length ``ell``."""

    c0: float
    ell: float


@dataclass(frozen=True)
class NumericsSpec:
    """The ``[numerics]`` section; ``stepper`` is resolved (never None).  Times
    are in units of tau; ``dt`` set means a fixed step.  :meth:`settings`
    groups the solver's keys as the integrator takes them."""

    backend: str
    stepper: str
    rtol: float
    atol: float
    dt: float | None
    dt_initial: float | None
    dt_min: float
    dt_max: float | None
    newton_tol: float
    max_newton: int
    max_sweeps: int
    sweep_tol: float
    sweep_fraction: float
    max_retries: int
    #: wall-clock seconds a run or resume may take before it stops, resumable (None: no limit)
    max_wall: float | None = None
    #: the rate's evaluation: ``"compiled"``, the one there is
    kernel: str = "compiled"
    #: threads of the kernel's cell pass: ``"auto"`` (chosen from N at set-up) or a number
    threads: int | str = "auto"

    @property
    def adaptive(self) -> bool:
        """Whether the step size is adapted (no fixed ``dt``)."""
        return self.dt is None

    def settings(self) -> SolverSettings:
        """What the integrator is built from: tolerances, step control and (FiPy) sweeps."""
        return SolverSettings(
            tolerances=Tolerances(
                rtol=self.rtol, atol=self.atol, newton_tol=self.newton_tol, max_newton=self.max_newton
            ),
            control=StepControl(
                dt_min=self.dt_min,
                dt_max=self.dt_max if self.dt_max is not None else np.inf,
                dt_fixed=self.dt,
                max_retries=self.max_retries,
            ),
            sweeps=Sweeps(max_sweeps=self.max_sweeps, sweep_tol=self.sweep_tol, sweep_fraction=self.sweep_fraction),
        )


@dataclass(frozen=True)
class OutputSpec:
    """Output cadence: ``every`` and ``checkpoint_every`` in nominal strain,
    ``checkpoint_wall`` in wall-clock seconds; ``strains``: extra frames at
    exactly these nominal strains (sorted, each in (0, strain]); ``vtk``:
    whether the VTU/PVD frames and the kymograph are written."""

    every: float
    checkpoint_every: float
    checkpoint_wall: float
    strains: tuple[float, ...] = ()
    vtk: bool = True


@dataclass(frozen=True)
class InitialSpec:
    """Initial profile: ``chi`` + Gaussian seed (``perturbation``, ``center``,
    ``width``) + uniform noise of amplitude ``noise`` drawn with ``seed``
    (the case's ``[initial]`` section)."""

    chi: float
    perturbation: float
    center: float
    width: float
    noise: float
    seed: int
