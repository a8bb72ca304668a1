"""Integrators for the hybrid motor model: the node's RK4, an error-controlled pair, a reference.

All three integrate the same :meth:`AirMotorModel.derivatives` between events and apply
the same transitions at them:

- a vane passage: phi leaves the current sector; the sector index steps and
  :meth:`AirMotorModel.volume_jump` is applied at the crossing;
- the rotor speed reaching zero while sliding: omega is set to 0 and stiction decides
  whether the rotor sticks;
- breakaway of a stuck rotor: |drive + load torque| exceeds M_c;
- a second-order spool reaching its stroke moving outward: it is held at the end stop
  with its velocity zeroed (an inelastic stop).

The two compiled ones share one kernel, :func:`integrate_k`: the lumped model's call of
the step loop :func:`integrate_hybrid_k`, which the cell model
(:mod:`airmotor_sim.physics.cells`) runs too, on its array state with its own
operations (``model_rhs`` ... ``model_write``, :func:`~airmotor_sim.physics.jit.by_state`:
one loop, one step, one root finder for both, the lumped arithmetic unchanged). It splits a step at the
first event inside it (located by regula falsi on the states inside the step: BS3's
dense output, RK4's sub-steps) and carries on from there, so that the order of the
method holds across vane passages, and controls each step's local error with an
embedded estimate:

- :class:`FixedStepIntegrator`, what the real-time node calls every tick: classical
  RK4 at ``max_step``, within the stability limit of
  :func:`~airmotor_sim.physics.model.pressure_stiffness_k` (valve flow, leakage, wall
  heat, spools) as before, cut where its embedded third-order estimate exceeds the
  tolerance, which includes a step beyond the stability limit of another fast rate
  (at the node's defaults this does not happen in ordinary running, so its steps, and
  results, are plain RK4's);
- :class:`ErrorControlledIntegrator`, the offline default: Bogacki-Shampine 3(2), whose
  steps follow its error estimate (up to ``max_step``), with samples interpolated.

:class:`AdaptiveIntegrator` wraps :func:`scipy.integrate.solve_ivp` with terminal
events at the same instants; at a tight tolerance it is the accuracy reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, ClassVar, Sequence

import numpy as np

from airmotor_sim.physics import jit
from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.model import (
    BREAKAWAY,
    SPOOL_A_STOP,
    SPOOL_B_STOP,
    M_A,
    M_B,
    M_EXHAUSTED,
    M_SUPPLIED,
    OMEGA,
    P_A,
    P_B,
    PASSAGE_DOWN,
    PASSAGE_UP,
    PHI,
    SPOOL_A,
    SPOOL_A_RATE,
    SPOOL_B,
    SPOOL_B_RATE,
    ZERO_SPEED,
    AirMotorModel,
    Constants,
    Mode,
    MotorState,
    ValveCommand,
    Vector,
    apply_command,
    apply_command_k,
    apply_event,
    apply_event_k,
    chamber_volumes_k,
    derivatives_k,
    event_functions,
    guard,
    motion_direction_k,
    outputs_k,
    pressure_stiffness_k,
)

#: RK4's stability limit on the negative real axis is 2.785 (2.83 on the imaginary axis):
#: h * rate <= RK4_STABLE_STEP, with a margin. The node's check of a motor's fast rates
#: (airmotor_sim.driver.motor_parameters.check_integrable) counts the steps with it.
RK4_STABLE_STEP = 2.0

#: Halvings of a step searched for the negative side of a guard that starts at zero.
MAX_HALVINGS = 40
#: Events in a row at the start of a step before the step is taken regardless.
MAX_INSTANT_EVENTS = 8


class NonFiniteStateError(FloatingPointError):
    """The integration produced a non-finite or non-positive-pressure state."""


#: Stepping methods of the kernels: RK4 with an embedded third-order error estimate
#: (the node's fixed step) and Bogacki-Shampine 3(2) (the offline default).
RK4, BS3 = range(2)
#: Order of each method's error estimate (the local error of its lower-order solution
#: is O(h^ERROR_ORDER)), which sets the exponent of the step-size controller.
ERROR_ORDER = (4.0, 3.0)

# Bogacki-Shampine 3(2) (Bogacki & Shampine 1989; scipy's RK23): the third-order solution
# is kept, the second-order one estimates the error, and the last stage is f at the new
# point (first same as last).
_S21, _S32 = 1.0 / 2.0, 3.0 / 4.0
_S41, _S42, _S43 = 2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0
_T1, _T2, _T3, _T4 = -5.0 / 72.0, 1.0 / 12.0, 1.0 / 9.0, -1.0 / 8.0

# The shared kernels below combine states only through the operations of this section
# (jit.by_state): the lumped model's state is a tuple of 12 floats (written out slot by
# slot, so that its arithmetic is that of earlier releases), the cell model's a numpy
# array; each operation has an implementation for both, chosen by the state's type, so
# that one step, one root finder and one step loop serve both models.


@jit.by_state('x')
def axpy(x, h: float, k):
    """Return x + h k."""


@jit.by_state('x')
def add(x, k):
    """Return x + k."""


@jit.by_state('k')
def scale(h: float, k):
    """Return h k."""


@jit.by_state('x0')
def interpolate(x0, x1, k1, k_last, h: float, theta: float):
    """Return the state at t0 + theta h inside a step x0 -> x1 of size h whose ends have
    the derivatives k1 and k_last: the cubic Hermite interpolant, third order as BS3."""


@axpy.register(False)
@kernel
def _axpy(x: Vector, h: float, k: Vector) -> Vector:
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7],
            x[8] + h * k[8], x[9] + h * k[9], x[10] + h * k[10], x[11] + h * k[11])


@add.register(False)
@kernel
def _add(x: Vector, k: Vector) -> Vector:
    return (x[0] + k[0], x[1] + k[1], x[2] + k[2], x[3] + k[3], x[4] + k[4], x[5] + k[5],
            x[6] + k[6], x[7] + k[7], x[8] + k[8], x[9] + k[9], x[10] + k[10], x[11] + k[11])


@scale.register(False)
@kernel
def _scale(h: float, k: Vector) -> Vector:
    return (h * k[0], h * k[1], h * k[2], h * k[3], h * k[4], h * k[5], h * k[6], h * k[7],
            h * k[8], h * k[9], h * k[10], h * k[11])


@axpy.register(True)
@kernel
def _array_axpy(x: np.ndarray, h: float, k: np.ndarray) -> np.ndarray:
    return x + h * k


@add.register(True)
@kernel
def _array_add(x: np.ndarray, k: np.ndarray) -> np.ndarray:
    return x + k


@scale.register(True)
@kernel
def _array_scale(h: float, k: np.ndarray) -> np.ndarray:
    return h * k


@interpolate.register(True)
@kernel
def _hermite(y0, y1, f0, f1, h: float, theta: float):
    """Return the cubic Hermite interpolant at theta of y0 -> y1 (slopes f0, f1) over a
    step h: of floats, or of arrays element by element."""
    delta = y1 - y0
    return y0 + theta * (delta + (1.0 - theta) * (h * f0 - delta
                                                  + theta * (2.0 * delta - h * (f0 + f1))))


@interpolate.register(False)
@kernel
def _interpolate(x0: Vector, x1: Vector, k1: Vector, k_last: Vector, h: float,
                 theta: float) -> Vector:
    """Return the state at t0 + theta h inside a step x0 -> x1: the cubic Hermite
    interpolant of the two ends and their derivatives, third order as BS3 itself."""
    return (_hermite(x0[0], x1[0], k1[0], k_last[0], h, theta),
            _hermite(x0[1], x1[1], k1[1], k_last[1], h, theta),
            _hermite(x0[2], x1[2], k1[2], k_last[2], h, theta),
            _hermite(x0[3], x1[3], k1[3], k_last[3], h, theta),
            _hermite(x0[4], x1[4], k1[4], k_last[4], h, theta),
            _hermite(x0[5], x1[5], k1[5], k_last[5], h, theta),
            _hermite(x0[6], x1[6], k1[6], k_last[6], h, theta),
            _hermite(x0[7], x1[7], k1[7], k_last[7], h, theta),
            _hermite(x0[8], x1[8], k1[8], k_last[8], h, theta),
            _hermite(x0[9], x1[9], k1[9], k_last[9], h, theta),
            _hermite(x0[10], x1[10], k1[10], k_last[10], h, theta),
            _hermite(x0[11], x1[11], k1[11], k_last[11], h, theta))


# The model's operations of the shared kernels, each taking the model's constants m first
# (the lumped model's c; the cell model's (c, cc)) and its discrete state mode, a tuple
# (sector or segment, a_drives, stuck); the cell model registers its implementations in
# airmotor_sim.physics.cells.


@jit.by_state('x')
def model_command(m, x, mode: tuple, valve_a: float, valve_b: float, load: float) -> tuple:
    """Return (x, mode) brought in line with new inputs."""


@jit.by_state('x')
def model_direction(m, x, mode: tuple, load: float) -> float:
    """Return +1 or -1, the direction the rotor moves (or, at rest, starts to move) in."""


@jit.by_state('x')
def model_rhs(m, x, mode: tuple, direction: float, valve_a: float, valve_b: float,
              load: float):
    """Return dx/dt, the direction of motion (the sign of Coulomb friction) held."""


@jit.by_state('x')
def model_stiffness(m, x, mode: tuple, valve_a: float, valve_b: float) -> float:
    """Return the fastest rate of the gas and the valves in 1/s (RK4's step cap)."""


@jit.by_state('x')
def model_finite(m, x) -> bool:
    """Return True if every state is finite and every pressure positive."""


@jit.by_state('x')
def model_guard(m, kind: int, x, mode: tuple, direction: float, load: float) -> float:
    """Return the guard of an event: negative before it, crossing zero upwards at it."""


@jit.by_state('x')
def model_event(m, kind: int, x, mode: tuple, load: float) -> tuple:
    """Return (x, mode) after the transition of an event at state x."""


@jit.by_state('x')
def model_accepted(m, x, mode: tuple):
    """Return the state after a step without event (the cells refresh their port slots)."""


@jit.by_state('x')
def model_write(m, row: np.ndarray, t: float, x, mode: tuple, valve_a: float,
                valve_b: float) -> None:
    """Write the sample row of a state at time t."""


@kernel
def rk4_stages(m: tuple, x, k1, mode: tuple,
               direction: float, valve_a: float, valve_b: float, load: float,
               h: float) -> tuple:
    """Return the classical fourth-order Runge-Kutta step of size h from x, and its k4.

    ``k1`` is f(x) (:func:`model_rhs`); the direction of motion (for the sign of Coulomb
    friction) is held over the step.
    """
    k2 = model_rhs(m, axpy(x, 0.5 * h, k1), mode, direction, valve_a, valve_b, load)
    k3 = model_rhs(m, axpy(x, 0.5 * h, k2), mode, direction, valve_a, valve_b, load)
    k4 = model_rhs(m, axpy(x, h, k3), mode, direction, valve_a, valve_b, load)
    return axpy(x, h / 6.0, add(axpy(k1, 2.0, add(k2, k3)), k4)), k4


@kernel
def embedded_step(m: tuple, method: int, x, k1,
                  mode: tuple, direction: float, valve_a: float, valve_b: float,
                  load: float, h: float) -> tuple:
    """Return (x_new, error estimate, f(x_new)) of a step of size h from x.

    As :func:`rk4_stages`. RK4's estimate is the difference to the third-order solution
    with the weights (1/6, 1/3, 1/3, 0, 1/6) on k1..k4 and f(x_new): h (k4 - f(x_new)) / 6.
    """
    if method == RK4:
        x_new, k4 = rk4_stages(m, x, k1, mode, direction, valve_a, valve_b,
                               load, h)
        k5 = model_rhs(m, x_new, mode, direction, valve_a, valve_b, load)
        return x_new, axpy(scale(h / 6.0, k4), -h / 6.0, k5), k5
    k2 = model_rhs(m, axpy(x, h * _S21, k1), mode, direction, valve_a, valve_b, load)
    k3 = model_rhs(m, axpy(x, h * _S32, k2), mode, direction, valve_a, valve_b, load)
    x_new = axpy(axpy(axpy(x, h * _S41, k1), h * _S42, k2), h * _S43, k3)
    k4 = model_rhs(m, x_new, mode, direction, valve_a, valve_b, load)
    error = axpy(axpy(axpy(scale(h * _T1, k1), h * _T2, k2), h * _T3, k3), h * _T4, k4)
    return x_new, error, k4


@kernel
def _error_ratio(x0, x1, error, rtol: float, atol) -> float:
    """Return max_i |error_i| / (atol_i + rtol max(|x0_i|, |x1_i|)); phi has atol only.

    The rotor angle is unwrapped and grows without bound, so a relative tolerance on it
    would loosen the phase of the vane passages as the run goes on.
    """
    ratio = abs(error[PHI]) / atol[PHI]
    for i in range(1, len(x0)):
        ratio = max(ratio, abs(error[i]) / (atol[i] + rtol * max(abs(x0[i]), abs(x1[i]))))
    return ratio


@kernel
def _state_at(m: tuple, method: int, x, k1, x1, k_last,
              mode: tuple, direction: float, valve_a: float, valve_b: float, load: float,
              h: float, tau: float):
    """Return the state at tau inside the accepted step x -> x1 of size h.

    BS3: its dense output, the cubic Hermite interpolant, as accurate as the step and
    free. RK4: a step of size tau from x, as the node always located its events (its
    results stay those of earlier releases, bit for bit).
    """
    if method == RK4:
        return rk4_stages(m, x, k1, mode, direction, valve_a, valve_b, load,
                          tau)[0]
    return interpolate(x, x1, k1, k_last, h, tau / h)


@kernel
def _root(m: tuple, kind: int,
          method: int, x0, k1, x1, k_last, h: float, mode: tuple, valve_a: float,
          valve_b: float, load: float, direction: float, tolerance: float) -> tuple:
    """Illinois regula falsi on tau -> guard(state at tau), in (0, h].

    ``model_guard(m, kind, x, mode, direction, load)`` is the model's guard. The states
    inside the step are :func:`_state_at`'s (k1 = f(x0), k_last = f(x1)): BS3's dense
    output, RK4's sub-steps, so the state at the event is as accurate as the step that
    crossed it.
    """
    lo, g_lo = 0.0, model_guard(m, kind, x0, mode, direction, load)
    hi, g_hi, x_hi = h, model_guard(m, kind, x1, mode, direction, load), x1
    if g_lo > 0.0:
        return 0.0, x0
    if g_lo == 0.0:
        # x0 lies on the guard's surface, where the previous event left it (omega = 0
        # at breakaway). Find a point just after it on the negative side, so that the
        # crossing inside the step is bracketed rather than taken to be at 0 again.
        tau = h
        found = False
        for _ in range(MAX_HALVINGS):
            tau *= 0.5
            g_tau = model_guard(m, kind, _state_at(m, method, x0, k1, x1, k_last,
                                                mode, direction, valve_a, valve_b, load, h,
                                                tau),
                             mode, direction, load)
            if g_tau < 0.0:
                lo, g_lo = tau, g_tau
                found = True
                break
        if not found:
            return 0.0, x0
    side = 0
    while hi - lo > tolerance:
        tau = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not lo < tau < hi:
            tau = 0.5 * (lo + hi)
        x_tau = _state_at(m, method, x0, k1, x1, k_last, mode, direction,
                          valve_a, valve_b, load, h, tau)
        g_tau = model_guard(m, kind, x_tau, mode, direction, load)
        if g_tau > 0.0:
            hi, g_hi, x_hi = tau, g_tau, x_tau
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = tau, g_tau
            if side == -1:
                g_hi *= 0.5
            side = -1
            if g_tau == 0.0:
                return tau, x_tau
    return hi, x_hi


@kernel
def _first_event(m: tuple, method: int,
                 x, k1, x1, k_last, h: float, mode: tuple, valve_a: float, valve_b: float,
                 load: float, direction: float, tolerance: float) -> tuple:
    """Return (kind, tau, state) of the first event in the step x -> x1, or kind -1
    (k1 = f(x), k_last = f(x1)).

    The kinds are those of :mod:`airmotor_sim.physics.model`, PASSAGE_UP ... SPOOL_B_STOP
    (the cell model's first two are its segment's ends); the rotor's are armed by
    ``mode[2]``, stuck, the spools' stops in every mode.
    """
    first_kind, first_tau, first_x = -1, h, x1
    stuck = mode[2]
    for kind in (PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED, BREAKAWAY, SPOOL_A_STOP, SPOOL_B_STOP):
        if kind <= BREAKAWAY and (kind == BREAKAWAY) != stuck:
            continue
        if model_guard(m, kind, x1, mode, direction, load) > 0.0:
            tau, x_tau = _root(m, kind, method, x, k1, x1, k_last, h,
                               mode, valve_a, valve_b, load, direction, tolerance)
            if first_kind < 0 or tau < first_tau:
                first_kind, first_tau, first_x = kind, tau, x_tau
    return first_kind, first_tau, first_x


#: Columns of the sample rows written by the integrators' ``sample``.
SAMPLE_COLUMNS = ('t', 'phi', 'omega', 'p_a', 'p_b', 'v_a', 'v_b', 'torque', 'mdot_a',
                  'mdot_b', 'm_a', 'm_b', 'm_supplied', 'm_exhausted', 'x_a', 'x_b')


@model_write.register(False)
@kernel
def _write_sample(c: Constants, row: np.ndarray, t: float, x: Vector, mode: tuple,
                  valve_a: float, valve_b: float) -> None:
    sector, a_drives = mode[0], mode[1]
    v_a, v_b, slope, spool_a, spool_b, mdot_a, mdot_b, _, _ = outputs_k(
        c, x, sector, a_drives, valve_a, valve_b)
    row[0], row[1], row[2], row[3], row[4] = t, x[PHI], x[OMEGA], x[P_A], x[P_B]
    row[5], row[6], row[7] = v_a, v_b, (x[P_A] - x[P_B]) * slope
    row[8], row[9] = mdot_a, mdot_b
    row[10], row[11], row[12], row[13] = x[M_A], x[M_B], x[M_SUPPLIED], x[M_EXHAUSTED]
    row[14], row[15] = spool_a, spool_b


#: Step-size control: safety factor, and the bounds of the ratio of one step to the next
#: (Hairer, Norsett & Wanner I, II.4).
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 5.0
#: A step shorter than this (s) fails the integration: no step gives a finite state
#: within the tolerance.
MIN_STEP = 1e-12
#: The node's RK4 fails the same way below this fraction of its ``max_step`` (1e-8 s at
#: the default 1e-4 s), so that a tick always ends in bounded time: a step cut that far
#: is a state no real-time step can follow (a load torque of 1e12 N m took a minute per
#: 1 ms tick at MIN_STEP). A motor whose lasting rates need steps anywhere near it is
#: refused before (check_integrable: at most 2e5 steps per second, 5e-6 s).
RK4_MIN_STEP_FRACTION = 1e-4


@kernel
def integrate_hybrid_k(m: tuple, method: int, t: float, x,
                       mode: tuple, valve_a: float, valve_b: float, load: float,
                       duration: float, h: float, max_step: float, rtol: float, atol,
                       tolerance: float, rows: np.ndarray, interval: float) -> tuple:
    """Integrate a hybrid model over ``duration`` with error control, split at events,
    writing samples: the one step loop of the lumped and the cell model.

    Each step of ``method`` is accepted when every state's error estimate is within
    atol_i + rtol |x_i| (:func:`_error_ratio`), else retried shorter; a step that gives
    a non-finite state or a non-positive pressure is retried shorter too, and so is one
    beyond the method's stability limit for the model's fastest rate, whose estimate is
    large. BS3's next step is sized from its error, up to ``max_step``. RK4 is the node's
    fixed step: ``max_step``, within ``RK4_STABLE_STEP`` over the model's stiffness as it
    always was, the last step of the interval shorter; only where its estimate exceeds
    the tolerance is the step cut and grown back from the error, to ``max_step`` again
    after a step that needed no retry, so that where nothing is cut the steps, and the
    results, are those of plain RK4. Events are located inside an accepted step by regula
    falsi on states of the same method (:func:`_root`), the jump is applied there and the
    integration goes on from it. Row i of ``rows`` is the state at t + i ``interval``,
    interpolated inside the steps (BS3; RK4 samples at the ends of intervals, as the
    node's ticks are: :func:`sample_intervals_k`).

    Parameters
    ----------
    m : tuple
        The model's constants, the first argument of its operations (``model_*``,
        chosen by the type of x: a tuple the lumped model's, an array the cells').
    x : tuple or numpy.ndarray
        The continuous state.
    mode : tuple
        The discrete state (sector or segment, a_drives, stuck).
    h : float
        Proposed first step in s (<= 0: ``max_step``).
    rows : numpy.ndarray
        Shape (n, columns); n = 0 records nothing.

    Returns
    -------
    tuple
        (ok, x, mode, elapsed, h, rows written): ``h`` is the step proposed for what
        follows; ``ok`` is False if the step had to fall below MIN_STEP, for RK4 below
        RK4_MIN_STEP_FRACTION * max_step (then x is the last state reached, at
        ``elapsed``).
    """
    exponent = -1.0 / ERROR_ORDER[method]
    floor = max(MIN_STEP, RK4_MIN_STEP_FRACTION * max_step) if method == RK4 else MIN_STEP
    x, mode = model_command(m, x, mode, valve_a, valve_b, load)
    written = 0
    if rows.shape[0] > 0:
        model_write(m, rows[0], t, x, mode, valve_a, valve_b)
        written = 1
    if h <= 0.0:
        h = max_step
    done = 0.0
    instant = 0
    retried = False
    k1 = x
    direction = 0.0                  # k1 is f(x) in this direction; 0: not evaluated
    while done < duration:
        moving = model_direction(m, x, mode, load)
        if moving != direction:
            direction = moving
            k1 = model_rhs(m, x, mode, direction, valve_a, valve_b, load)
        h = min(h, max_step)
        if method == RK4:
            stiffness = model_stiffness(m, x, mode, valve_a, valve_b)
            if stiffness * h > RK4_STABLE_STEP:
                h = RK4_STABLE_STEP / stiffness
        if h < floor:
            return False, x, mode, done, h, written
        step = min(h, duration - done)
        x1, error, k_last = embedded_step(m, method, x, k1, mode, direction,
                                          valve_a, valve_b, load, step)
        ratio = _error_ratio(x, x1, error, rtol, atol) if model_finite(m, x1) else math.inf
        if not ratio <= 1.0:
            h = step * (max(MIN_FACTOR, SAFETY * ratio ** exponent) if math.isfinite(ratio)
                        else MIN_FACTOR)
            retried = True
            continue
        if method == RK4 and not retried:
            h = max_step
        else:
            grown = step * (min(MAX_FACTOR, SAFETY * ratio ** exponent) if ratio > 0.0
                            else MAX_FACTOR)
            # A step cut short by the end of the interval does not shrink the next one.
            h = max(grown, h) if step < h else grown
        retried = False
        first_kind, first_tau, first_x = _first_event(m, method, x,
                                                      k1, x1, k_last, step, mode, valve_a,
                                                      valve_b, load, direction, tolerance)
        if first_kind >= 0 and first_tau == 0.0:
            instant += 1
        else:
            instant = 0
        # No event, or events that keep firing without time advancing (a state on the
        # edge of stick/slip): the step is taken whole, so that the loop always progresses.
        event = first_kind >= 0 and instant <= MAX_INSTANT_EVENTS
        taken = first_tau if event else step
        # Samples inside the step, before its event if it has one.
        while written < rows.shape[0] and written * interval - done < taken:
            theta = (written * interval - done) / step
            model_write(m, rows[written], t + written * interval,
                  interpolate(x, x1, k1, k_last, step, theta), mode, valve_a, valve_b)
            written += 1
        if event:
            x, mode = model_event(m, first_kind, first_x, mode, load)
            direction = 0.0
        else:
            x = model_accepted(m, x1, mode)
            k1 = k_last
            instant = 0
        done += taken
        if written < rows.shape[0] and written * interval - done <= 0.0:
            model_write(m, rows[written], t + written * interval, x, mode, valve_a, valve_b)
            written += 1
    while written < rows.shape[0]:           # the last sample time, rounded past the end
        model_write(m, rows[written], t + written * interval, x, mode, valve_a, valve_b)
        written += 1
    return True, x, mode, duration, h, written


@kernel
def sample_intervals_k(m: tuple, t: float, x, mode: tuple,
                       valve_a: float, valve_b: float, load: float, interval: float,
                       rows: np.ndarray, max_step: float, rtol: float, atol,
                       tolerance: float) -> tuple:
    """Advance ``len(rows) - 1`` intervals with the node's RK4, a row at each end.

    Each interval is integrated as one tick of the node is (:func:`integrate_hybrid_k`
    over the interval, from ``max_step``). Returns (ok, x, mode, rows written); on
    failure ``ok`` is False and x is the last state reached.
    """
    x, mode = model_command(m, x, mode, valve_a, valve_b, load)
    model_write(m, rows[0], t, x, mode, valve_a, valve_b)
    no_rows = np.empty((0, rows.shape[1]))
    for i in range(1, rows.shape[0]):
        ok, x, mode, _, _, _ = integrate_hybrid_k(
            m, RK4, t, x, mode, valve_a, valve_b, load, interval, 0.0,
            max_step, rtol, atol, tolerance, no_rows, math.inf)
        if not ok:
            return False, x, mode, i
        model_write(m, rows[i], t + i * interval, x, mode, valve_a, valve_b)
    return True, x, mode, rows.shape[0]


# The lumped model's operations: its kernels of airmotor_sim.physics.model on m = c and
# mode = (sector, a_drives, stuck).


@model_command.register(False)
@kernel
def _lumped_command(c: Constants, x: Vector, mode: tuple, valve_a: float, valve_b: float,
                    load: float) -> tuple:
    x, sector, a_drives, stuck = apply_command_k(c, x, mode[0], mode[1], mode[2], valve_a,
                                                 valve_b, load)
    return x, (sector, a_drives, stuck)


@model_direction.register(False)
@kernel
def _lumped_direction(c: Constants, x: Vector, mode: tuple, load: float) -> float:
    return motion_direction_k(c, x, mode[0], mode[1], load)


@model_rhs.register(False)
@kernel
def _lumped_rhs(c: Constants, x: Vector, mode: tuple, direction: float, valve_a: float,
                valve_b: float, load: float) -> Vector:
    return derivatives_k(c, x, mode[0], mode[1], mode[2], direction, valve_a, valve_b, load)


@model_stiffness.register(False)
@kernel
def _lumped_stiffness(c: Constants, x: Vector, mode: tuple, valve_a: float,
                      valve_b: float) -> float:
    v_a, v_b, _ = chamber_volumes_k(c, x[PHI], mode[0], mode[1])
    return pressure_stiffness_k(c, x, v_a, v_b, valve_a, valve_b)


@model_finite.register(False)
@kernel
def _lumped_finite(c: Constants, x: Vector) -> bool:
    return (math.isfinite(x[PHI] + x[OMEGA] + x[P_A] + x[P_B] + x[M_A] + x[M_B] + x[M_SUPPLIED]
                          + x[M_EXHAUSTED] + x[SPOOL_A] + x[SPOOL_A_RATE] + x[SPOOL_B]
                          + x[SPOOL_B_RATE])
            and x[P_A] > 0.0 and x[P_B] > 0.0)


@model_guard.register(False)
@kernel
def _lumped_guard(c: Constants, kind: int, x: Vector, mode: tuple, direction: float,
                  load: float) -> float:
    return guard(c, kind, x, mode[0], mode[1], direction, load)


@model_event.register(False)
@kernel
def _lumped_event(c: Constants, kind: int, x: Vector, mode: tuple, load: float) -> tuple:
    x, sector, stuck = apply_event_k(c, kind, x, mode[0], mode[1], load)
    return x, (sector, mode[1], stuck)


@model_accepted.register(False)
@kernel
def _lumped_accepted(c: Constants, x: Vector, mode: tuple) -> Vector:
    return x


@kernel
def integrate_k(c: Constants, method: int, t: float, x: Vector, sector: int, a_drives: bool,
                stuck: bool, valve_a: float, valve_b: float, load: float, duration: float,
                h: float, max_step: float, rtol: float, atol: Vector, tolerance: float,
                rows: np.ndarray,
                interval: float) -> tuple[bool, Vector, int, bool, bool, float, float, int]:
    """Integrate the lumped model over ``duration``: :func:`integrate_hybrid_k` on its
    state (rows: SAMPLE_COLUMNS).

    Returns
    -------
    tuple
        (ok, x, sector, a_drives, stuck, elapsed, h, rows written).
    """
    ok, x, mode, elapsed, h, written = integrate_hybrid_k(
        c, method, t, x, (sector, a_drives, stuck), valve_a, valve_b, load, duration, h,
        max_step, rtol, atol, tolerance, rows, interval)
    return ok, x, mode[0], mode[1], mode[2], elapsed, h, written


@kernel
def sample_k(c: Constants, t: float, x: Vector, sector: int, a_drives: bool, stuck: bool,
             valve_a: float, valve_b: float, load: float, interval: float, rows: np.ndarray,
             max_step: float, rtol: float, atol: Vector,
             tolerance: float) -> tuple[bool, Vector, int, bool, bool, int]:
    """Advance ``len(rows) - 1`` intervals of the lumped model with the node's RK4, a row
    at each end (:func:`sample_intervals_k`). Returns (ok, x, sector, a_drives, stuck,
    rows written)."""
    ok, x, mode, written = sample_intervals_k(
        c, t, x, (sector, a_drives, stuck), valve_a, valve_b, load, interval, rows,
        max_step, rtol, atol, tolerance)
    return ok, x, mode[0], mode[1], mode[2], written


#: The ``rows`` argument of :func:`integrate_k` that records nothing.
NO_ROWS = np.empty((0, len(SAMPLE_COLUMNS)))


def state_scale(model: AirMotorModel) -> Vector:
    """Return the scale of each state, against which absolute tolerances are set.

    1 rad, 100 rad/s, the supply pressure for both pressures, the gas mass of both
    chambers at supply pressure for the four masses, and for the spools their stroke and
    the stroke times 2 pi ``valve_bandwidth`` (at least 1 Hz).
    """
    p = model.params
    mass = p.supply_pressure * model.geometry.total_volume / (
        p.gas_constant * p.supply_temperature)
    stroke = p.max_spool_displacement
    speed = 2.0 * math.pi * max(p.valve_bandwidth, 1.0) * stroke
    return (1.0, 100.0, p.supply_pressure, p.supply_pressure, mass, mass, mass, mass,
            stroke, speed, stroke, speed)


@dataclass(frozen=True)
class _KernelIntegrator:
    """What both compiled integrators share: :func:`integrate_k` behind advance and sample.

    A subclass sets ``METHOD`` and declares the field ``max_step`` with its default.

    Parameters
    ----------
    model : AirMotorModel
        The model to integrate.
    rtol : float
        Relative tolerance (keyword only).
    atol : float
        Absolute tolerance, as a fraction of each state's scale (:func:`state_scale`;
        keyword only).
    event_tolerance : float
        Events are located to within this time in s (keyword only).
    """

    METHOD: ClassVar[int]
    model: AirMotorModel
    rtol: float = field(default=1e-6, kw_only=True)
    atol: float = field(default=1e-6, kw_only=True)
    event_tolerance: float = field(default=1e-10, kw_only=True)

    def __post_init__(self) -> None:
        # The kernel's arguments after the inputs, built once.
        object.__setattr__(self, '_tolerances', (
            self.max_step, self.rtol, tuple(self.atol * v for v in state_scale(self.model)),
            self.event_tolerance))

    @cached_property
    def _kernel(self) -> Callable:
        """The kernel compiled for the argument types of :meth:`advance`, which the node
        calls at every tick; made at the first call (a sweep, which only samples, never
        pays for it: a quarter of a millisecond, a sixth of a motor's cost)."""
        state, command = self.model.initial_state(), ValveCommand()
        return jit.specialised(
            integrate_k, self.model.constants, self.METHOD, state.t, state.x,
            state.mode.sector, state.mode.a_drives, state.mode.stuck, command.valve_a,
            command.valve_b, command.load_torque, 0.0, 0.0, *self._tolerances, NO_ROWS,
            math.inf)

    def _fill(self, state: MotorState, command: ValveCommand, interval: float,
              rows: np.ndarray) -> tuple[bool, Vector, int, bool, bool, float]:
        """Integrate ``len(rows) - 1`` intervals into ``rows``; (ok, x, mode..., elapsed)."""
        mode = state.mode
        ok, x, sector, a_drives, stuck, elapsed, _, _ = integrate_k(
            self.model.constants, self.METHOD, state.t, state.x, mode.sector, mode.a_drives,
            mode.stuck, command.valve_a, command.valve_b, command.load_torque,
            (rows.shape[0] - 1) * interval, 0.0, *self._tolerances, rows, interval)
        return ok, x, sector, a_drives, stuck, elapsed

    @staticmethod
    def _result(start: MotorState, duration: float, ok: bool, x: Vector, sector: int,
                a_drives: bool, stuck: bool, elapsed: float) -> MotorState:
        """Wrap a kernel's result as the state at ``start.t + duration``, or raise."""
        if not ok:
            raise NonFiniteStateError(
                f'non-finite or non-positive state: no step down to the shortest allowed '
                f'gives a finite state with positive pressures within the tolerance at '
                f't = {start.t + elapsed:.6f} s, from phi={x[PHI]!r}, '
                f'omega={x[OMEGA]!r}, p_a={x[P_A]!r}, p_b={x[P_B]!r}')
        old = start.mode
        new = old if (sector, a_drives, stuck) == (old.sector, old.a_drives, old.stuck) \
            else Mode(sector, a_drives, stuck)
        return MotorState(start.t + duration, x, new)

    def advance(self, state: MotorState, command: ValveCommand, duration: float,
                constants: tuple | None = None) -> MotorState:
        """Integrate from ``state`` over ``duration`` seconds with constant inputs.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the interval.
        duration : float
            Length of the interval in s (>= 0).
        constants : tuple, optional
            Disturbed constants of the model (:meth:`AirMotorModel.disturbed_constants`:
            same structure and types) to integrate with instead of the model's; the
            tolerances stay the model's (its parameters are unchanged).

        Returns
        -------
        MotorState
            The state at ``state.t + duration``.

        Raises
        ------
        NonFiniteStateError
            If no step, down to :data:`MIN_STEP` (RK4: :data:`RK4_MIN_STEP_FRACTION` of
            ``max_step``), gives a finite state with positive
            pressures within the tolerance; the caller decides how to recover (the
            input state is never modified).
        """
        mode = state.mode
        ok, x, sector, a_drives, stuck, elapsed, _, _ = self._kernel(
            self.model.constants if constants is None else constants, self.METHOD, state.t,
            state.x, mode.sector, mode.a_drives,
            mode.stuck, command.valve_a, command.valve_b, command.load_torque, duration, 0.0,
            *self._tolerances, NO_ROWS, math.inf)
        return self._result(state, duration, ok, x, sector, a_drives, stuck, elapsed)

    def sample(self, state: MotorState, command: ValveCommand, interval: float,
               count: int) -> tuple[np.ndarray, MotorState]:
        """Advance ``count`` intervals in one call, recording a row after each.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the run.
        interval : float
            Sample interval in s.
        count : int
            Number of intervals.

        Returns
        -------
        rows : numpy.ndarray
            Shape (count + 1, len(SAMPLE_COLUMNS)); row 0 is the start state.
        final : MotorState
            The state at ``state.t + count * interval``.

        Raises
        ------
        NonFiniteStateError
            As :meth:`advance`.
        """
        rows = np.empty((count + 1, len(SAMPLE_COLUMNS)))
        return rows, self._result(state, count * interval,
                                  *self._fill(state, command, interval, rows))


@dataclass(frozen=True)
class FixedStepIntegrator(_KernelIntegrator):
    """Classical RK4 with steps of ``max_step``, split at events: the node's integrator.

    The step is ``max_step`` (a tick's interval is split into such steps, the last one
    shorter), within ``RK4_STABLE_STEP / pressure_stiffness_k`` (the valve flow, and the
    leakage's, the wall heat's and the spools' rates where those options are on) as in
    earlier releases. It is shorter only where the embedded third-order estimate
    (:func:`embedded_step`) exceeds the tolerance: in a fast transient, or where
    ``max_step`` is beyond RK4's stability limit for a rate that cap does not see (a
    light rotor's viscous friction or gas spring); after a step that needed no retry it
    is ``max_step`` again. At the node's defaults no step is retried in ordinary running,
    so the results are those of plain RK4, bit for bit (test_paper_model_unchanged).

    Parameters
    ----------
    max_step : float
        Nominal (largest) step in s (default 1e-4; the node passes its ``max_step``,
        default 1e-3).
    model, rtol, atol, event_tolerance
        As :class:`_KernelIntegrator`'s; the tolerances are those of the error estimate.
    """

    METHOD: ClassVar[int] = RK4
    max_step: float = 1e-4

    def _fill(self, state: MotorState, command: ValveCommand, interval: float,
              rows: np.ndarray) -> tuple[bool, Vector, int, bool, bool, float]:
        # Interval by interval, as the node's ticks (sample_k).
        mode = state.mode
        ok, x, sector, a_drives, stuck, written = sample_k(
            self.model.constants, state.t, state.x, mode.sector, mode.a_drives, mode.stuck,
            command.valve_a, command.valve_b, command.load_torque, interval, rows,
            *self._tolerances)
        return ok, x, sector, a_drives, stuck, (written - 1) * interval


@dataclass(frozen=True)
class ErrorControlledIntegrator(_KernelIntegrator):
    """Bogacki-Shampine 3(2) with step-size control, split at events: the offline default.

    Each step is accepted when every state's local error estimate is within
    ``atol * scale_i + rtol * |x_i|`` (the scales of :func:`state_scale`; the rotor angle
    has the absolute part only), else retried shorter; steps are at most ``max_step``.
    Events are located and applied as in :class:`FixedStepIntegrator`, on steps of the
    same pair; samples are interpolated inside the steps (cubic Hermite). Compiled with
    numba where present, like the node's kernels. Why this pair: docs/model.md,
    "Integration".

    Parameters
    ----------
    max_step : float
        Largest step in s.
    model, rtol, atol, event_tolerance
        As :class:`_KernelIntegrator`'s.
    """

    METHOD: ClassVar[int] = BS3
    max_step: float = 1e-3


@dataclass(frozen=True)
class AdaptiveIntegrator:
    """:func:`scipy.integrate.solve_ivp` between events, restarted after each event.

    Parameters
    ----------
    model : AirMotorModel
        The model to integrate.
    method : str
        A solve_ivp method; 'LSODA' (default) copes with the stiff laminar band.
    rtol : float
        Relative tolerance.
    """

    model: AirMotorModel
    method: str = 'LSODA'
    rtol: float = 1e-8

    def _atol(self) -> np.ndarray:
        return self.rtol * np.array(state_scale(self.model))

    def advance(self, state: MotorState, command: ValveCommand,
                duration: float) -> MotorState:
        """Integrate from ``state`` over ``duration`` seconds with constant inputs.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the interval.
        duration : float
            Length of the interval in s.

        Returns
        -------
        MotorState
            The state at ``state.t + duration``.
        """
        return self.trajectory(state, command, [state.t + duration])[-1]

    def trajectory(self, state: MotorState, command: ValveCommand,
                   times: Sequence[float]) -> list[MotorState]:
        """Integrate once over the whole horizon and return the states at ``times``.

        Parameters
        ----------
        state : MotorState
            Start state.
        command : ValveCommand
            Inputs, constant over the horizon.
        times : sequence of float
            Increasing sample times in s, each > ``state.t``; the last ends the run.

        Returns
        -------
        list of MotorState
            One state per sample time (the discrete state in force at that time).

        Raises
        ------
        NonFiniteStateError
            If solve_ivp fails.
        """
        model = self.model
        state = apply_command(model, state, command)
        t, x, mode = state.t, state.x, state.mode
        # Imported here: scipy.integrate takes most of a second to import, and a node,
        # which never runs this integrator, would pay it at every start.
        from scipy.integrate import solve_ivp

        times = np.asarray(times, dtype=float)
        t_end = float(times[-1])
        atol = self._atol()
        samples: list[MotorState] = []
        while True:
            guards = event_functions(model, x, mode, command)
            kinds = list(guards)
            events = []
            for kind in kinds:
                def event(_t: float, y: np.ndarray, g=guards[kind]) -> float:
                    return g(tuple(y))
                event.terminal = True
                event.direction = 1.0
                events.append(event)
            pending = times[times > t]
            direction = motion_direction_k(model.constants, x, mode.sector, mode.a_drives,
                                           command.load_torque)
            sol = solve_ivp(lambda _t, y, d=direction: derivatives_k(
                                model.constants, tuple(y), mode.sector, mode.a_drives,
                                mode.stuck, d, command.valve_a, command.valve_b,
                                command.load_torque),
                            (t, t_end), np.array(x), method=self.method, rtol=self.rtol,
                            atol=atol, events=events, t_eval=pending)
            if sol.status == -1:
                raise NonFiniteStateError(f'solve_ivp failed at t = {sol.t[-1]:.6f} s: '
                                          f'{sol.message}')
            samples.extend(MotorState(float(ts), tuple(float(v) for v in sol.y[:, i]), mode)
                           for i, ts in enumerate(sol.t))
            if sol.status == 0:
                return samples
            t_event, index = min((float(hits[0]), i) for i, hits in enumerate(sol.t_events)
                                 if len(hits))
            x = tuple(float(v) for v in sol.y_events[index][0])
            x, mode = apply_event(model, kinds[index], x, mode, command)
            t = t_event
