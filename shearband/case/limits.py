"""What a case may ask of a run, checked before anything runs: its length in time, its
steps, its frames and cell values, and whether a rigid drive can carry its rate.

Each check raises a :class:`~shearband.errors.CrossKeyError` naming the key to change
and the bound (the bounds are in :mod:`shearband.case.schema`).
"""

from __future__ import annotations

from ..errors import CrossKeyError
from ..model.grid import cell_centres
from ..model.initial import initial_profile
from ..model.loading import rigid_capacity
from ..model.overburden import Overburden
from ..model.schedule import Schedule
from ..physics.params import Parameters
from .schema import MAX_OUTPUT_VALUES, MAX_STEPS, MAX_TIME
from .specs import InitialSpec, LayerSpec, LoadingSpec, NumericsSpec, OutputSpec

#: The keys a run's time is made of (``experiment``: the conversion of ``loading.omega`` to q).
RUN_TIME_KEYS = ("loading.strain", "loading.q", "loading.omega", "loading.schedule", "experiment")


def check_steps(numerics: NumericsSpec, schedule: Schedule) -> None:
    """Refuse a step that implies more than :data:`MAX_STEPS` steps over the run's time (every
    segment of a schedule counted): a fixed ``numerics.dt``, or a cap ``numerics.dt_max``, below
    which the run takes at least that many steps."""
    fixed = numerics.dt is not None
    step = numerics.dt if fixed else numerics.dt_max
    if step is None:
        return
    key = "numerics.dt" if fixed else "numerics.dt_max"
    t_end = schedule.duration
    steps = t_end / step
    if not steps <= MAX_STEPS:
        what = "the run's time" if schedule.stepped else "loading.strain / loading.q"
        at_least, at_most = ("", "") if fixed else (" at least", " at most")
        raise CrossKeyError(
            f"{what} / {key} = {steps:.3g} steps{at_least} ({t_end:.3g} tau in steps of{at_most} "
            f"{step:.3g}) is more than a run may take ({MAX_STEPS:.0e}); raise {key}",
            key=key,
            involved=(key, *RUN_TIME_KEYS),
        )


def check_duration(schedule: Schedule) -> None:
    """Refuse a run longer than :data:`MAX_TIME` (its clock would no longer resolve its steps)."""
    t_end = schedule.duration
    if not t_end <= MAX_TIME:
        rate = "the rates of loading.schedule" if schedule.stepped else "loading.q"
        raise CrossKeyError(
            f"at {rate} the run lasts t = {t_end:.3g} tau, longer than a run may last "
            f"({MAX_TIME:.0e} tau: beyond it the clock, one double, no longer resolves the "
            "steps); lower loading.strain or raise the rate",
            key="loading.strain",
            involved=RUN_TIME_KEYS,
        )


def frame_count(strain: float, every: float, extra: int = 0) -> int:
    """An upper bound of the frames of a run (without building their list)."""
    return int(min(strain / every, 1e18)) + 2 + extra


def check_size(layer: LayerSpec, output: OutputSpec, loading: LoadingSpec) -> None:
    """Refuse a run whose frames would hold more cell values than :data:`MAX_OUTPUT_VALUES`."""
    values = layer.cells * frame_count(loading.strain, output.every, len(output.strains))
    if values > MAX_OUTPUT_VALUES:
        raise CrossKeyError(
            f"layer.cells x frames = {values:.3g} cell values is more than a run may "
            f"write ({MAX_OUTPUT_VALUES:.0e}); lower layer.cells or raise output.every",
            key="layer.cells",
            involved=("layer.cells", "output.every", "loading.strain", "output.strains"),
        )


def check_rigid(loading: LoadingSpec, params: Parameters, layer: LayerSpec, initial: InitialSpec) -> None:
    """Rigid loading needs q_b below the layer's maximum plastic rate."""
    if not loading.rigid:
        return
    y = cell_centres(layer.width, layer.cells)
    pressure = Overburden.at_depths(y, layer.width, layer.overburden)
    max_rate = rigid_capacity(initial_profile(initial, y), params, pressure)
    if loading.q >= max_rate:
        raise CrossKeyError(
            f"rigid loading cannot carry q = {loading.q:.4g}: the initial layer is too compact, "
            f"its maximum average plastic rate 2*eps0*C0*mean(Lambda(chi_0)) is {max_rate:.4g} "
            f"at any stress (raise initial.chi, lower the rate or use mode = 'elastic')",
            key="loading.mode",
            # the capacity reads the initial profile on the layer's cells, the pressure and the material
            involved=("loading.mode", "loading.q", "loading.omega", "experiment", "initial", "layer", "material"),
        )
