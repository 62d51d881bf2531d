"""The step controller: target times, rejections, stops, and the step-ratio bound.

Problems (``shearband.solvers.controller.Controller.advance_to``), with a
scripted stepper whose "error norm" of each attempt is given in advance
(its state is ``u = t``, so every accepted step is visible):

* targets are hit exactly (``state.t == t_end`` bit for bit) whatever the
  step sizes, and the accepted steps add up to the target;
* an attempt with error > 1 is rejected and retried with
  ``dt * max(shrink, safety * err^(-1/(order+1)))``; a failed attempt
  (StepFailed) is retried with dt / 4;
* the run stops with ``SolverStopped("step size below dt_min")`` or
  ``SolverStopped("too many rejected steps")``;
* only numerical failures are retried (floating-point errors, a singular
  matrix, StepFailed); a programming error (ValueError, TypeError, ...)
  propagates from the first attempt;
* consecutive accepted steps never grow by more than ``max_step_ratio``
  (BDF2: 2.4), also across targets where the last step is cut short;
  checked with the scripted stepper and with the real BDF2 on a small layer;
* after a rejection of size ``dt_r`` the accepted steps stay below the
  regrowth cap ``0.8 dt_r``, then ``0.88 dt_r``, ... until it passes ``dt_r``
  (failures always; error-test rejections unless ``cap_after_error`` is
  off; no cap with ``regrowth_cap = None``), across targets, and a run
  continued from a copy of its state (cap in the history) equals the
  uninterrupted one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from shearband.errors import SolverStopped, StepFailed
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.params import make_parameters
from shearband.solvers.base import Stepper, StepResult, Tolerances
from shearband.solvers.controller import Controller, StepControl
from shearband.solvers.implicit import BDF2
from shearband.solvers.state import StepperHistory


class _NoModel:
    """The controller only asks the model to check a state."""

    def __init__(self) -> None:
        self.checked = 0

    def check(self, u: np.ndarray) -> None:
        self.checked += 1


class ScriptedStepper(Stepper):
    """A stepper whose attempts return scripted error norms (a number, or an exception to raise).

    After the script runs out every attempt returns ``default``.  ``u`` is
    the time itself, so ``u`` of the last accepted step equals ``state.t``
    up to rounding.  It subclasses :class:`Stepper` only to inherit the
    class attributes the controller reads; no model or numerics are used.
    """

    name = "scripted"
    implicit = True

    def __init__(self, errors: list[Any] = (), default: float = 0.5, order: int = 1, max_step_ratio: float = np.inf):
        super().__init__(_NoModel(), Tolerances())
        self.script = list(errors)
        self.default = default
        self.order = order
        self.max_step_ratio = max_step_ratio
        self.attempts: list[tuple[float, float]] = []

    def start(self, t: float, u: np.ndarray) -> StepperHistory:
        return StepperHistory()

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        self.attempts.append((t, dt))
        err = self.script.pop(0) if self.script else self.default
        if isinstance(err, Exception):
            raise err
        return StepResult(u0 + dt, float(err), StepperHistory(), 0)


def run(stepper: ScriptedStepper, targets: list[float], dt0: float = 0.01, **control):
    ctl = Controller(stepper, StepControl(**control))
    state = ctl.initial_state(0.0, np.zeros(1), dt0)
    accepted: list[float] = []
    last_t = [0.0]

    def on_step(st):
        accepted.append(st.t - last_t[0])
        last_t[0] = st.t

    for t_end in targets:
        ctl.advance_to(state, t_end, on_step)
        assert state.t == t_end  # exactly, not approximately
    return state, accepted


@pytest.mark.parametrize("default", [0.0, 0.3, 0.7])
def test_targets_are_hit_exactly(default):
    """Awkward targets (0.1, 0.3, 1/3, 1, 7.77) are reached bit for bit, the steps adding up to them."""
    targets = [0.1, 0.3, 1.0 / 3.0, 1.0, 7.77]
    stepper = ScriptedStepper(default=default)
    state, accepted = run(stepper, targets)
    assert state.u[0] == pytest.approx(7.77, rel=1e-12)
    assert sum(accepted) == pytest.approx(7.77, rel=1e-12)
    assert state.steps == len(accepted) == stepper.model.checked
    assert state.rejected == 0


@pytest.mark.parametrize(
    "failure",
    [
        FloatingPointError("overflow encountered in exp"),
        ZeroDivisionError("float division by zero"),
        OverflowError(34, "Numerical result out of range"),
        np.linalg.LinAlgError("Singular matrix"),
        StepFailed("Newton did not converge"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_numerical_failure_is_a_rejected_attempt(failure):
    """Each numerical failure of an attempt is retried with dt / 4, counted as rejected."""
    stepper = ScriptedStepper([failure], default=0.5)
    ctl = Controller(stepper, StepControl())
    state = ctl.initial_state(0.0, np.zeros(1), 0.01)
    ctl.advance_to(state, 0.1)
    assert stepper.attempts[1] == (0.0, pytest.approx(0.0025, rel=1e-14))
    assert state.rejected == 1 and state.t == 0.1


@pytest.mark.parametrize(
    "bug",
    [
        ValueError("operands could not be broadcast together"),
        TypeError("unsupported operand type(s)"),
        KeyError("F"),
        IndexError("index 5 is out of bounds"),
        AttributeError("no 'u_prev'"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_a_programming_error_in_a_step_is_not_retried(bug):
    """A ValueError, TypeError, ... inside an attempt propagates as itself after one attempt:
    it is not retried down to dt_min and reported as a numerical stop."""
    stepper = ScriptedStepper([bug], default=0.5)
    ctl = Controller(stepper, StepControl())
    state = ctl.initial_state(0.0, np.zeros(1), 0.01)
    with pytest.raises(type(bug)) as raised:
        ctl.advance_to(state, 0.1)
    assert raised.value is bug
    assert len(stepper.attempts) == 1 and state.rejected == 0


def test_error_above_one_is_rejected_and_retried_smaller():
    """Error 4 (order 1): rejected, retried with dt * 0.9 * 4^(-1/2) = 0.45 dt, then accepted."""
    stepper = ScriptedStepper([4.0, 0.5], default=0.5)
    ctl = Controller(stepper, StepControl())
    state = ctl.initial_state(0.0, np.zeros(1), 0.01)
    ctl.advance_to(state, 1.0)
    (t0, dt0), (t1, dt1) = stepper.attempts[:2]
    assert t0 == t1 == 0.0  # the retry starts from the same time
    assert dt1 == pytest.approx(0.45 * dt0, rel=1e-14)
    assert state.rejected == 1
    assert state.u[0] == pytest.approx(1.0, rel=1e-12)  # the rejected step left no trace


def test_huge_error_shrinks_by_at_most_the_shrink_factor():
    """Error 1e6 would ask for dt * 1e-3; the controller shrinks by the floor 0.2 instead."""
    stepper = ScriptedStepper([1e6], default=0.5)
    state, _ = run(stepper, [1.0])
    assert stepper.attempts[1][1] == pytest.approx(0.2 * stepper.attempts[0][1], rel=1e-14)


def test_failed_attempt_is_retried_with_a_quarter_step():
    """A StepFailed (e.g. Newton not converging) rejects the attempt and retries with dt / 4."""
    stepper = ScriptedStepper([StepFailed("Newton did not converge"), 0.5])
    state, _ = run(stepper, [1.0])
    assert stepper.attempts[1][1] == pytest.approx(0.25 * stepper.attempts[0][1], rel=1e-14)
    assert state.rejected == 1


def test_stops_when_the_step_falls_below_dt_min():
    """Error 100 on every attempt: dt shrinks by 0.2 each time until it would drop below dt_min."""
    stepper = ScriptedStepper(default=100.0)
    with pytest.raises(SolverStopped) as info:
        run(stepper, [1.0], dt0=1e-3, dt_min=1e-6, max_retries=1000)
    assert info.value.reason == "step size below dt_min"
    assert "local error 100 x tolerance" in str(info.value)
    smallest = min(dt for _, dt in stepper.attempts)
    assert 1e-6 <= smallest < 5e-6  # it tried every step down to dt_min, and no smaller
    assert info.value.exit_code == 3


def test_accepted_steps_that_keep_shrinking_stop_at_dt_min():
    """Error 0.95 on every attempt (order 1): each accepted step proposes 0.92 dt, forever smaller.

    The run must stop with a named reason once a proposal falls below dt_min,
    not creep towards the target without end.
    """
    stepper = ScriptedStepper(default=0.95)
    with pytest.raises(SolverStopped) as info:
        run(stepper, [1.0], dt0=1e-3, dt_min=1e-6)
    assert info.value.reason == "step size below dt_min"
    assert "after an accepted step" in info.value.detail
    assert min(dt for _, dt in stepper.attempts) >= 1e-6


def test_a_step_that_does_not_move_the_clock_stops_the_run():
    """At t = 1e300 a step of 1e280 leaves t unchanged in float64: a named stop, not an endless loop."""
    stepper = ScriptedStepper(default=0.5)
    ctl = Controller(stepper, StepControl(dt_min=1e-300, grow=1.0))
    state = ctl.initial_state(1e300, np.zeros(1), 1e280)
    with pytest.raises(SolverStopped) as info:
        ctl.advance_to(state, 2e300)
    assert info.value.reason == "step size below the time resolution"
    assert stepper.attempts == []


def test_stops_after_too_many_rejections():
    """Error 1.5 on every attempt (shrink ~0.73 each): stops after max_retries + 1 rejections in a row."""
    stepper = ScriptedStepper(default=1.5)
    with pytest.raises(SolverStopped) as info:
        run(stepper, [1.0], dt0=1e-3, dt_min=1e-300, max_retries=5)
    assert info.value.reason == "too many rejected steps"
    assert len(stepper.attempts) == 6
    assert "6 in a row" in str(info.value)


def test_rejections_in_a_row_are_counted_from_the_last_accepted_step():
    """Five rejections, an accepted step, five more: never more than max_retries = 5 in a row."""
    script = [1.5] * 5 + [0.5] + [1.5] * 5
    stepper = ScriptedStepper(script, default=0.5)
    state, _ = run(stepper, [1.0], dt0=1e-3, max_retries=5)
    assert state.rejected == 10


def test_fixed_step_failure_stops_at_once():
    """With ``dt_fixed`` a failed attempt is not retried: SolverStopped("step failed") naming the dt."""
    stepper = ScriptedStepper([0.5, StepFailed("non-finite values")])
    with pytest.raises(SolverStopped) as info:
        run(stepper, [1.0], dt_fixed=0.1)
    assert info.value.reason == "step failed"
    assert "non-finite values" in str(info.value) and "fixed dt = 0.1" in str(info.value)
    assert len(stepper.attempts) == 2


def ratios(steps: list[float]) -> np.ndarray:
    s = np.asarray(steps)
    return s[1:] / s[:-1]


@pytest.mark.parametrize("targets", [[10.0], list(np.linspace(0.05, 3.0, 12))], ids=["one", "many"])
def test_step_ratio_bound_of_a_scripted_stepper(targets):
    """Error 0 asks for growth by ``grow = 4``; with max_step_ratio 2.4 no step grows by more than 2.4."""
    stepper = ScriptedStepper(default=0.0, max_step_ratio=2.4)
    _, accepted = run(stepper, targets, dt0=1e-4)
    r = ratios(accepted)
    assert r.max() <= 2.4 * (1 + 1e-12)
    assert r.max() >= 2.4 * (1 - 1e-12)  # the bound is reached, so this test is not vacuous
    unbounded, free = run(ScriptedStepper(default=0.0), targets, dt0=1e-4)
    assert ratios(free).max() > 2.4  # without the bound the controller would grow faster


def test_bdf2_step_ratio_bound_on_a_layer():
    """The real BDF2 (max_step_ratio 2.4) on 12 cells, 8 frame targets: consecutive steps within 2.4."""
    assert BDF2.max_step_ratio == 2.4
    p = make_parameters("sand", "on")
    grid = Grid(20.0, 12)
    chi = 0.1 + 0.12 * np.exp(-((grid.centres - 8.0) ** 2) / 8.0)
    model = LayerModel(p, grid, ElasticLoading(1e-3, 300.0), ell=2.0)
    ctl = Controller(BDF2(model, Tolerances(rtol=1e-3)), StepControl())
    state = ctl.initial_state(0.0, np.append(chi, 0.46), 1e-3)
    times = [state.t]
    for t_end in np.linspace(2.5, 20.0, 8):
        ctl.advance_to(state, float(t_end), lambda st: times.append(st.t))
        assert state.t == t_end
    r = ratios(list(np.diff(times)))
    assert r.size > 10
    assert r.max() <= 2.4 * (1 + 1e-12)


def accepted_after(stepper: ScriptedStepper, **control) -> list[float]:
    """The sizes of the first five accepted steps from dt = 0.01 with ``stepper``'s script."""
    _, accepted = run(stepper, [10.0], dt0=0.01, **control)
    return accepted[:5]


