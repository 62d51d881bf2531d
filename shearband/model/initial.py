"""The initial compactivity profile of a layer (``docs/model.md``, "Initial state")."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

#: ``initial_profile`` never returns a compactivity below this.
CHI_FLOOR = 1e-3


def initial_profile(initial: InitialSpec, y: np.ndarray) -> np.ndarray:
    """chi_0(y) = chi + dchi exp(-(y-y_c)^2 / 2w^2) + noise * U[-1, 1].

    The noise comes from ``np.random.default_rng(seed)`` (one draw per entry
    of ``y``, so it depends on the grid); the result is clipped to at least
    :data:`CHI_FLOOR`.
    """
    y = np.asarray(y, dtype=float)
    chi = initial.chi + initial.perturbation * np.exp(
        -((y - initial.center) ** 2) / (2.0 * initial.width**2))
    if initial.noise > 0.0:
        rng = np.random.default_rng(initial.seed)
        chi = chi + initial.noise * rng.uniform(-1.0, 1.0, size=y.shape)
    return np.maximum(chi, CHI_FLOOR)
