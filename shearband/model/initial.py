"""The initial compactivity profile of a layer (``docs/model.md``, "Initial state")."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class InitialProfile(Protocol):
    """What :func:`initial_profile` reads (the case's ``[initial]`` section,
    :class:`shearband.case.specs.InitialSpec`)."""

    @property
    def chi(self) -> float: ...

    @property
    def perturbation(self) -> float: ...

    @property
    def center(self) -> float: ...

    @property
    def width(self) -> float: ...

    @property
    def noise(self) -> float: ...

    @property
    def seed(self) -> int: ...


#: ``initial_profile`` never returns a compactivity below this.
CHI_FLOOR = 1e-3


def initial_profile(initial: InitialProfile, y: np.ndarray) -> np.ndarray:
    """chi_0(y) = chi + dchi exp(-(y-y_c)^2 / 2w^2) + noise * U[-1, 1].

    The noise comes from ``np.random.default_rng(seed)`` (one draw per entry
    of ``y``, so it depends on the grid); the result is clipped to at least
    :data:`CHI_FLOOR`.
    """
    y = np.asarray(y, dtype=float)
    chi = initial.chi + initial.perturbation * np.exp(-((y - initial.center) ** 2) / (2.0 * initial.width**2))
    if initial.noise > 0.0:
        rng = np.random.default_rng(initial.seed)
        chi = chi + initial.noise * rng.uniform(-1.0, 1.0, size=y.shape)
    return np.maximum(chi, CHI_FLOOR)
