"""Step-size control: carry a state to a target time, step by step.

The controller owns the loop of attempts; a stepper (``shearband.solvers.base``)
only attempts one step.  An attempt that fails (non-finite values, chi <= 0,
Newton not converging) or whose error norm exceeds 1 is rejected and retried
with a smaller step; a run stops with a named :class:`SolverStopped` when the
step would fall below ``dt_min`` or the retries run out.  Target times are
hit exactly.  After every accepted step ``on_step(state)`` is called: that is
where progress, interrupts and wall-clock checkpoints hook in.

After a rejection the step does not grow straight back into it: a rejected
attempt of size ``dt_r`` caps the accepted steps that follow at
``regrowth_cap dt_r``, the cap grows by ``regrowth_rate`` per accepted step
and is lifted once it passes ``dt_r`` (:class:`StepControl`).  Without it a
failure (chi <= 0 in a stage) is retried at dt/4, the error test lets the
step grow x4 back to where it failed, and the pair repeats.

The controller's memory (the cap, the last accepted step of the predictive
limit) is its own :class:`~shearband.solvers.state.ControlHistory`, kept in
the state's history beside the stepper's, so a resumed run continues exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import SolverStopped, StepFailed
from .base import Stepper
from .settings import StepControl
from .state import ControlHistory, History, SolverState

__all__ = ["NUMERICAL_ERRORS", "Controller", "SolverState", "StepControl", "numerical_failure"]


#: What an attempted step may raise when its numbers break down, and nothing else: the
#: project's :class:`StepFailed` (non-convergence, chi <= 0, non-finite values), floating-point
#: errors (``FloatingPointError``, ``ZeroDivisionError``, ``OverflowError``), a singular
#: linear system (``LinAlgError``; scipy.linalg raises numpy's) and numpy's and scipy's
#: warnings, raised as errors by the floating-point policy of a run.  Each is a failed
#: attempt, retried with a smaller step; anything else (``ValueError``, ``TypeError``, ...)
#: is a programming error and propagates as one.
NUMERICAL_ERRORS: tuple[type[BaseException], ...] = (
    StepFailed,
    FloatingPointError,
    ZeroDivisionError,
    OverflowError,
    np.linalg.LinAlgError,
    RuntimeWarning,
)


def numerical_failure(exc: BaseException) -> StepFailed:
    """``exc`` as a :class:`StepFailed` with a one-line reason."""
    if isinstance(exc, StepFailed):
        return exc
    args = exc.args
    # OverflowError of a float power carries (errno, text)
    text = args[1] if len(args) == 2 and isinstance(args[1], str) else str(exc)
    text = " ".join(text.split()) or type(exc).__name__
    return StepFailed(f"{type(exc).__name__} ({text[:120]})")


@dataclass
class Controller:
    stepper: Stepper
    control: StepControl = field(default_factory=StepControl)

    def initial_state(self, t: float, u: np.ndarray, dt: float) -> SolverState:
        return SolverState(t=t, u=u.copy(), dt=dt, history=History(self.stepper.start(t, u)))

    def _exponent(self) -> float:
        p = self.stepper.estimate_order
        return 1.0 / ((self.stepper.order if p is None else p) + 1)

    def _factor(self, error: float) -> float:
        c = self.control
        grow = min(c.grow, self.stepper.max_step_ratio)
        if error == 0.0:
            return grow
        return min(grow, max(c.shrink, c.safety * error ** (-self._exponent())))

    def predictive_step(self, previous: ControlHistory, dt: float, error: float) -> float:
        """Gustafsson's predictive limit on the next step (as in RODAS and RADAU5)::

            dt_new = safety dt (dt / dt_acc) (err_acc / err)^k err^-k,   k = 1/(estimate order + 1)

        with ``dt_acc``, ``err_acc`` the previous accepted step and its error
        (``accepted_dt``, ``accepted_error`` of the controller's history, so a
        resumed run continues exactly).  It damps the oscillation of the
        elementary rule, which grows the step until a rejection and repeats.
        """
        if previous.accepted_dt is None or previous.accepted_error is None:
            return np.inf
        c = self.control
        k = self._exponent()
        err = max(error, 1e-10)
        factor = (
            c.safety * (dt / float(previous.accepted_dt)) * (float(previous.accepted_error) / err) ** k * err ** (-k)
        )
        return dt * min(c.grow, max(c.shrink, factor))

    def advance_to(
        self, state: SolverState, t_end: float, on_step: Callable[[SolverState], None] | None = None
    ) -> SolverState:
        """Advance ``state`` in place to exactly ``t_end``."""
        c = self.control
        retries = 0
        while state.t < t_end:
            remaining = t_end - state.t
            wanted = c.dt_fixed if c.dt_fixed is not None else min(state.dt, c.dt_max)
            last = wanted >= remaining * (1.0 - 1e-12)
            # Adaptive: two equal steps rather than a full one and a sliver, so
            # the last step before a target is at least half the wanted one and
            # the step ratio stays bounded (BDF2 needs that).
            split = c.dt_fixed is None and remaining < 2.0 * wanted
            dt = remaining if last else (0.5 * remaining if split else wanted)
            if state.t + dt <= state.t:  # the step would not move the clock
                raise SolverStopped(
                    "step size below the time resolution", f"dt = {dt:.3g} at t = {state.t:.6g} does not advance time"
                )
            try:
                result = self.stepper.attempt(state.t, state.u, dt, state.history.stepper)
                self.stepper.model.check(result.u)
                if c.dt_fixed is not None and not self.stepper.implicit and result.error > c.explicit_blowup:
                    raise StepFailed(f"explicit step unstable: local error {result.error:.3g} x tolerance")
            except NUMERICAL_ERRORS as exc:  # an attempt that broke the arithmetic failed, no more
                failure = numerical_failure(exc)
                state.rejected += 1
                retries += 1
                if c.dt_fixed is not None:
                    raise SolverStopped(
                        "step failed", f"{failure.reason} at t = {state.t:.6g} with fixed dt = {dt:.3g}"
                    ) from None
                self._retry(state, dt * 0.25, retries, failure.reason)
                self._cap_after_rejection(state, dt, failed=True)
                continue
            state.newton_iterations += result.newton_iterations
            if c.dt_fixed is None and result.error > 1.0:
                state.rejected += 1
                retries += 1
                self._retry(
                    state, dt * self._factor(result.error), retries, f"local error {result.error:.3g} x tolerance"
                )
                self._cap_after_rejection(state, dt, failed=False)
                continue
            retries = 0
            state.t = t_end if last else state.t + dt
            state.u = result.u
            state.steps += 1
            if c.dt_fixed is not None:
                state.history = History(result.history)
            else:
                proposal, control = self._next_step(state.history.control, dt, result.error, last, state.dt)
                state.history = History(result.history, control)
                if proposal < c.dt_min:  # accepted steps that keep shrinking: stop, do not creep
                    raise SolverStopped(
                        "step size below dt_min",
                        f"after an accepted step at t = {state.t:.6g}, the next would be "
                        f"{proposal:.3g} < {c.dt_min:.3g}",
                    )
                state.dt = proposal
            if on_step is not None:
                on_step(state)
        return state

    def _next_step(
        self, previous: ControlHistory, dt: float, error: float, last: bool, wanted: float
    ) -> tuple[float, ControlHistory]:
        """The step after an accepted one of ``dt`` with ``error``, and the controller's history then.

        ``last``: the step was cut to hit the target, so the ``wanted`` one resumes
        (within the ratio bound); ``previous``: the history before the step.
        """
        control = ControlHistory()
        proposal = dt * self._factor(error)
        if self.stepper.predictive_control:
            proposal = min(proposal, self.predictive_step(previous, dt, error))
            control = ControlHistory(accepted_dt=dt, accepted_error=max(1e-2, error))
        if last:
            proposal = min(max(proposal, wanted), dt * self.stepper.max_step_ratio)
        return self._capped(previous, control, proposal)

    def _cap_after_rejection(self, state: SolverState, dt: float, failed: bool) -> None:
        """Record the regrowth cap of a rejected attempt of size ``dt`` in the controller's history."""
        c = self.control
        if c.regrowth_cap is None or not (failed or c.cap_after_error):
            return
        control = replace(state.history.control, regrowth_cap=c.regrowth_cap * dt, regrowth_release=dt)
        state.history = replace(state.history, control=control)

    def _capped(
        self, previous: ControlHistory, control: ControlHistory, proposal: float
    ) -> tuple[float, ControlHistory]:
        """``proposal`` within the regrowth cap of ``previous``, and ``control`` with the grown cap.

        The cap bounds the next step, then grows by ``regrowth_rate``; once
        it passes the rejected step (``regrowth_release``) it is dropped.
        """
        if previous.regrowth_cap is None or previous.regrowth_release is None:
            return proposal, control
        cap, release = float(previous.regrowth_cap), float(previous.regrowth_release)
        grown = cap * self.control.regrowth_rate
        if grown <= release:
            control = replace(control, regrowth_cap=grown, regrowth_release=release)
        return min(proposal, max(cap, self.control.dt_min)), control

    def _retry(self, state: SolverState, dt: float, retries: int, reason: str) -> None:
        c = self.control
        if dt < c.dt_min:
            raise SolverStopped(
                "step size below dt_min", f"{reason} at t = {state.t:.6g}, dt would be {dt:.3g} < {c.dt_min:.3g}"
            )
        if retries > c.max_retries:
            raise SolverStopped("too many rejected steps", f"{retries} in a row at t = {state.t:.6g}: {reason}")
        state.dt = dt
