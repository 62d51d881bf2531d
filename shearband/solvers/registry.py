"""Every integrator of the layer, registered by backend and name.

A case picks one with ``[numerics] backend`` and ``stepper``; the case
schema reads the valid names, defaults and restrictions from here, so a new
scheme is one class with a ``@register(backend)`` decorator::

    @register("native")
    class MyScheme(Stepper):
        name = "my_scheme"
        ...

A one-step scheme (a :class:`~shearband.solvers.base.Stepper`) is driven by
the step :class:`~shearband.solvers.controller.Controller`; an integrator
with a loop of its own (scipy's BDF) registers a ``build`` of its own.
Modules whose import is slow (FiPy) are imported only when built; the
native one-step schemes register when :mod:`shearband.solvers` is imported.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from ..model.layer import LayerModel
from .controller import Controller, SolverState, StepControl


class Integrator(Protocol):
    """What the run loop needs from an integrator."""

    def initial_state(self, t: float, u: np.ndarray, dt: float) -> SolverState: ...

    def advance_to(self, state: SolverState, t_end: float,
                   on_step: Callable[[SolverState], None] | None = None) -> SolverState: ...


@dataclass(frozen=True)
class Options:
    """Settings every integrator may read (from ``[numerics]``)."""

    rtol: float = 1e-4
    atol: float = 1e-8
    newton_tol: float = 1e-10
    max_newton: int = 12
    max_sweeps: int = 50
    sweep_tol: float = 1e-8
    #: FiPy: adaptive sweeps stop at this fraction of the error tolerance (0: tight, at sweep_tol)
    sweep_fraction: float = 0.2


@dataclass(frozen=True)
class Entry:
    """One registered integrator."""

    backend: str
    name: str
    order: int
    build: Callable[[LayerModel, Options, StepControl], Integrator] = field(repr=False)
    #: loadings it supports (``loading.mode``)
    loadings: tuple[str, ...] = ("elastic", "rigid")
    #: whether it can take a fixed step (``numerics.dt``)
    fixed_step: bool = True
    #: whether it is the backend's default
    default: bool = False
    summary: str = ""
    #: the one-step scheme (a Stepper class) when the step controller drives it
    scheme: type | None = None


REGISTRY: dict[tuple[str, str], Entry] = {}


def add(entry: Entry) -> Entry:
    """Register ``entry`` under ``(backend, name)``."""
    REGISTRY[(entry.backend, entry.name)] = entry
    return entry


def register(backend: str, default: bool = False) -> Callable[[type], type]:
    """Class decorator: register a one-step scheme under the step controller."""

    def decorate(cls: type) -> type:
        def build(model: LayerModel, options: Options, control: StepControl) -> Integrator:
            return Controller(cls(model, tolerances(options)), control)

        add(Entry(backend, cls.name, cls.order, build, default=default,
                  summary=(cls.__doc__ or "").strip().splitlines()[0], scheme=cls))
        return cls

    return decorate


def tolerances(options: Options) -> Any:
    from .base import Tolerances

    return Tolerances(rtol=options.rtol, atol=options.atol, newton_tol=options.newton_tol,
                      max_newton=options.max_newton)


def backends() -> tuple[str, ...]:
    """Backends with at least one integrator, the default backend first."""
    names = sorted({b for b, _ in REGISTRY}, key=lambda b: (b != "native", b))
    return tuple(names)


def steppers(backend: str | None = None) -> tuple[str, ...]:
    """Names registered for ``backend`` (all backends when None), sorted."""
    return tuple(sorted({n for b, n in REGISTRY if backend in (None, b)}))


def one_step_schemes(backend: str = "native") -> dict[str, type]:
    """The Stepper classes registered for ``backend``, by name."""
    return {e.name: e.scheme for e in REGISTRY.values() if e.backend == backend and e.scheme is not None}


def default_stepper(backend: str) -> str:
    return next(e.name for e in REGISTRY.values() if e.backend == backend and e.default)


def entry(backend: str, name: str) -> Entry:
    """The entry of ``(backend, name)``; KeyError naming what exists."""
    if (backend, name) not in REGISTRY:
        raise KeyError(f"no stepper {name!r} for backend {backend!r} "
                       f"(known: {', '.join(steppers(backend))})")
    return REGISTRY[(backend, name)]


def make_integrator(backend: str, name: str, model: LayerModel, options: Options,
                    control: StepControl) -> Integrator:
    """Build the integrator registered as ``(backend, name)`` for ``model``."""
    return entry(backend, name).build(model, options, control)


def _scipy_bdf(model: LayerModel, options: Options, control: StepControl) -> Integrator:
    from .scipy_bdf import ScipyBDF

    return ScipyBDF(model, tolerances(options), control)


def _fipy(name: str) -> Callable[[LayerModel, Options, StepControl], Integrator]:
    """The build of the FiPy stepper class ``name`` of :mod:`.fipy` (imported when built)."""

    def build(model: LayerModel, options: Options, control: StepControl) -> Integrator:
        from . import fipy

        fraction = options.sweep_fraction if control.dt_fixed is None else 0.0  # fixed steps: tight sweeps
        stepper = getattr(fipy, name)(model, tolerances(options), options.max_sweeps, options.sweep_tol,
                                      fraction)
        return Controller(stepper, control)

    return build


add(Entry("native", "scipy_bdf", 5, _scipy_bdf, loadings=("elastic",), fixed_step=False,
          summary="scipy's variable-order BDF (orders 1-5) with the analytic sparse Jacobian"))
add(Entry("fipy", "backward_euler", 1, _fipy("FipyStepper"),
          summary="backward Euler written with FiPy terms, solved by sweeps"))
add(Entry("fipy", "bdf2", 2, _fipy("FipyBDF2"), default=True,
          summary="variable-step BDF2 written with FiPy terms, solved by sweeps (backward Euler first)"))
