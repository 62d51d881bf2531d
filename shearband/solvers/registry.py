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
with a loop of its own (scipy's BDF, SUNDIALS CVODE) registers a ``build``
of its own.  Modules whose import is slow or that an extra installs (FiPy,
scikit-sundae) are imported only when built, and an entry names them in
``requires`` so that validation refuses it in one line where they are
missing; the native one-step schemes register when
:mod:`shearband.solvers` is imported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np

from ..model.layer import LayerModel
from .base import Stepper
from .controller import Controller, SolverState
from .settings import SolverSettings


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


REGISTRY: dict[tuple[str, str], Entry] = {}


def add(entry: Entry) -> Entry:
    """Register ``entry`` under ``(backend, name)``."""
    REGISTRY[(entry.backend, entry.name)] = entry
    return entry


_Scheme = TypeVar("_Scheme", bound=type[Stepper])


def register(backend: str, default: bool = False) -> Callable[[_Scheme], _Scheme]:
    """Class decorator: register a one-step scheme under the step controller."""

    def decorate(cls: _Scheme) -> _Scheme:
        def build(model: LayerModel, settings: SolverSettings) -> Integrator:
            return Controller(cls(model, settings.tolerances), settings.control)

        add(
            Entry(
                backend,
                cls.name,
                cls.order,
                build,
                default=default,
                summary=(cls.__doc__ or "").strip().splitlines()[0],
                scheme=cls,
            )
        )
        return cls

    return decorate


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


add(
    Entry(
        "native",
        "scipy_bdf",
        5,
        _scipy_bdf,
        loadings=("elastic",),
        fixed_step=False,
        summary="scipy's variable-order BDF (orders 1-5) with the analytic sparse Jacobian",
    )
)
add(
    Entry(
        "native",
        "cvode",
        5,
        _cvode,
        loadings=("elastic",),
        fixed_step=False,
        requires=("sksundae", "cvode"),
        summary="SUNDIALS CVODE's BDF (orders 1-5), Newton on the exact sparse Jacobian (scikit-sundae)",
    )
)
add(
    Entry(
        "fipy",
        "backward_euler",
        1,
        _fipy("FipyStepper"),
        requires=("fipy", "fipy"),
        summary="backward Euler written with FiPy terms, solved by sweeps",
    )
)
add(
    Entry(
        "fipy",
        "bdf2",
        2,
        _fipy("FipyBDF2"),
        default=True,
        requires=("fipy", "fipy"),
        summary="variable-step BDF2 written with FiPy terms, solved by sweeps (backward Euler first)",
    )
)
