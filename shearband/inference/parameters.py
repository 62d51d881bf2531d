"""The free parameters of a fit: a case key with bounds, a scale and an optional prior.

The optimizer and the sampler work in internal coordinates ``z`` in ``[0, 1]``:
``v = low + z (high - low)`` (``scale = "linear"``) or ``v = low (high/low)^z``
(``scale = "log"``, for a positive parameter spanning decades).  Both bound the
parameter and put every parameter on one scale, whatever its units.

Without a prior a parameter is uniform in its scale between its bounds; a prior
``{ normal = [mu, sigma] }`` is Gaussian in ``v``, ``{ lognormal = [mu, sigma] }``
Gaussian in ``ln v`` (``mu`` of ``ln v``).  Least squares adds a prior as one
residual row ``(v - mu)/sigma`` (or in ``ln v``), which makes its optimum the
maximum of the posterior; the sampler adds its log density.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior in ``v`` (``normal``) or in ``ln v`` (``lognormal``)."""

    kind: str
    mu: float
    sigma: float

    def residual(self, v: np.ndarray) -> np.ndarray:
        """``(v - mu)/sigma`` (``normal``) or ``(ln v - mu)/sigma`` (``lognormal``)."""
        x = np.log(v) if self.kind == "lognormal" else v
        return (x - self.mu) / self.sigma

    def log_density(self, v: np.ndarray) -> np.ndarray:
        """Log density of ``v`` up to a constant (the ``lognormal`` one includes ``-ln v``)."""
        out = -0.5 * self.residual(v) ** 2
        return out - np.log(v) if self.kind == "lognormal" else out


@dataclass(frozen=True)
class FreeParameter:
    """One free parameter: a dotted case key, its start, bounds, scale, prior and data sets."""

    key: str
    start: float
    low: float
    high: float
    scale: str = "linear"
    prior: Prior | None = None
    #: the data sets it applies to (all of them when empty)
    data: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The case key's last part (``material.xi0`` -> ``xi0``)."""
        return self.key.rpartition(".")[2]

    @property
    def span(self) -> float:
        return self.high - self.low

    def applies_to(self, dataset: str) -> bool:
        return not self.data or dataset in self.data

    def value(self, z: np.ndarray | float) -> np.ndarray:
        """``v(z)``: internal coordinates to the parameter's value."""
        z = np.asarray(z, dtype=float)
        if self.scale == "log":
            return self.low * np.exp(z * math.log(self.high / self.low))
        return self.low + z * self.span

    def internal(self, v: np.ndarray | float) -> np.ndarray:
        """``z(v)``, the inverse of :meth:`value`."""
        v = np.asarray(v, dtype=float)
        if self.scale == "log":
            return np.log(v / self.low) / math.log(self.high / self.low)
        return (v - self.low) / self.span

    def slope(self, z: np.ndarray | float) -> np.ndarray:
        """``dv/dz``."""
        if self.scale == "log":
            return self.value(z) * math.log(self.high / self.low)
        return np.full(np.shape(z), self.span)

    def log_prior(self, z: np.ndarray) -> np.ndarray:
        """The prior's log density in internal coordinates (constant outside the bounds' -inf)."""
        inside = (z >= 0.0) & (z <= 1.0)
        if self.prior is None:
            out = np.zeros(np.shape(z))
        else:
            v = self.value(np.clip(z, 0.0, 1.0))
            out = self.prior.log_density(v) + np.log(self.slope(np.clip(z, 0.0, 1.0)))
        return np.where(inside, out, -np.inf)


def values(parameters: Sequence[FreeParameter], z: np.ndarray) -> np.ndarray:
    """``v`` for internal ``z`` of shape ``(..., k)``."""
    z = np.asarray(z, dtype=float)
    return np.stack([p.value(z[..., i]) for i, p in enumerate(parameters)], axis=-1)


def internals(parameters: Sequence[FreeParameter], v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return np.stack([p.internal(v[..., i]) for i, p in enumerate(parameters)], axis=-1)