def test_a_failure_caps_the_regrowth_then_releases_it():
    """A failed attempt at dt = 0.01, then error 0 (which asks for x4 growth):

    the retry is 0.0025; without the cap the next steps are 0.01 (straight
    back into the failure) and 0.04.  With the cap (0.8, growing 1.1 a step):
    0.008, 0.0088, 0.00968 (the cap passes 0.01 after that), then x4 again.
    """
    free = accepted_after(ScriptedStepper([StepFailed("stage left chi > 0")], default=0.0), regrowth_cap=None)
    assert free[:3] == pytest.approx([0.0025, 0.01, 0.04], rel=1e-12)
    capped = accepted_after(ScriptedStepper([StepFailed("stage left chi > 0")], default=0.0))
    assert capped == pytest.approx([0.0025, 0.008, 0.0088, 0.00968, 0.03872], rel=1e-12)


def test_an_error_rejection_caps_unless_told_not_to():
    """Error 4 at dt = 0.01 (order 1): the retry is 0.0045, then error 0 asks for 0.018.

    The cap (set by the error test by default) holds the next step at 0.008;
    with ``cap_after_error = False`` only failures cap, and the step grows to 0.018.
    """
    capped = accepted_after(ScriptedStepper([4.0], default=0.0))
    assert capped[:2] == pytest.approx([0.0045, 0.008], rel=1e-12)
    free = accepted_after(ScriptedStepper([4.0], default=0.0), cap_after_error=False)
    assert free[:2] == pytest.approx([0.0045, 0.018], rel=1e-12)


