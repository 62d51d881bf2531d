"""Tridiagonal-plus-border matrices: the Jacobian structure of the layer.

::

    A = [ T    c ]     T: N x N tridiagonal (lower, diag, upper)
        [ r^T  d ]     c: column, r: row, d: corner

A solve costs O(N): one banded LU of T with two right-hand sides, then the
Schur complement of the corner (block elimination / bordering)::

    T x1 = f,  T x2 = c,  (d - r.x2) z = g - r.x1,  x = x1 - x2 z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import solve_banded

if TYPE_CHECKING:
    from scipy.sparse import csc_matrix


@dataclass(frozen=True)
class BorderedMatrix:
    """``lower[i] = A[i, i-1]``, ``upper[i] = A[i, i+1]`` (the unused ends are 0)."""

    lower: np.ndarray
    diag: np.ndarray
    upper: np.ndarray
    column: np.ndarray
    row: np.ndarray
    corner: float

    @property
    def size(self) -> int:
        return self.diag.size + 1

    def shifted(self, mass: np.ndarray, factor: float) -> BorderedMatrix:
        """``diag(mass) - factor * A`` (the Newton matrix of an implicit step)."""
        return BorderedMatrix(
            -factor * self.lower,
            mass[:-1] - factor * self.diag,
            -factor * self.upper,
            -factor * self.column,
            -factor * self.row,
            float(mass[-1] - factor * self.corner),
        )

    def dot(self, v: np.ndarray) -> np.ndarray:
        """``A v`` in O(N)."""
        x, z = v[:-1], v[-1]
        out = np.empty(v.size)
        tv = self.diag * x + self.column * z
        tv[1:] += self.lower[1:] * x[:-1]
        tv[:-1] += self.upper[:-1] * x[1:]
        out[:-1] = tv
        out[-1] = float(self.row @ x) + self.corner * z
        return out

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A x = rhs`` in O(N) by banded LU and bordering."""
        n = self.diag.size
        bands = np.zeros((3, n))
        bands[0, 1:] = self.upper[:-1]
        bands[1] = self.diag
        bands[2, :-1] = self.lower[1:]
        both = solve_banded(
            (1, 1),
            bands,
            np.column_stack([rhs[:n], self.column]),
            overwrite_ab=True,
            overwrite_b=True,
            check_finite=False,
        )
        x1, x2 = both[:, 0], both[:, 1]
        # Elementwise sums, not BLAS dots: threaded dots cost milliseconds on long vectors.
        r1, r2 = np.sum(self.row[:, None] * both, axis=0)
        z = (rhs[n] - r1) / (self.corner - r2)
        out = np.empty(n + 1)
        out[:n] = x1 - x2 * z
        out[n] = z
        return out

    def to_sparse(self) -> csc_matrix:
        """The same matrix in CSC form (for scipy's stiff integrators)."""
        from scipy.sparse import csc_matrix, diags  # only scipy's integrators need it

        n = self.diag.size
        tri = diags([self.lower[1:], self.diag, self.upper[:-1]], [-1, 0, 1], shape=(n, n), format="coo")
        rows = np.concatenate([tri.row, np.arange(n), np.full(n, n), [n]])
        cols = np.concatenate([tri.col, np.full(n, n), np.arange(n), [n]])
        vals = np.concatenate([tri.data, self.column, self.row, [self.corner]])
        return csc_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))
