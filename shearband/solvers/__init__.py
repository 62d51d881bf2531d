"""Integrators of the layer: one-step schemes, the step controller, scipy's BDF, FiPy.

Importing this package registers the native one-step schemes in
:mod:`shearband.solvers.registry`.
"""

from __future__ import annotations

from . import explicit, implicit, rosenbrock  # noqa: F401  (register the native schemes)
