"""What a fit compares: the control variables and observables of a data set, and their units.

A data set gives one observable against one control variable (docs/fitting.md, "The data"):

* control ``omega`` (rotation rate of the cell, rad/s or rpm; converted to ``q_b``
  by the case's ``[experiment]``, docs/model.md "Units and scalings") or ``q``
  (``q_b`` itself, in ``1/tau``);
* observables ``thickness_change`` (a length: what a rheometer reads), ``v_over_v0``,
  ``chi``, ``s_over_p`` (dimensionless) and ``band_width`` (a length; the layer
  model only: the homogeneous theory has no band).

A length is in ``mm``, ``um``, ``m`` or ``a`` (grain diameters, through
``experiment.grain_size``).  The model's value is converted into the data's unit,
so residuals, the table and the figure are in the units the user gave.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Control variables and their units (factor to the canonical unit: rad/s for omega, 1/tau for q).
CONTROLS: dict[str, dict[str, float]] = {
    "omega": {"rad/s": 1.0, "rpm": 2.0 * math.pi / 60.0},
    "q": {"1": 1.0, "1/tau": 1.0},
}
#: The canonical unit of each control variable (how the table and fit.json write it).
CONTROL_UNIT = {"omega": "rad/s", "q": "1/tau"}
#: Lengths in millimetres; ``a`` (grain diameters) depends on the case's grain size.
LENGTH_UNITS: dict[str, float | None] = {"mm": 1.0, "um": 1e-3, "m": 1e3, "a": None}
DIMENSIONLESS_UNITS = ("1",)


@dataclass(frozen=True)
class Observable:
    """One observable: its name, whether it is a length, and the models that predict it."""

    name: str
    length: bool
    meaning: str
    models: tuple[str, ...] = ("homogeneous", "layer")

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(LENGTH_UNITS) if self.length else DIMENSIONLESS_UNITS


OBSERVABLES: dict[str, Observable] = {
    o.name: o
    for o in (
        Observable(
            "thickness_change",
            True,
            "change of the layer's thickness: a * dilation (layer); H (V/V0 - 1) for a height H (homogeneous)",
        ),
        Observable("v_over_v0", False, "volume V/V0 (eq:V4): the layer's mean (layer); V/V0 at chi_ss (homogeneous)"),
        Observable("chi", False, "compactivity: the layer's mean chi (layer); chi_ss (homogeneous)"),
        Observable("s_over_p", False, "shear stress over the wall's pressure: settled s (layer); s_ss (homogeneous)"),
        Observable("band_width", True, "settled band width (layer only)", models=("layer",)),
    )
}
#: Column names a data file may also have (the uncertainty).
SIGMA = "sigma"


def length_factor(unit: str, grain_size_mm: float) -> float:
    """How many of ``unit`` one millimetre is (``a``: the grain size in mm)."""
    factor = LENGTH_UNITS[unit]
    return 1.0 / (grain_size_mm if factor is None else factor)