def test_the_cap_lives_in_the_history_and_a_copy_of_the_state_continues_exactly():
    """Targets every 0.025 after a failure at dt = 0.01, the cap growing 2 % a step: it outlives the first
    target and is in the controller's part of ``state.history`` there (none of it in the stepper's).

    A run stopped at t = 0.025 (cap active) and continued from a deep copy
    of its state by a new controller and stepper ends where the
    uninterrupted one does, with the same step size and counts; the cap
    changed the run (the uncapped one takes other steps).
    """
    import copy

    targets = [0.025 * k for k in range(1, 12)]
    whole, _ = run(ScriptedStepper([StepFailed("non-finite values")], default=0.0), targets, regrowth_rate=1.02)
    free, _ = run(ScriptedStepper([StepFailed("non-finite values")], default=0.0), targets, regrowth_cap=None)
    assert free.steps != whole.steps
    ctl = Controller(ScriptedStepper([StepFailed("non-finite values")], default=0.0), StepControl(regrowth_rate=1.02))
    state = ctl.initial_state(0.0, np.zeros(1), 0.01)
    ctl.advance_to(state, targets[0])
    assert state.history.control.regrowth_cap is not None and state.history.stepper == StepperHistory()
    copied = copy.deepcopy(state)
    fresh = Controller(ScriptedStepper(default=0.0), StepControl(regrowth_rate=1.02))
    for t_end in targets[1:]:
        fresh.advance_to(copied, t_end)
    assert copied.t == whole.t and copied.dt == whole.dt
    assert (copied.steps, copied.rejected) == (whole.steps, whole.rejected)
