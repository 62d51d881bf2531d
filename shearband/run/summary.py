"""``summary.json``: the resolved case, how the run ended, and what it found.

The band that emerged is set beside the homogeneous theory at the imposed
rate ``q_b`` and at the band's own rate ``q_b L / W``.
"""
from __future__ import annotations

import math
from typing import Any

from ..io.case import Case
from ..physics.homogeneous import steady_state
from ..solvers.controller import SolverState
from .simulation import Simulation


def _theory(q: float, case: Case) -> dict[str, float] | None:
    if not 0.0 < q < case.params.q0 or not math.isfinite(q):
        return None
    try:
        st = steady_state(q, case.params)
    except ValueError:
        return None
    return {"q": st.q, "chi_ss": st.chi_ss, "s_over_p": st.s_over_p, "v_over_v0": st.v_over_v0}


def summary(case: Case, sim: Simulation, state: SolverState, status: dict[str, Any],
            wall_time: float, n_frames: int) -> dict[str, Any]:
    frame = sim.frame(n_frames, state)
    width = frame.observables["band_width"]
    band_rate = case.loading.q * case.layer.width / width if width > 0.0 else float("nan")
    stats = state.stats()
    if case.numerics.stepper == "scipy_bdf":
        stats["newton_iterations_counts"] = "LU factorizations (scipy does not report iterations)"
    model = sim.model
    return {
        **status,
        "case_file": case.source,
        "fingerprint": case.fingerprint(),
        "case": case.raw,
        "q_b": case.loading.q,
        "q_source": case.q_source,
        "model": sim.describe(),
        "final": {"time": frame.time, "strain": frame.strain, "stress": frame.stress,
                  **{k: v for k, v in frame.observables.items() if k != "steps"}},
        "homogeneous_theory": {
            "at_q_b": _theory(case.loading.q, case),
            "at_band_rate": _theory(band_rate, case),
        },
        "run": {
            "backend": case.numerics.backend,
            "stepper": case.numerics.stepper,
            **stats,
            "rate_evaluations": model.rate_evaluations,
            "jacobian_evaluations": model.jacobian_evaluations,
            "frames": n_frames,
            "wall_time_s": wall_time,
        },
    }
