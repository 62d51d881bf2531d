"""Shared fixtures: a seeded random generator, strict floating point, the four scenes."""

from __future__ import annotations

import numpy as np
import pytest

from shearband.physics.params import make_parameters

#: The paper's four scenes: (material, tapping).
SCENES = [("sand", "off"), ("sand", "on"), ("glass", "off"), ("glass", "on")]


@pytest.fixture
def rng() -> np.random.Generator:
    """A random generator with a fixed seed, so that every run sees the same numbers."""
    return np.random.default_rng(20140904)


@pytest.fixture(autouse=True)
def strict_floating_point():
    """Turn numpy floating-point warnings (except underflow) into errors for each test.

    Overflow, division by zero and invalid operations in the core code must be
    guarded with ``np.errstate`` where they are intended; anywhere else they
    raise ``FloatingPointError``.  The previous settings are restored afterwards.
    """
    old = np.seterr(all="raise", under="ignore")
    try:
        yield
    finally:
        np.seterr(**old)


@pytest.fixture(params=SCENES, ids=[f"{m}-{t}" for m, t in SCENES])
def scene(request):
    """Table I parameters of one of the four scenes (sand/glass x tapping off/on)."""
    material, tapping = request.param
    return make_parameters(material, tapping)
