"""Units, labels and comments of every field and per-frame column a run writes: the one table.

The model's scales (docs/model.md, "Units and scalings"): lengths in grain
diameters ``a``, times in the inertial time ``tau = a sqrt(rho_G / p)``,
stresses over the pressure ``p`` on the moving wall, rates in ``1/tau``.
:attr:`Quantity.units` is the quantity's unit in these scales (``"1"``
dimensionless; ``grain_diameter``, ``tau``, ``1/tau``: the model's own,
which ``shearband keys`` and the case schema print too).  The netCDF files
are CF-1.10 (:func:`attributes`): UDUNITS knows no grain diameter and no
tau, so a quantity in them is written ``units = "1"`` with its scale in
``model_units`` (and in its ``long_name``, which xarray and ParaView use as
the axis label, kept short; the detail is its ``comment``).

:data:`FIELDS` are the cell fields of a frame (the VTU frames' cell arrays
and the ``(strain, y)`` variables of ``fields.nc``); :data:`COLUMNS` the
per-frame scalars (the columns of ``history.csv``, the ``strain``
variables of ``fields.nc``); :data:`COORDINATES` the axes; :data:`CASE_KEYS`
the case keys a sweep most often varies (the coordinates of ``sweep.nc``).
``docs/data.md`` prints :func:`markdown_table` (a test keeps the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass

#: The model's length, time and rate units.
LENGTH = "grain_diameter"
TIME = "tau"
RATE = "1/tau"
NONE = "1"
#: The model's units UDUNITS does not know, each with the words a label says it in.
MODEL_UNITS = {LENGTH: "grain diameters", TIME: "tau", RATE: "1/tau"}


@dataclass(frozen=True)
class Quantity:
    """One written quantity: its unit in the model's scales, a short label and a comment.

    ``units`` is a UDUNITS string or one of :data:`MODEL_UNITS` (``""``: text,
    no unit); ``long_name`` is the label of an axis (short, the scale said in
    it where the unit is the model's); ``comment`` says what it is exactly.
    """

    units: str
    long_name: str
    comment: str = ""

    @property
    def cf_units(self) -> str:
        """``units`` as UDUNITS reads it: ``"1"`` for the model's own scales."""
        return NONE if self.units in MODEL_UNITS else self.units


#: Axes of ``fields.nc`` and ``sweep.nc``.
COORDINATES: dict[str, Quantity] = {
    "strain": Quantity(NONE, "nominal strain", "q_b t (the integral of q_b dt under a rate schedule)"),
    "y": Quantity(LENGTH, "y (grain diameters)", "cell centre: distance from the fixed wall y = 0"),
}

#: Cell fields of a frame.
FIELDS: dict[str, Quantity] = {
    "chi": Quantity(NONE, "compactivity chi", "effective disorder temperature of the packing"),
    "q": Quantity(RATE, "plastic rate q (1/tau)", "local plastic strain rate q = tau gamma_dot_pl"),
    "log10_q": Quantity(NONE, "log10 q", "log10 of |q|, q in 1/tau; NaN where q = 0 (nothing flows)"),
    "v": Quantity(NONE, "volume V/V0", "volume of the packing over its reference volume (eq:V4)"),
    "eta": Quantity(NONE, "misalignment bias eta", "eta_eq(chi) (0 for glass beads)"),
    "m": Quantity(NONE, "orientation bias m", "STZ orientation bias m_eq(s, chi)"),
    "Lambda": Quantity(NONE, "STZ density Lambda", "Lambda_eq(chi) = 2 exp(-1/chi)"),
    "chihat": Quantity(NONE, "steady compactivity chihat", "steady-state compactivity chihat(q) (eq:vft)"),
}

#: Per-frame scalars (``history.csv`` columns), in their usual order.
COLUMNS: dict[str, Quantity] = {
    "frame": Quantity(NONE, "frame index", "0, 1, ... in the order the frames were saved"),
    "time": Quantity(TIME, "time (tau)", "time t in the inertial time tau = a sqrt(rho_G / p)"),
    "strain": COORDINATES["strain"],
    "stress": Quantity(NONE, "stress s/p", "shear stress over the pressure p on the moving wall"),
    "band": Quantity(NONE, "band exists", "true while band_contrast >= 2"),
    "band_width": Quantity(LENGTH, "band width (grain diameters)", "length of the half-maximum region of |q|"),
    "participation_width": Quantity(
        LENGTH,
        "participation width (grain diameters)",
        "(sum |q| dy)^2 / sum q^2 dy; NaN while nothing flows",
    ),
    "band_contrast": Quantity(
        NONE, "band contrast", "q_max / q_min (1e300: q_min = 0 < q_max); NaN while nothing flows"
    ),
    "band_flow_fraction": Quantity(NONE, "band flow fraction", "fraction of the flow sum |q| inside the band"),
    "band_rate": Quantity(RATE, "band rate (1/tau)", "mean |q| over the band's cells"),
    "band_center": Quantity(LENGTH, "band centre (grain diameters)", "centre of the band piece holding q_max"),
    "band_chi": Quantity(NONE, "band chi", "mean chi over the band's cells"),
    "band_v": Quantity(NONE, "band V/V0", "mean V/V0 over the band's cells"),
    "mean_chi": Quantity(NONE, "mean chi", "mean chi over the layer"),
    "band_extent": Quantity(LENGTH, "band extent (grain diameters)", "from the first band edge to the last"),
    "band_count": Quantity(NONE, "band pieces", "number of separate band pieces"),
    "dilation": Quantity(LENGTH, "dilation (grain diameters)", "change of layer thickness sum (v - v_initial) dy"),
    "hom_chi_qband": Quantity(NONE, "theory chi_ss at band rate", "homogeneous steady chi_ss at band_rate (eq:X_ss2)"),
    "hom_s_qband": Quantity(NONE, "theory s/p at band rate", "homogeneous steady stress s/p at band_rate (eq:q_s2)"),
    "hom_v_qband": Quantity(NONE, "theory V/V0 at band rate", "homogeneous steady V/V0 at band_rate (eq:V4)"),
    "steps": Quantity(NONE, "time steps", "accepted time steps so far"),
}

#: Columns of ``sweep.csv`` (and variables of ``sweep.nc``) that are not ``history.csv``'s.
SWEEP_COLUMNS: dict[str, Quantity] = {
    "peak_stress": Quantity(NONE, "peak stress s/p", "largest stress s/p of the run"),
    "band_start_strain": Quantity(NONE, "band start strain", "nominal strain at which the band formed"),
    "band_end_strain": Quantity(NONE, "band end strain", "nominal strain at which the band ended"),
    "hom_chi_qb": Quantity(NONE, "theory chi_ss at q_b", "homogeneous steady chi_ss at q_b (eq:X_ss2)"),
    "hom_s_qb": Quantity(NONE, "theory s/p at q_b", "homogeneous steady stress s/p at q_b (eq:q_s2)"),
    "hom_v_qb": Quantity(NONE, "theory V/V0 at q_b", "homogeneous steady V/V0 at q_b (eq:V4)"),
    "wall_time": Quantity("s", "wall time", "wall-clock time the point's run took"),
    "final_strain": Quantity(NONE, "final strain", "the nominal strain of the point's one row (its loading.strain)"),
}

#: Case keys a sweep may vary, by dotted key (others are written without units).
CASE_KEYS: dict[str, Quantity] = {
    "loading.q": Quantity(RATE, "strain rate q_b (1/tau)", "nominal strain rate of the moving wall"),
    "loading.omega": Quantity("rad/s", "rotation rate omega", "rotation rate of the cell"),
    "loading.mu": Quantity(NONE, "drive modulus mu", "elastic modulus of the drive over p"),
    "loading.strain": Quantity(NONE, "final strain", "nominal strain the run goes to"),
    "loading.mode": Quantity("", "wall drive", "how the wall is driven"),
    "layer.width": Quantity(LENGTH, "layer width L (grain diameters)", "thickness of the layer"),
    "layer.cells": Quantity(NONE, "cells N", "number of cells across the layer"),
    "layer.overburden": Quantity(NONE, "overburden G", "p(y) = p_w [1 + G (L - y)/L]"),
    "initial.chi": Quantity(NONE, "initial chi_i", "initial compactivity"),
    "initial.perturbation": Quantity(NONE, "seed amplitude dchi", "amplitude of the initial weak spot in chi"),
    "initial.width": Quantity(LENGTH, "seed width w (grain diameters)", "width of the initial weak spot"),
    "initial.center": Quantity(LENGTH, "seed centre y_c (grain diameters)", "centre of the initial weak spot"),
    "initial.noise": Quantity(NONE, "noise amplitude", "amplitude of the random perturbation of chi"),
    "initial.seed": Quantity(NONE, "noise seed", "random seed of the noise"),
    "tapping.preset": Quantity("", "tapping", "tapping state (preset)"),
    "tapping.rho": Quantity(RATE, "tapping rate rho (1/tau)", "rate of the tapping"),
    "tapping.theta": Quantity(NONE, "tapping theta", "compactivity the tapping drives towards"),
    "material.preset": Quantity("", "material", "material (Table I preset)"),
    "transport.ell": Quantity(LENGTH, "diffusion length ell (grain diameters)", "length of the diffusion of chi"),
    "transport.c0": Quantity(NONE, "diffusion prefactor c0", "prefactor of the diffusion of chi"),
    "experiment.gravity": Quantity("m/s^2", "gravity g", "gravity of the overburden"),
}


def quantity(name: str) -> Quantity | None:
    """The entry of a field, column or coordinate ``name`` (None: not in the table)."""
    return COORDINATES.get(name) or FIELDS.get(name) or COLUMNS.get(name) or SWEEP_COLUMNS.get(name)


def attributes(name: str) -> dict[str, str]:
    """The CF attributes of ``name``: ``long_name``, ``units`` (UDUNITS: ``"1"`` for the model's
    scales, which ``model_units`` then names), ``comment``; {} for a name not in the table,
    no ``units`` for a quantity without one (a choice of preset)."""
    entry = quantity(name) or CASE_KEYS.get(name)
    if entry is None:
        return {}
    out = {"long_name": entry.long_name}
    if entry.units:
        out["units"] = entry.cf_units
    if entry.units in MODEL_UNITS:
        out["model_units"] = entry.units
    if entry.comment:
        out["comment"] = entry.comment
    return out


def markdown_table() -> str:
    """The units table of ``docs/data.md``: the axes, every field, every per-frame column, the
    sweep's own columns, then the case keys a sweep most often varies."""
    lines = ["| name | where | units | model_units | long_name | comment |", "|---|---|---|---|---|---|"]
    for where, table in (
        ("coordinate", COORDINATES),
        ("field (strain, y)", FIELDS),
        ("column (strain)", COLUMNS),
        ("sweep column", SWEEP_COLUMNS),
        ("swept key", CASE_KEYS),
    ):
        for name, entry in table.items():
            label, comment = (text.replace("|", "\\|") for text in (entry.long_name, entry.comment))
            units = f"`{entry.cf_units}`" if entry.units else "(text)"
            scale = f"`{entry.units}`" if entry.units in MODEL_UNITS else ""
            lines.append(f"| `{name}` | {where} | {units} | {scale} | {label} | {comment} |")
    return "\n".join(lines) + "\n"
