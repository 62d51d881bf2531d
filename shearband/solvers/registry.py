"""Every integrator of the layer, in one table by backend and name.

A case picks one with ``[numerics] backend`` and ``stepper``; the case
schema reads the valid names, defaults and restrictions from
:data:`REGISTRY`, so a new scheme is one class and one row of the table.

A one-step scheme (a :class:`~shearband.solvers.base.Stepper`) is driven by
the step :class:`~shearband.solvers.controller.Controller` (its row is
:func:`one_step`, which takes name, order and summary from the class); an
integrator with a loop of its own (scipy's BDF, SUNDIALS CVODE) has a
``build`` of its own.  Modules whose import is slow or that an extra
installs (FiPy, scikit-sundae) are imported only when built, and an entry
names them in ``requires`` so that validation refuses it in one line where
they are missing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..model.layer import LayerModel
from .base import Stepper
from .controller import Controller
from .explicit import RK23, ForwardEuler
from .implicit import BDF2, BackwardEuler, CrankNicolson
from .rosenbrock import Rodas4P, Ros34PW2
from .settings import SolverSettings
from .state import SolverState


class Integrator(Protocol):
    """What the run loop needs from an integrator."""

    def initial_state(self, t: float, u: np.ndarray, dt: float) -> SolverState: ...

    def advance_to(
        self, state: SolverState, t_end: float, on_step: Callable[[SolverState], None] | None = None
    ) -> SolverState: ...


@dataclass(frozen=True)
class Entry:
    """One registered integrator."""

    backend: str
    name: str
    order: int
    build: Callable[[LayerModel, SolverSettings], Integrator] = field(repr=False)
    #: loadings it supports (``loading.mode``)
    loadings: tuple[str, ...] = ("elastic", "rigid")
    #: whether it can take a fixed step (``numerics.dt``)
    fixed_step: bool = True
    #: whether it is the backend's default
    default: bool = False
    summary: str = ""
    #: the one-step scheme (a Stepper class) when the step controller drives it
    scheme: type | None = None
    #: the module it imports when built and the extra that installs it (None: the base install)
    requires: tuple[str, str] | None = None

    def missing(self) -> str | None:
        """What is not installed for this integrator, or None::

        "sksundae (not installed: pip install 'shearband[cvode]')"
        """
        if self.requires is None:
            return None
        import importlib.util

        module, extra = self.requires
        if importlib.util.find_spec(module) is not None:
            return None
        return f"{module} (not installed: pip install 'shearband[{extra}]')"


def one_step(backend: str, cls: type[Stepper], default: bool = False) -> Entry:
    """The entry of a one-step scheme under the step controller: name, order and summary of ``cls``."""

    def build(model: LayerModel, settings: SolverSettings) -> Integrator:
        return Controller(cls(model, settings.tolerances), settings.control)

    summary = (cls.__doc__ or "").strip().splitlines()[0]
    return Entry(backend, cls.name, cls.order, build, default=default, summary=summary, scheme=cls)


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
        raise KeyError(f"no stepper {name!r} for backend {backend!r} (known: {', '.join(steppers(backend))})")
    return REGISTRY[(backend, name)]


def make_integrator(backend: str, name: str, model: LayerModel, settings: SolverSettings | None = None) -> Integrator:
    """Build the integrator registered as ``(backend, name)`` for ``model`` (default settings if None)."""
    return entry(backend, name).build(model, settings if settings is not None else SolverSettings())


def _scipy_bdf(model: LayerModel, settings: SolverSettings) -> Integrator:
    from .scipy_bdf import ScipyBDF

    return ScipyBDF(model, settings.tolerances, settings.control)


def _cvode(model: LayerModel, settings: SolverSettings) -> Integrator:
    from .cvode import Cvode

    return Cvode(model, settings.tolerances, settings.control)


def _fipy(name: str) -> Callable[[LayerModel, SolverSettings], Integrator]:
    """The build of the FiPy stepper class ``name`` of :mod:`.fipy` (imported when built).

    Fixed steps have no error tolerance to tie the sweeps' stop to: they sweep tight.
    """

    def build(model: LayerModel, settings: SolverSettings) -> Integrator:
        from . import fipy

        sweeps = settings.sweeps if settings.control.dt_fixed is None else settings.sweeps.tight()
        stepper = getattr(fipy, name)(model, settings.tolerances, sweeps=sweeps)
        return Controller(stepper, settings.control)

    return build


#: Every integrator, by ``(backend, name)``.
REGISTRY: dict[tuple[str, str], Entry] = {
    (e.backend, e.name): e
    for e in (
        one_step("native", ForwardEuler),
        one_step("native", RK23),
        one_step("native", BackwardEuler),
        one_step("native", BDF2),
        one_step("native", CrankNicolson),
        one_step("native", Rodas4P, default=True),
        one_step("native", Ros34PW2),
        Entry(
            "native",
            "scipy_bdf",
            5,
            _scipy_bdf,
            loadings=("elastic",),
            fixed_step=False,
            summary="scipy's variable-order BDF (orders 1-5) with the analytic sparse Jacobian",
        ),
        Entry(
            "native",
            "cvode",
            5,
            _cvode,
            loadings=("elastic",),
            fixed_step=False,
            requires=("sksundae", "cvode"),
            summary="SUNDIALS CVODE's BDF (orders 1-5), Newton on the exact sparse Jacobian (scikit-sundae)",
        ),
        Entry(
            "fipy",
            "backward_euler",
            1,
            _fipy("FipyStepper"),
            requires=("fipy", "fipy"),
            summary="backward Euler written with FiPy terms, solved by sweeps",
        ),
        Entry(
            "fipy",
            "bdf2",
            2,
            _fipy("FipyBDF2"),
            default=True,
            requires=("fipy", "fipy"),
            summary="variable-step BDF2 written with FiPy terms, solved by sweeps (backward Euler first)",
        ),
    )
}
