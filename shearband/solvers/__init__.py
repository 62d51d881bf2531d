"""Integrators of the layer: one-step schemes, the step controller, scipy's BDF, CVODE, FiPy.

:mod:`shearband.solvers.registry` lists them all by backend and name.
"""
