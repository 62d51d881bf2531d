"""What a case will take, told before it runs: its projected steps.

:func:`projected_steps_warning` divides the run's time by the case's step
(``numerics.dt``, else ``numerics.dt_max``); above :data:`ABSURD_STEPS` it
is a one-line warning (``shearband run`` and ``shearband sweep`` print it),
never a refusal.
"""

from __future__ import annotations

import math

from ..case.validation import Case

#: Projected steps above which a run is warned about before it starts.
ABSURD_STEPS = 1e6


def projected_steps_warning(case: Case) -> str | None:
    """A one-line warning if the steps a case needs are absurdly many (else None)."""
    n = case.numerics
    step = n.dt if n.dt is not None else n.dt_max
    if step is None:
        return None
    assert case.schedule is not None, "a validated case has its schedule"
    steps = case.schedule.duration / step
    if not math.isfinite(steps) or steps > ABSURD_STEPS:
        key = "numerics.dt" if n.dt is not None else "numerics.dt_max"
        time = "the run's time" if case.schedule.stepped else "loading.strain / loading.q"
        return (
            f"warning: {case.source}: about {steps:.2g} steps ({time} / "
            f"{key}); the run may not end in any reasonable time (bound it with --max-wall "
            "or numerics.max_wall)"
        )
    return None
