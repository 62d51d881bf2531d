"""shearband: shear localization in granular fault gouge.

A 1D layer 0 <= y <= L evolves the compactivity chi(y, t) of the STZ theory
under a wall moving at an imposed velocity; the homogeneous (0D) steady state
of Lieou et al. (PRE 90, 032204, 2014) is its uniform limit.
"""
from __future__ import annotations

__version__ = "0.1.0"
