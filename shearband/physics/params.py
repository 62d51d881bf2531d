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
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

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
    "s0",
    "C0",
    "xi0",
    "beta",
    "chihat0",
    "chihat1",
    "chihatA",
    "A",
    "q0",
    "eps0",
    "epsZ",
    "eps1",
    "eps_a",
    "rho",
    "theta",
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

    def with_values(self, **values: float) -> Parameters:
        """A copy with some entries replaced (validated again)."""
        changes: dict[str, Any] = dict(values)
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


#: The closed range ``[low, high]`` of every parameter (docs/model.md, "Parameter ranges", gives
#: the reason for each bound).  ``theta`` is also below ``chihat0``, and ``chihatA`` at least
#: ``MIN_VFT_WIDTH`` above it.
RANGES: dict[str, tuple[float, float]] = {
    "s0": (1e-3, 10.0),
    "C0": (1e-6, 1e4),
    "xi0": (0.0, 1e3),
    "beta": (0.0, 1e6),
    "chihat0": (1e-2, 1.0),
    "chihat1": (1e-6, 1.0),
    "chihatA": (1e-2, 10.0),
    "A": (1e-3, 1e3),
    "q0": (1e-3, 1e3),
    "eps0": (1e-3, 100.0),
    "epsZ": (1e-3, 100.0),
    "eps1": (1e-3, 10.0),
    "eps_a": (1e-4, 1.0),
    "rho": (0.0, 10.0),
    "theta": (0.0, 1.0),
}
#: Smallest ``chihatA - chihat0``: the width over which alpha_eff of eq:vft switches off.
MIN_VFT_WIDTH = 1e-4
#: Smallest tapping rate other than 0: ``rho / 2C0`` stays a normal double (m_eq keeps its digits).
MIN_TAPPING = 1e-300


def least_volume(p: Parameters) -> float:
    """The infimum of ``V/V0`` (``eq:V4``) over every state the model can reach.

    ``V/V0 = 1 - eta_eq^2 eps_a + eps1 (chi - chihat0)`` rises with ``chi``
    (``eta_eq`` falls), and the reachable ``chi`` comes arbitrarily close to
    0: the noise drives it toward ``theta``, which may be 0, and an initial
    profile may start at its floor ``1e-3``; there ``eta_eq -> 1``.  So the
    infimum is ``1 - eps_a - eps1 chihat0`` (``1 - eps1 chihat0`` without the
    misalignment term).  It is computed in the order :func:`volume.volume`
    uses, so that every computed ``V/V0`` is at least this computed value
    (each rounding is monotone, ``chi >= 0`` and ``eta_eq <= 1``).
    """
    v = 1.0 + p.eps1 * (0.0 - p.chihat0)
    if p.misalignment:
        v = v - 1.0 * p.eps_a
    return v


def _check_compaction(p: Parameters) -> None:
    """Refuse parameters with which a reachable state has ``V/V0 <= 0`` (named: the larger term)."""
    if least_volume(p) > 0.0:
        return
    misaligned = p.eps_a if p.misalignment else 0.0
    key = "eps_a" if misaligned >= p.eps1 * p.chihat0 else "eps1"
    if p.misalignment:
        rule, values = "eps_a + eps1 chihat0 < 1", f"eps_a = {p.eps_a!r}, "
    else:
        rule, values = "eps1 chihat0 < 1", ""
    raise ParameterError(
        f"the packing must keep a positive volume in its most compact state ({rule}: eq:V4 as "
        f'chi -> 0, docs/model.md, "Parameter ranges"), got {values}eps1 = {p.eps1!r}, '
        f"chihat0 = {p.chihat0!r}",
        key=key,
    )


def validate(p: Parameters) -> None:
    """Raise :class:`ParameterError` naming the first parameter outside its range (``RANGES``)."""
    for f in fields(p):
        value = getattr(p, f.name)
        if f.name in PARAMETER_NAMES:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"must be a number, got {value!r}", key=f.name)
            if not math.isfinite(value):
                raise ParameterError(f"must be finite, got {value!r}", key=f.name)
    for name, (low, high) in RANGES.items():
        value = getattr(p, name)
        if not low <= value <= high:
            raise ParameterError(
                f'must lie in [{low:g}, {high:g}] (docs/model.md, "Parameter ranges"), got {value!r}', key=name
            )
    if 0.0 < p.rho < MIN_TAPPING:
        raise ParameterError(
            f'must be 0 (no tapping) or at least {MIN_TAPPING:g} (docs/model.md, "Parameter ranges"), got {p.rho!r}',
            key="rho",
        )
    if p.chihatA < p.chihat0 + MIN_VFT_WIDTH:
        raise ParameterError(
            f"must exceed chihat0 = {p.chihat0} by at least {MIN_VFT_WIDTH:g} (eq:vft), got {p.chihatA}",
            key="chihatA",
        )
    if not 0.0 <= p.theta < p.chihat0:
        raise ParameterError(f"must satisfy 0 <= theta < chihat0 = {p.chihat0}, got {p.theta}", key="theta")
    _check_compaction(p)


def make_parameters(
    material: str = "sand",
    tapping: str = "off",
    overrides: Mapping[str, float] | None = None,
    /,
    **more: float,
) -> Parameters:
    """Parameters from the presets ``material`` and ``tapping`` plus overrides.

    Unknown preset or parameter names raise :class:`ParameterError`.
    """
    if material not in MATERIALS:
        raise ParameterError(f"unknown material {material!r} (choose from {', '.join(MATERIALS)})", key="material")
    if tapping not in TAPPING:
        raise ParameterError(f"unknown tapping state {tapping!r} (choose from {', '.join(TAPPING)})", key="tapping")
    values: dict[str, Any] = {**MATERIALS[material], **TAPPING[tapping]}
    for name, value in {**(overrides or {}), **more}.items():
        if name not in PARAMETER_NAMES:
            raise ParameterError(f"unknown parameter (known: {', '.join(PARAMETER_NAMES)})", key=name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"must be a number, got {value!r}", key=name)
        values[name] = float(value)
    return Parameters(**values, material=material, tapping=tapping)
