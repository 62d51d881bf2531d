"""The finite-volume grid across the layer: N equal cells on 0 <= y <= L."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """N equal cells of width ``dy = L/N``; centres ``y_i = (i + 1/2) dy``."""

    width: float
    cells: int

    @property
    def dy(self) -> float:
        return self.width / self.cells

    @property
    def centres(self) -> np.ndarray:
        return cell_centres(self.width, self.cells)

    @property
    def faces(self) -> np.ndarray:
        return np.linspace(0.0, self.width, self.cells + 1)


def cell_centres(width: float, cells: int) -> np.ndarray:
    """Centres ``y_i = (i + 1/2) L/N`` of N equal cells on ``0 <= y <= L``."""
    return (np.arange(cells) + 0.5) * (width / cells)
