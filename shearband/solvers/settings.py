"""What an integrator is told: one frozen settings object per concern.

* :class:`Tolerances`: the local-error test and the Newton iteration;
* :class:`StepControl`: the step-size loop of the controller;
* :class:`Sweeps`: the FiPy sweeps (read by the FiPy backend only);
* :class:`SolverSettings`: the three together, what a registered integrator is built from.

The default of every setting is written here once: the case schema
(:mod:`shearband.case.schema`) reads its ``[numerics]`` defaults from these
classes, and :meth:`shearband.case.specs.NumericsSpec.settings` turns a
validated case into a :class:`SolverSettings`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Tolerances:
    """The error test (weights ``atol + rtol |u|``) and Newton's stop and iteration cap."""

    rtol: float = 1e-4
    atol: float = 1e-8
    newton_tol: float = 1e-10
    max_newton: int = 12


@dataclass(frozen=True)
class StepControl:
    """Settings of the adaptive loop (``dt_fixed`` switches adaptivity off).

    ``dt_min``, ``dt_max``, ``dt_fixed`` and ``max_retries`` come from the
    case; ``safety``, ``grow``, ``shrink`` (the step-size factor's bounds) and
    ``explicit_blowup`` (the local error, x tolerance, at which a fixed
    explicit step counts as unstable) are the controller's own, and so is the
    regrowth cap after a rejection: once an attempt of size ``dt_r`` is
    rejected, the accepted steps that follow are at most ``regrowth_cap dt_r``,
    a bound that grows by ``regrowth_rate`` per accepted step and is lifted
    once it passes ``dt_r`` (``regrowth_cap = None``: no cap).  Failed attempts
    (chi <= 0, Newton, non-finite values) always set it; rejections by the
    error test only if ``cap_after_error``.
    """

    dt_min: float = 1e-12
    dt_max: float = np.inf
    dt_fixed: float | None = None
    max_retries: int = 20
    safety: float = 0.9
    grow: float = 4.0
    shrink: float = 0.2
    explicit_blowup: float = 1e4
    regrowth_cap: float | None = 0.8
    regrowth_rate: float = 1.1
    cap_after_error: bool = True


@dataclass(frozen=True)
class Sweeps:
    """The FiPy sweeps of one step (:mod:`shearband.solvers.fipy`).

    ``max_sweeps`` per step before it fails; ``sweep_tol`` bounds the sweep
    residual of the tight stop; ``sweep_fraction`` is the tolerance-relative
    stop (0: the tight stop only).
    """

    max_sweeps: int = 50
    sweep_tol: float = 1e-8
    sweep_fraction: float = 0.2

    def tight(self) -> Sweeps:
        """These sweeps with the tight stop only (``sweep_fraction = 0``)."""
        return Sweeps(max_sweeps=self.max_sweeps, sweep_tol=self.sweep_tol, sweep_fraction=0.0)


@dataclass(frozen=True)
class SolverSettings:
    """Everything a registered integrator is built from (:func:`shearband.solvers.registry.make_integrator`)."""

    tolerances: Tolerances = field(default_factory=Tolerances)
    control: StepControl = field(default_factory=StepControl)
    sweeps: Sweeps = field(default_factory=Sweeps)
