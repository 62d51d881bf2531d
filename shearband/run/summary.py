"""``summary.json``: the resolved case, how the run ended, and what it found.

Besides the case and the run's counters it holds:

* ``final``: the last frame's observables (docs/model.md, "Band observables");
* every analysis tracker's section (``band``: :class:`~shearband.run.band.BandTracker`);
* ``homogeneous_theory``: the paper's steady state (chi_ss, s/p, V/V0) at the
  imposed rate ``q_b`` and at the final ``band_rate``, and
  ``dilation_uniform_at_q_b = L (V/V0(q_b) - <V_initial/V0>)``, the dilation of
  a layer that ends in uniform steady flow at ``q_b``;
* ``band_vs_theory``: at the band's narrowest instant and at the final frame,
  the band's chi, the stress and the band's V/V0 beside the theory at that
  instant's ``band_rate``, and the layer's dilation beside
  ``dilation_uniform_at_q_b``.

A theory value the steady state does not have (``band_rate`` outside
``(0, q0)``, or no stable steady state) is null; so is every observable of
a final state whose observables cannot be computed (the summary is written
however the run ended).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._version import __version__
from ..case.validation import Case
from ..physics.observables import theory_at
from ..solvers.controller import NUMERICAL_ERRORS, SolverState
from .simulation import Simulation


def _theory(q: float | None, case: Case) -> dict[str, float] | None:
    if q is None or not math.isfinite(q):
        return None
    try:
        values = theory_at(q, case.params)
    except NUMERICAL_ERRORS:  # (a theory the solve cannot give is null, like one that has none)
        return None
    if values is None:
        return None
    return {"q": float(q), "chi_ss": values[0], "s_over_p": values[1], "v_over_v0": values[2]}


def _versus(
    measured: dict[str, Any] | None, case: Case, uniform_dilation: float | None, strain: float | None
) -> dict[str, Any] | None:
    """The band's state beside the theory at its own rate."""
    if measured is None or measured.get("band_rate") is None:
        return None
    theory = _theory(measured["band_rate"], case) or {}
    return {
        "strain": strain,
        "band_width": measured.get("band_width"),
        "band_rate": measured["band_rate"],
        "band_chi": measured.get("band_chi"),
        "chi_ss_at_band_rate": theory.get("chi_ss"),
        "stress": measured.get("stress"),
        "s_over_p_at_band_rate": theory.get("s_over_p"),
        "band_v": measured.get("band_v"),
        "v_over_v0_at_band_rate": theory.get("v_over_v0"),
        "dilation": measured.get("dilation"),
        "dilation_uniform_at_q_b": uniform_dilation,
    }


def summary(
    case: Case,
    sim: Simulation,
    state: SolverState,
    status: dict[str, Any],
    wall_time: float,
    n_frames: int,
    sections: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The contents of ``summary.json``; ``sections``: {tracker name: its summary()}."""
    sections = dict(sections or {})
    final: dict[str, Any] = {"time": state.t, "strain": sim.strain_at(state.t), "stress": float(state.u[-1])}
    try:  # a state whose observables cannot be computed still gets its summary
        frame = sim.frame(n_frames, state)
    except NUMERICAL_ERRORS:
        frame = None
    if frame is not None and frame.is_finite():  # nothing non-finite reaches a file
        final.update({k: v for k, v in frame.observables.items() if k != "steps"})
    if not all(math.isfinite(final[k]) for k in ("time", "strain", "stress")):
        final = {k: (v if math.isfinite(v) else None) for k, v in final.items()}
    at_q_b = _theory(case.loading.q, case)
    uniform_dilation = (
        case.layer.width * (at_q_b["v_over_v0"] - float(np.mean(sim.v_initial))) if at_q_b is not None else None
    )
    band = sections.get("band")
    narrowest = band.get("narrowest") if isinstance(band, dict) else None
    stats: dict[str, Any] = dict(state.stats())
    if case.numerics.stepper == "scipy_bdf":
        stats["newton_iterations_counts"] = "LU factorizations (scipy does not report iterations)"
    model = sim.model
    return _finite(
        {
            **status,
            "version": __version__,
            "case_file": case.source,
            "fingerprint": case.fingerprint(),
            "case": case.raw,
            "q_b": case.loading.q,
            "q_source": case.q_source,
            "model": sim.describe(),
            "final": final,
            **sections,
            "homogeneous_theory": {
                "at_q_b": at_q_b,
                "at_band_rate": _theory(final.get("band_rate", math.nan), case),
                "dilation_uniform_at_q_b": uniform_dilation,
            },
            "band_vs_theory": {
                "narrowest": _versus(
                    narrowest,
                    case,
                    uniform_dilation,
                    band.get("narrowest_band_strain") if isinstance(band, dict) and narrowest else None,
                ),
                "final": _versus(final, case, uniform_dilation, final["strain"]),
            },
            "run": {
                "backend": case.numerics.backend,
                "stepper": case.numerics.stepper,
                "kernel": model.kernel,  # the evaluation that ran
                "threads": model.threads,  # the threads of its cell pass (numerics.threads resolved)
                **stats,
                **sim.evaluations(),
                "frames": n_frames,
                "wall_time_s": wall_time,
            },
        }
    )


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float made null (JSON has no NaN: the summary is always written)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
