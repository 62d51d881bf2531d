"""Band observables of one frame, from the cell values of chi and q.

With weights ``|q|`` on cells of width dy::

    W          = (sum |q| dy)^2 / sum q^2 dy        participation width (W = L for uniform flow)
    band_center = sum y |q| / sum |q|
    band_chi    = sum chi |q| / sum |q|
    dilation    = sum (v(y, t) - v(y, 0)) dy         change of layer thickness, grain diameters

A frame in which no cell flows (q = 0 everywhere, e.g. before yield) has no
band: ``W = 0``, the centre at L/2 and ``band_chi`` the layer mean.
"""
from __future__ import annotations

import numpy as np


def band_observables(y: np.ndarray, dy: float, chi: np.ndarray, q: np.ndarray) -> dict[str, float]:
    """``band_width``, ``band_center``, ``band_chi`` and ``mean_chi``."""
    w = np.abs(q)
    total = float(np.sum(w))
    mean_chi = float(np.mean(chi))
    if total == 0.0 or not np.isfinite(total):
        return {"band_width": 0.0, "band_center": 0.5 * dy * y.size,
                "band_chi": mean_chi, "mean_chi": mean_chi}
    return {
        "band_width": float(total**2 * dy / np.sum(w * w)),
        "band_center": float(np.sum(y * w) / total),
        "band_chi": float(np.sum(chi * w) / total),
        "mean_chi": mean_chi,
    }


def dilation(v: np.ndarray, v_initial: np.ndarray, dy: float) -> float:
    """Change of layer thickness ``sum (v - v0) dy`` (grain diameters)."""
    return float(np.sum(v - v_initial) * dy)


def frame_observables(y: np.ndarray, dy: float, chi: np.ndarray, q: np.ndarray, v: np.ndarray,
                      v_initial: np.ndarray, stress: float) -> dict[str, float]:
    """Every observable of one frame, in the order of the history columns."""
    obs = band_observables(y, dy, chi, q)
    obs["dilation"] = dilation(v, v_initial, dy)
    return obs
