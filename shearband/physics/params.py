"""Material and tapping parameters: Table I of the paper, as data.

A :class:`Parameters` is frozen and validated on construction.  Build one
from the presets with :func:`make_parameters`, overriding any entry by name::

    p = make_parameters("sand", "on", theta=0.17)

Presets (Table I, ``tab:parameters``):

* materials ``sand`` (angular grains: frictional noise ``xi0, beta`` and the
  misalignment term of ``eq:V4``) and ``glass`` (spherical beads: ``xi0 = 0``
  and no misalignment term);
* tapping states ``off`` (``rho = 0, theta = 0.2``) and ``on``
  (``rho = 5e-4, theta = 0.18``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping

from ..errors import ParameterError

#: Table I, shared by both materials.
_COMMON: dict[str, float] = {
    "s0": 0.4,
    "C0": 1.0,
    "chihat0": 0.3,
    "chihat1": 0.02,
    "chihatA": 0.33,
    "A": 2.0,
    "q0": 2.0,
    "eps0": 1.5,
    "epsZ": 0.5,
    "eps1": 0.3,
    "eps_a": 0.1,
}

MATERIALS: dict[str, dict[str, Any]] = {
    "sand": {**_COMMON, "xi0": 1.2, "beta": 20.0, "misalignment": True},
    "glass": {**_COMMON, "xi0": 0.0, "beta": 20.0, "misalignment": False},
}

TAPPING: dict[str, dict[str, float]] = {
    "off": {"rho": 0.0, "theta": 0.2},
    "on": {"rho": 5e-4, "theta": 0.18},
}

#: Parameter names a case or ``--set`` may override.
PARAMETER_NAMES: tuple[str, ...] = (
    "s0", "C0", "xi0", "beta", "chihat0", "chihat1", "chihatA", "A", "q0",
    "eps0", "epsZ", "eps1", "eps_a", "rho", "theta",
)


@dataclass(frozen=True)
class Parameters:
    """Dimensionless STZ parameters (stress in units of p, rates in 1/tau).

    ``misalignment`` switches the ``eta_eq`` term of ``eq:V4`` (off for glass
    beads); ``material`` and ``tapping`` record the presets the values came
    from.
    """

    s0: float
    C0: float
    xi0: float
    beta: float
    chihat0: float
    chihat1: float
    chihatA: float
    A: float
    q0: float
    eps0: float
    epsZ: float
    eps1: float
    eps_a: float
    rho: float
    theta: float
    misalignment: bool = True
    material: str = "custom"
    tapping: str = "custom"

    def __post_init__(self) -> None:
        validate(self)

    @property
    def chi_c(self) -> float:
        """Misalignment transition ``chi_c = 2 eps_a / epsZ`` (``eq:eta_eq``)."""
        return 2.0 * self.eps_a / self.epsZ

    @property
    def frictional(self) -> bool:
        """Whether the frictional noise ``xi(Gamma)`` (``eq:xi``) is on."""
        return self.xi0 > 0.0 and self.beta > 0.0

    @property
    def tapped(self) -> bool:
        """Whether tapping is on (``rho > 0``: the layer flows at any s > 0)."""
        return self.rho > 0.0

    def with_values(self, **values: float) -> "Parameters":
        """A copy with some entries replaced (validated again)."""
        return replace(self, **values)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


_POSITIVE = ("s0", "C0", "chihat0", "chihatA", "A", "q0", "eps0", "epsZ", "eps1", "eps_a")
_NON_NEGATIVE = ("xi0", "beta", "chihat1", "rho")


def validate(p: Parameters) -> None:
    """Raise :class:`ParameterError` naming the first invalid parameter."""
    for f in fields(p):
        value = getattr(p, f.name)
        if f.name in PARAMETER_NAMES:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"must be a number, got {value!r}", key=f.name)
            if not math.isfinite(value):
                raise ParameterError(f"must be finite, got {value!r}", key=f.name)
    for name in _POSITIVE:
        if getattr(p, name) <= 0.0:
            raise ParameterError(f"must be > 0, got {getattr(p, name)!r}", key=name)
    for name in _NON_NEGATIVE:
        if getattr(p, name) < 0.0:
            raise ParameterError(f"must be >= 0, got {getattr(p, name)!r}", key=name)
    if p.chihatA <= p.chihat0:
        raise ParameterError(
            f"must exceed chihat0 = {p.chihat0} (eq:vft), got {p.chihatA}", key="chihatA"
        )
    if not 0.0 <= p.theta < p.chihat0:
        raise ParameterError(
            f"must satisfy 0 <= theta < chihat0 = {p.chihat0}, got {p.theta}", key="theta"
        )


def make_parameters(
    material: str = "sand",
    tapping: str = "off",
    overrides: Mapping[str, float] | None = None,
    **more: float,
) -> Parameters:
    """Parameters from the presets ``material`` and ``tapping`` plus overrides.

    Unknown preset or parameter names raise :class:`ParameterError`.
    """
    if material not in MATERIALS:
        raise ParameterError(
            f"unknown material {material!r} (choose from {', '.join(MATERIALS)})", key="material"
        )
    if tapping not in TAPPING:
        raise ParameterError(
            f"unknown tapping state {tapping!r} (choose from {', '.join(TAPPING)})", key="tapping"
        )
    values: dict[str, Any] = {**MATERIALS[material], **TAPPING[tapping]}
    for name, value in {**(overrides or {}), **more}.items():
        if name not in PARAMETER_NAMES:
            raise ParameterError(
                f"unknown parameter (known: {', '.join(PARAMETER_NAMES)})", key=name
            )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"must be a number, got {value!r}", key=name)
        values[name] = float(value)
    return Parameters(**values, material=material, tapping=tapping)
