"""Tridiagonal-plus-border matrices: the Jacobian structure of the layer.

::

    A = [ T    c ]     T: N x N tridiagonal (lower, diag, upper)
        [ r^T  d ]     c: column, r: row, d: corner

A solve costs O(N) by block elimination (bordering): the LU of T (LAPACK
``dgttrf``, partial pivoting), ``x2 = T^-1 c`` and the Schur complement
``sigma = d - r.x2`` once (:meth:`BorderedMatrix.factor`), then per
right-hand side ``(f, g)``::

    T x1 = f,  z = (g - r.x1) / sigma,  x = [x1 - x2 z, z].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg.lapack import dgttrf, dgttrs

from ..errors import StepFailed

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

    def factor(self) -> BorderedLU:
        """The LU of ``T`` and the bordering, for many solves in O(N) each."""
        return BorderedLU(self)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A x = rhs`` in O(N) (one :meth:`factor`, one solve)."""
        return self.factor().solve(rhs)

    def to_sparse(self) -> csc_matrix:
        """The same matrix in CSC form (for scipy's stiff integrators)."""
        from scipy.sparse import csc_matrix, diags  # only scipy's integrators need it

        n = self.diag.size
        tri = diags([self.lower[1:], self.diag, self.upper[:-1]], [-1, 0, 1], shape=(n, n), format="coo")
        rows = np.concatenate([tri.row, np.arange(n), np.full(n, n), [n]])
        cols = np.concatenate([tri.col, np.full(n, n), np.arange(n), [n]])
        vals = np.concatenate([tri.data, self.column, self.row, [self.corner]])
        return csc_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))


class BorderedLU:
    """A :class:`BorderedMatrix` factored: ``T = LU`` (``dgttrf``), ``x2 = T^-1 c``, ``sigma = d - r.x2``.

    Raises :class:`~shearband.errors.StepFailed` if ``T`` or ``sigma`` is singular or not finite.
    """

    def __init__(self, a: BorderedMatrix):
        n = a.diag.size
        self._dense: np.ndarray | None = None
        self._lu: tuple[np.ndarray, ...] | None = None
        if n < 3:  # one or two cells (the 0D equations; LAPACK's dgttrf wants three): T itself
            self._dense = np.diag(a.diag) + np.diag(a.lower[1:], -1) + np.diag(a.upper[:-1], 1)
            singular = not np.isfinite(self._dense).all() or (n == 1 and a.diag[0] == 0.0)
        else:
            dl, d, du, du2, ipiv, info = dgttrf(a.lower[1:], a.diag, a.upper[:-1])
            self._lu = (dl, d, du, du2, ipiv)
            singular = info != 0 or not np.isfinite(d).all()
        if singular:
            raise StepFailed("singular matrix")
        self.row = a.row
        self.x2 = self._tri(a.column)
        # Elementwise sums, not BLAS dots: threaded dots cost milliseconds on long vectors.
        self.sigma = float(a.corner - (self.row * self.x2).sum())
        if not np.isfinite(self.sigma) or self.sigma == 0.0:
            raise StepFailed("singular matrix (stress row)")

    def _tri(self, f: np.ndarray) -> np.ndarray:
        """``T^-1 f``."""
        if self._lu is None:
            assert self._dense is not None
            if self._dense.shape == (1, 1):
                return f / self._dense[0]
            try:
                return np.linalg.solve(self._dense, f)
            except np.linalg.LinAlgError:
                raise StepFailed("singular matrix") from None
        x, info = dgttrs(*self._lu, f)
        if info != 0:
            raise StepFailed("tridiagonal solve failed")
        return x

    def solve(self, rhs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``A^-1 rhs`` (into ``out`` if given; ``rhs`` is left alone)."""
        n = self.x2.size
        x1 = self._tri(rhs[:n])
        z = (rhs[n] - float((self.row * x1).sum())) / self.sigma
        if out is None:
            out = np.empty(n + 1)
        np.subtract(x1, self.x2 * z, out=out[:n])
        out[n] = z
        return out
