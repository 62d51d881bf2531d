"""The bordered (tridiagonal + one row + one column) matrix against dense linear algebra.

Problem: for random, well-conditioned bordered matrices ``A = [[T, c], [r^T, d]]``
of sizes N + 1 = 2 (one cell, the 0D case) to 41, ``BorderedMatrix.solve``
and every solve of one ``factor()`` must return ``numpy.linalg.solve(A, b)``,
``to_sparse`` must be ``A``, and ``shifted(mass, h)`` must be ``diag(mass) - h A``
(with a zero mass in the stress row too, as for rigid loading).  The unused
ends ``lower[0]`` and ``upper[N-1]`` hold garbage: no method may read them.
A singular ``T`` or Schur complement is a failed step (``StepFailed``), not
a NaN.

Well-conditioned: T is diagonally dominant (|diag| >= 3 + |lower| + |upper|)
and the Schur complement of the corner is kept away from 0, so cond(A) stays
below ~1e2 and the solves agree to ``1e-12`` relative (rounding is ~cond * eps).
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.errors import StepFailed
from shearband.model.bordered import BorderedMatrix

SIZES = [1, 2, 3, 5, 12, 40]
GARBAGE = 1e30


def random_bordered(rng: np.random.Generator, n: int) -> BorderedMatrix:
    lower = rng.uniform(-1.0, 1.0, n)
    upper = rng.uniform(-1.0, 1.0, n)
    lower[0] = GARBAGE
    upper[-1] = -GARBAGE
    sign = rng.choice([-1.0, 1.0], n)
    diag = sign * (3.0 + rng.uniform(0.0, 1.0, n) + 2.0)
    column = rng.uniform(-1.0, 1.0, n)
    row = rng.uniform(-1.0, 1.0, n) / n
    corner = float(rng.choice([-1.0, 1.0]) * (5.0 + rng.uniform()))
    return BorderedMatrix(lower, diag, upper, column, row, corner)


def dense(a: BorderedMatrix) -> np.ndarray:
    """The matrix built entry by entry from the definitions (independent of ``to_sparse``)."""
    n = a.diag.size
    m = np.zeros((n + 1, n + 1))
    for i in range(n):
        m[i, i] = a.diag[i]
        if i > 0:
            m[i, i - 1] = a.lower[i]
        if i < n - 1:
            m[i, i + 1] = a.upper[i]
        m[i, n] = a.column[i]
        m[n, i] = a.row[i]
    m[n, n] = a.corner
    return m


@pytest.mark.parametrize("n", SIZES)
def test_to_sparse_is_the_dense_matrix(rng, n):
    """``to_sparse().toarray()`` is the matrix of the definitions."""
    a = random_bordered(rng, n)
    np.testing.assert_array_equal(a.to_sparse().toarray(), dense(a))
    assert a.size == n + 1


@pytest.mark.parametrize("n", SIZES)
def test_solve_matches_dense_solve(rng, n):
    """``solve(b)`` equals ``numpy.linalg.solve(A, b)`` to 1e-12 relative, for three right-hand sides."""
    a = random_bordered(rng, n)
    m = dense(a)
    assert np.linalg.cond(m) < 1e2
    for _ in range(3):
        b = rng.normal(size=n + 1)
        x = a.solve(b.copy())
        expected = np.linalg.solve(m, b)
        np.testing.assert_allclose(x, expected, rtol=0.0, atol=1e-12 * np.max(np.abs(expected)))
        np.testing.assert_allclose(m @ x, b, rtol=0.0, atol=1e-12 * np.max(np.abs(b)))


@pytest.mark.parametrize("n", SIZES)
def test_one_factorization_solves_many_right_hand_sides(rng, n):
    """``factor()`` once, then five solves (two into a given ``out``): each is the dense solve to 1e-12.

    A wrong pivot order, Schur complement or border sign gives O(1) differences.
    """
    a = random_bordered(rng, n)
    m = dense(a)
    lu = a.factor()
    out = np.empty(n + 1)
    for k in range(5):
        b = rng.normal(size=n + 1)
        x = lu.solve(b, out=out) if k % 2 else lu.solve(b)
        assert (x is out) == bool(k % 2)
        expected = np.linalg.solve(m, b)
        np.testing.assert_allclose(x, expected, rtol=0.0, atol=1e-12 * np.max(np.abs(expected)))


@pytest.mark.parametrize("n", [1, 2, 12])
@pytest.mark.parametrize("where", ["tridiagonal", "stress row"])
def test_a_singular_matrix_is_a_failed_step(rng, n, where):
    """``T`` with a zero first row (bordering needs ``T`` regular), or a zero last row of ``A``
    (Schur complement 0): StepFailed, in ``factor`` and in ``solve``."""
    a = random_bordered(rng, n)
    if where == "tridiagonal":
        a.diag[0] = a.upper[0] = 0.0
        assert np.linalg.matrix_rank(dense(a)[:n, :n]) == n - 1
    else:
        a = BorderedMatrix(a.lower, a.diag, a.upper, a.column, np.zeros(n), 0.0)
        assert np.linalg.matrix_rank(dense(a)) == n
    with pytest.raises(StepFailed, match="singular matrix"):
        a.factor()
    with pytest.raises(StepFailed, match="singular matrix"):
        a.solve(rng.normal(size=n + 1))


@pytest.mark.parametrize("n", SIZES)
def test_solve_leaves_its_inputs_alone(rng, n):
    """``solve`` may not overwrite the matrix or the right-hand side (Newton reuses both)."""
    a = random_bordered(rng, n)
    before = [v.copy() for v in (a.lower, a.diag, a.upper, a.column, a.row)]
    b = rng.normal(size=n + 1)
    b0 = b.copy()
    a.solve(b)
    np.testing.assert_array_equal(b, b0)
    for old, new in zip(before, (a.lower, a.diag, a.upper, a.column, a.row)):
        np.testing.assert_array_equal(old, new)


@pytest.mark.parametrize("rigid", [False, True], ids=["elastic-mass", "rigid-mass"])
@pytest.mark.parametrize("n", SIZES)
def test_shifted_is_mass_minus_factor_times_a(rng, n, rigid):
    """``shifted(mass, h) = diag(mass) - h A``, and its solve matches the dense solve.

    The mass is c0 on the chi rows and 1 (elastic) or 0 (rigid: the stress row
    is algebraic) on the last row.
    """
    a = random_bordered(rng, n)
    h = 0.37
    mass = np.full(n + 1, 1.3)
    mass[-1] = 0.0 if rigid else 1.0
    shifted = a.shifted(mass, h)
    expected = np.diag(mass) - h * dense(a)
    assert np.linalg.cond(expected) < 1e4
    np.testing.assert_allclose(dense(shifted), expected, rtol=1e-15, atol=1e-15)
    b = rng.normal(size=n + 1)
    x = shifted.solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(expected, b), rtol=0.0, atol=1e-11 * np.max(np.abs(x)))


@pytest.mark.parametrize("n", SIZES)
def test_dot_is_the_dense_product(rng, n):
    """``dot(v)`` equals the dense matrix times ``v`` to rounding."""
    a = random_bordered(rng, n)
    v = rng.normal(size=n + 1)
    expected = dense(a) @ v
    np.testing.assert_allclose(a.dot(v), expected, rtol=0.0, atol=1e-13 * np.max(np.abs(dense(a))) * np.abs(v).sum())
