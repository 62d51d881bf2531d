"""Units and long names of every field and per-frame column a run writes: the one table.

The model's scales (docs/model.md, "Units and scalings"): lengths in grain
diameters ``a``, times in the inertial time ``tau = a sqrt(rho_G / p)``,
stresses over the pressure ``p`` on the moving wall, rates in ``1/tau``.
Unit strings are CF/UDUNITS-style: ``"1"`` is dimensionless; the model's
own scales are written ``tau``, ``1/tau`` and ``grain_diameter`` (they are
not SI units: a run's numbers are in these scales, and a case's
``[experiment]`` section converts them).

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


@dataclass(frozen=True)
class Quantity:
    """The unit (CF/UDUNITS-style string) and long name of one written quantity."""

    units: str
    long_name: str


#: Axes of ``fields.nc`` and ``sweep.nc``.
COORDINATES: dict[str, Quantity] = {
    "strain": Quantity(NONE, "nominal strain q_b t (int q_b dt under a rate schedule)"),
    "y": Quantity(LENGTH, "position across the layer (cell centre), from the fixed wall y = 0"),
    "y_bounds": Quantity(LENGTH, "faces of the cell (its two bounds in y)"),
    "extract_strain": Quantity(NONE, "nominal strain at which the sweep keeps profiles"),
}

#: Cell fields of a frame.
FIELDS: dict[str, Quantity] = {
    "chi": Quantity(NONE, "compactivity chi (effective disorder temperature)"),
    "q": Quantity(RATE, "local plastic strain rate q = tau gamma_dot_pl"),
    "log10_q": Quantity(NONE, "log10 of |q| in 1/tau (|q| floored at 1e-30)"),
    "v": Quantity(NONE, "volume of the packing V/V0 (eq:V4)"),
    "eta": Quantity(NONE, "misalignment bias eta_eq(chi) (0 for glass beads)"),
    "m": Quantity(NONE, "STZ orientation bias m_eq(s, chi)"),
    "Lambda": Quantity(NONE, "STZ density Lambda_eq(chi) = 2 exp(-1/chi)"),
    "chihat": Quantity(NONE, "steady-state compactivity chihat(q) (eq:vft)"),
}

#: Per-frame scalars (``history.csv`` columns), in their usual order.
COLUMNS: dict[str, Quantity] = {
    "frame": Quantity(NONE, "frame index (0, 1, ...)"),
    "time": Quantity(TIME, "time t"),
    "strain": COORDINATES["strain"],
    "stress": Quantity(NONE, "shear stress over the wall pressure s/p"),
    "band": Quantity(NONE, "a band exists (band_contrast >= 2)"),
    "band_width": Quantity(LENGTH, "band width: length of the half-maximum region of |q|"),
    "participation_width": Quantity(LENGTH, "participation width (sum |q| dy)^2 / sum q^2 dy"),
    "band_contrast": Quantity(NONE, "band contrast q_max / q_min (1e300: q_min = 0 < q_max)"),
    "band_flow_fraction": Quantity(NONE, "fraction of the flow sum |q| inside the band"),
    "band_rate": Quantity(RATE, "mean |q| over the band's cells"),
    "band_center": Quantity(LENGTH, "centre of the band piece holding q_max"),
    "band_chi": Quantity(NONE, "mean chi over the band's cells"),
    "band_v": Quantity(NONE, "mean V/V0 over the band's cells"),
    "mean_chi": Quantity(NONE, "mean chi over the layer"),
    "band_extent": Quantity(LENGTH, "band extent: first band edge to last"),
    "band_count": Quantity(NONE, "number of separate band pieces"),
    "dilation": Quantity(LENGTH, "change of layer thickness sum (v - v_initial) dy"),
    "hom_chi_qband": Quantity(NONE, "homogeneous steady chi_ss at band_rate (eq:X_ss2)"),
    "hom_s_qband": Quantity(NONE, "homogeneous steady stress s/p at band_rate (eq:q_s2)"),
    "hom_v_qband": Quantity(NONE, "homogeneous steady V/V0 at band_rate (eq:V4)"),
    "steps": Quantity(NONE, "accepted time steps so far"),
}

#: Columns of ``sweep.csv`` (and variables of ``sweep.nc``) that are not ``history.csv``'s.
SWEEP_COLUMNS: dict[str, Quantity] = {
    "peak_stress": Quantity(NONE, "largest stress s/p of the run"),
    "band_start_strain": Quantity(NONE, "nominal strain at which the band formed"),
    "band_end_strain": Quantity(NONE, "nominal strain at which the band ended"),
    "hom_chi_qb": Quantity(NONE, "homogeneous steady chi_ss at q_b (eq:X_ss2)"),
    "hom_s_qb": Quantity(NONE, "homogeneous steady stress s/p at q_b (eq:q_s2)"),
    "hom_v_qb": Quantity(NONE, "homogeneous steady V/V0 at q_b (eq:V4)"),
    "wall_time": Quantity("s", "wall-clock time the point's run took"),
}

#: Case keys a sweep may vary, by dotted key (others are written without units).
CASE_KEYS: dict[str, Quantity] = {
    "loading.q": Quantity(RATE, "nominal strain rate q_b"),
    "loading.omega": Quantity("rad/s", "rotation rate omega of the cell"),
    "loading.mu": Quantity(NONE, "elastic modulus of the drive over p"),
    "loading.strain": Quantity(NONE, "nominal strain the run goes to"),
    "loading.mode": Quantity("", "wall drive"),
    "layer.width": Quantity(LENGTH, "layer width L"),
    "layer.cells": Quantity(NONE, "number of cells N"),
    "layer.overburden": Quantity(NONE, "overburden G: p(y) = p_w [1 + G (L - y)/L]"),
    "initial.chi": Quantity(NONE, "initial compactivity chi_i"),
    "initial.perturbation": Quantity(NONE, "seed amplitude dchi"),
    "initial.width": Quantity(LENGTH, "seed width w"),
    "initial.center": Quantity(LENGTH, "seed centre y_c"),
    "initial.noise": Quantity(NONE, "random perturbation amplitude"),
    "initial.seed": Quantity(NONE, "random seed of the noise"),
    "tapping.preset": Quantity("", "tapping state"),
    "tapping.rho": Quantity(RATE, "tapping rate rho"),
    "tapping.theta": Quantity(NONE, "tapping compactivity theta"),
    "material.preset": Quantity("", "material (Table I)"),
    "transport.ell": Quantity(LENGTH, "diffusion length ell"),
    "transport.c0": Quantity(NONE, "diffusion prefactor c0"),
    "experiment.gravity": Quantity("m/s^2", "gravity of the overburden"),
}


def quantity(name: str) -> Quantity | None:
    """The entry of a field, column or coordinate ``name`` (None: not in the table)."""
    return COORDINATES.get(name) or FIELDS.get(name) or COLUMNS.get(name) or SWEEP_COLUMNS.get(name)


def attributes(name: str) -> dict[str, str]:
    """``units`` and ``long_name`` of ``name`` as netCDF attributes ({} for a name not in the table;
    no ``units`` for a quantity without one, e.g. a choice of preset)."""
    entry = quantity(name) or CASE_KEYS.get(name)
    if entry is None:
        return {}
    return {"long_name": entry.long_name, **({"units": entry.units} if entry.units else {})}


def markdown_table() -> str:
    """The units table of ``docs/data.md``: the axes, every field, every per-frame column, the
    sweep's own columns, then the case keys a sweep most often varies."""
    lines = ["| name | where | units | meaning |", "|---|---|---|---|"]
    for where, table in (
        ("coordinate", COORDINATES),
        ("field (strain, y)", FIELDS),
        ("column (strain)", COLUMNS),
        ("sweep column", SWEEP_COLUMNS),
        ("swept key", CASE_KEYS),
    ):
        for name, entry in table.items():
            meaning = entry.long_name.replace("|", "\\|")
            units = f"`{entry.units}`" if entry.units else "(text)"
            lines.append(f"| `{name}` | {where} | {units} | {meaning} |")
    return "\n".join(lines) + "\n"
