"""A run's frames: the strains they are saved at, and what each one holds.

:func:`frame_strains` gives the nominal strains of a case's frames (every
``output.every``, the final strain, and the extra ones: ``output.strains`` and
a schedule's steps); :func:`cell_fields` the cell arrays of a state; a
:class:`Frame` is one saved frame, as the trackers
(:mod:`shearband.run.trackers`) see it.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from ..case.schedule import FRAME_TOLERANCE
from ..case.schema import MAX_FRAMES
from ..model.layer import LayerModel
from ..physics.observables import finite_or_missing
from ..physics.volume import misalignment_bias, volume


@dataclass
class Frame:
    """One saved frame: time, strain, stress, cell fields and observables."""

    index: int
    time: float
    strain: float
    stress: float
    fields: dict[str, np.ndarray]
    observables: dict[str, float]

    def is_finite(self) -> bool:
        """Whether every number of the frame is finite, NaN allowed only in the observables'
        MISSING_COLUMNS (no band, no theory) and in ``log10_q`` where ``q = 0`` (nothing else
        non-finite may reach the files)."""
        numbers = [self.time, self.strain, self.stress]
        fields = dict(self.fields)
        log10_q = fields.pop("log10_q", None)
        return (
            all(math.isfinite(float(x)) for x in numbers)
            and finite_or_missing(self.observables)
            and all(bool(np.all(np.isfinite(v))) for v in fields.values())
            and (log10_q is None or bool(np.all(np.isfinite(log10_q) | (fields.get("q") == 0.0))))
        )


def frame_strains(
    strain: float, every: float, extra: tuple[float, ...] = (), steps: tuple[float, ...] = ()
) -> list[float]:
    """Nominal strains of the frames: 0, every, 2 every, ..., the final strain, ``extra`` and the
    schedule's ``steps``.

    ``extra`` and ``steps`` are taken in ascending order; one within
    :data:`~shearband.case.schedule.FRAME_TOLERANCE` ``every`` of the nearest
    frame so far (a regular one other than 0, or the previous extra) replaces
    that frame, but each step has a frame of its own, at its strain: an extra
    strain that near a step is the step's frame, two steps are two frames, and
    the final frame stays at the final strain beside a step.  O(n log n) in the
    frames; more than :data:`~shearband.case.schema.MAX_FRAMES` frames are
    refused before any list is built (``ValueError``; validation refuses such
    a case first).
    """
    ratio = strain / every
    if not ratio <= MAX_FRAMES or len(extra) + len(steps) > MAX_FRAMES:
        raise ValueError(f"{ratio:.3g} regular and {len(extra) + len(steps)} extra frames: more than {MAX_FRAMES}")
    count = int(math.floor(ratio * (1.0 + 1e-12)))
    regular = [k * every for k in range(count + 1)]
    if strain - regular[-1] > 1e-9 * every:
        regular.append(strain)
    else:
        regular[-1] = strain
    tol = FRAME_TOLERANCE * every
    stepped = set(steps)
    fixed = [False] * len(regular)  # a step's frame (and the final one, for a step): kept where it is
    added: list[float] = []
    added_step: list[bool] = []
    for e in sorted({*extra, *steps}):
        step = e in stepped
        i = bisect.bisect_left(regular, e)
        k = min((j for j in (i - 1, i) if 0 <= j < len(regular)), key=lambda j: abs(regular[j] - e))
        if added and abs(added[-1] - e) < abs(regular[k] - e):
            if abs(added[-1] - e) <= tol and not (step and added_step[-1]):
                if not added_step[-1]:  # (an extra next to a step: the step's frame)
                    added[-1], added_step[-1] = e, step
            else:
                added.append(e)
                added_step.append(step)
        elif k > 0 and abs(regular[k] - e) <= tol and not (step and (fixed[k] or k == len(regular) - 1)):
            if not fixed[k]:
                regular[k], fixed[k] = e, step
        else:
            added.append(e)
            added_step.append(step)
    return sorted(regular + added)


def log10_rate(q: np.ndarray) -> np.ndarray:
    """``log10 |q|``, NaN where ``q = 0`` (a subnormal rate keeps its finite logarithm)."""
    a = np.abs(np.asarray(q, dtype=np.float64))
    out = np.full(a.shape, np.nan)
    np.log10(a, out=out, where=a > 0.0)
    return out


def cell_fields(model: LayerModel, u: np.ndarray) -> dict[str, np.ndarray]:
    """Cell arrays of a frame: chi, q, log10_q (NaN where q = 0: no rate to take the log of), v,
    eta, m, Lambda."""
    chi, s = model.split(u)
    p = model.params
    st = model.flow(s, chi)
    return {
        "chi": chi.copy(),
        "q": st.q,
        "log10_q": log10_rate(st.q),
        "v": volume(chi, p),
        "eta": misalignment_bias(chi, p) if p.misalignment else np.zeros_like(chi),
        "m": st.m,
        "Lambda": st.lam,
    }
