"""The figures of a closed-loop run: settling, overshoot, steady error, recovery, rest.

The figures (:func:`step_figures`, :func:`recovery_time`, :func:`rest_figures`) are
computed on the speed averaged over one vane pitch, (phi(t) - phi(t - T)) / T with
T = 2 pi / (N |setpoint|): the torque of an N-vane motor ripples N times per revolution
(with N = 4 the speed ripples by about +-10 % at 40 rad/s, which no controller sampled at
200 Hz removes), and that average is what a tachometer or the mean of the position
derivative shows. The ripple itself is reported beside it. They apply to any
:class:`~airmotor_sim.evaluation.runners.ClosedLoopResult`, offline or recorded over DDS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.evaluation.runners import ClosedLoopResult, run_closed_loop
from airmotor_sim.evaluation.scenario import BACKWARD_SPEED, FORWARD_SPEED, STANDARD_SCENARIO
from airmotor_sim.physics.params import MotorParams


def pitch_average(t: np.ndarray, phi: np.ndarray, window: float) -> np.ndarray:
    """Return the speed averaged over the preceding ``window`` seconds at each sample.

    Parameters
    ----------
    t, phi : numpy.ndarray
        Sample times (s, increasing) and angles (rad).
    window : float
        Averaging time in s (> 0); the first samples average over what is there.

    Returns
    -------
    numpy.ndarray
        (phi(t) - phi(t - window)) / window, phi interpolated linearly.
    """
    start = np.maximum(t - window, t[0])
    span = t - start
    travelled = phi - np.interp(start, t, phi)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(span > 0.0, travelled / np.where(span > 0.0, span, 1.0), 0.0)


def pitch_time(vanes: int, speed: float) -> float:
    """Return the time the rotor takes to turn one vane pitch 2 pi / N at ``speed``."""
    return 2.0 * math.pi / (vanes * abs(speed))


def time_window(result: ClosedLoopResult, t0: float, t1: float) -> np.ndarray:
    """Return the mask of the samples of ``result`` in [t0, t1) (to within 1 ns)."""
    return (result.t >= t0 - 1e-9) & (result.t < t1 - 1e-9)


def settling_time(t: np.ndarray, error: np.ndarray, t0: float, tolerance: float) -> float:
    """Return how long after ``t0`` the error stays within +-``tolerance``.

    Parameters
    ----------
    t, error : numpy.ndarray
        Sample times in s and the error at each (any unit).
    t0 : float
        Start of the step or disturbance, s.
    tolerance : float
        Half-width of the band, in the unit of ``error``.

    Returns
    -------
    float
        Time from ``t0`` to the first sample after the last one outside the band, s; 0
        if none is outside, inf if the last sample is.
    """
    outside = np.nonzero(np.abs(error) > tolerance)[0]
    if not len(outside):
        return 0.0
    if outside[-1] + 1 >= len(t):
        return math.inf
    return float(t[outside[-1] + 1] - t0)


def _settling(t: np.ndarray, speed: np.ndarray, t0: float, target: float,
              band: float) -> float:
    return settling_time(t, speed - target, t0, band * abs(target))


def mean_speed(result: ClosedLoopResult, t0: float, t1: float) -> float:
    """Return the mean speed over whole vane pitches inside [t0, t1).

    Parameters
    ----------
    result : ClosedLoopResult
        A run.
    t0, t1 : float
        The window in s.

    Returns
    -------
    float
        Angle travelled between the first and the last pitch boundary crossed in the
        window, divided by the time between them (rad/s); the plain mean of the speed
        samples if fewer than two boundaries are crossed.
    """
    mask = time_window(result, t0, t1)
    t, phi = result.t[mask], result.phi[mask]
    pitch = 2.0 * math.pi / result.vanes
    index = np.floor(phi / pitch)
    crossings = np.nonzero(np.diff(index))[0]
    if len(crossings) < 2:
        return float(np.mean(result.omega[mask]))

    def crossing(i: int) -> tuple[float, float]:
        boundary = pitch * max(index[i], index[i + 1])
        frac = (boundary - phi[i]) / (phi[i + 1] - phi[i])
        return t[i] + frac * (t[i + 1] - t[i]), boundary

    (ta, pa), (tb, pb) = crossing(crossings[0]), crossing(crossings[-1])
    return float((pb - pa) / (tb - ta))


def _relative_error(result: ClosedLoopResult, t0: float, t1: float, target: float) -> float:
    return 100.0 * (mean_speed(result, t0, t1) - target) / abs(target)


@dataclass(frozen=True)
class StepFigures:
    """Response to a setpoint step.

    Attributes
    ----------
    settling_time : float
        Time after the step until the pitch-averaged speed stays within the band of
        the setpoint, s (inf if it never does within the window).
    overshoot : float
        Largest excursion of the pitch-averaged speed beyond the setpoint, in % of the
        step size.
    steady_state_error : float
        (mean speed - setpoint) / |setpoint| over the last ``hold`` seconds, in %.
    ripple : float
        Peak-to-peak of the instantaneous speed over the same interval, rad/s.
    """

    settling_time: float
    overshoot: float
    steady_state_error: float
    ripple: float


def step_figures(result: ClosedLoopResult, t0: float, t1: float, previous: float,
                 target: float, band: float = 0.02, hold: float = 0.3) -> StepFigures:
    """Measure the response to a step from ``previous`` to ``target`` at ``t0``.

    Parameters
    ----------
    result : ClosedLoopResult
        A run.
    t0, t1 : float
        Time of the step and end of the window to look at, s.
    previous, target : float
        Setpoint before and after the step, rad/s (target != 0).
    band : float
        Relative settling band (0.02 = +-2 %).
    hold : float
        Length of the steady-state window at the end, s.

    Returns
    -------
    StepFigures
        The figures.
    """
    mask = time_window(result, t0, t1)
    t = result.t[mask]
    speed = pitch_average(result.t, result.phi, pitch_time(result.vanes, target))[mask]
    direction = math.copysign(1.0, target - previous)
    overshoot = max(0.0, float(np.max((speed - target) * direction))) / abs(target - previous)
    steady = time_window(result, t1 - hold, t1)
    return StepFigures(settling_time=_settling(t, speed, t0, target, band),
                       overshoot=100.0 * overshoot,
                       steady_state_error=_relative_error(result, t1 - hold, t1, target),
                       ripple=float(np.ptp(result.omega[steady])))


def recovery_time(result: ClosedLoopResult, t0: float, t1: float, target: float,
                  band: float = 0.02) -> float:
    """Return the time after a disturbance at ``t0`` until the speed stays in the band.

    Parameters
    ----------
    result : ClosedLoopResult
        A run.
    t0, t1 : float
        Time of the disturbance and end of the window, s.
    target : float
        The setpoint, rad/s (!= 0).
    band : float
        Relative band (0.02 = +-2 %), on the pitch-averaged speed.

    Returns
    -------
    float
        Seconds (0 if it never leaves the band, inf if it does not return in the window).
    """
    mask = time_window(result, t0, t1)
    speed = pitch_average(result.t, result.phi, pitch_time(result.vanes, target))[mask]
    return _settling(result.t[mask], speed, t0, target, band)


#: Below this |omega| (rad/s) the rotor counts as at rest, above MOVING_SPEED as moving.
AT_REST_SPEED = 1e-6
MOVING_SPEED = 0.05


@dataclass(frozen=True)
class RestFigures:
    """Behaviour at setpoint 0.

    Attributes
    ----------
    peak_speed : float
        Largest |omega| (instantaneous) in the window, rad/s.
    breakaways : int
        Times the rotor started to move (|omega| above MOVING_SPEED) after being at
        rest (|omega| below AT_REST_SPEED) in the window: a hunting loop breaks the
        rotor away again and again (stick-slip limit cycle).
    """

    peak_speed: float
    breakaways: int


def rest_figures(result: ClosedLoopResult, t0: float, t1: float) -> RestFigures:
    """Measure how the rotor stays at rest over [t0, t1) (setpoint 0 there).

    Parameters
    ----------
    result : ClosedLoopResult
        A run.
    t0, t1 : float
        The window in s.

    Returns
    -------
    RestFigures
        The figures.
    """
    mask = time_window(result, t0, t1)
    speed = np.abs(result.omega[mask])
    breakaways, resting = 0, False
    for value in speed:
        if value <= AT_REST_SPEED:
            resting = True
        elif value > MOVING_SPEED and resting:
            breakaways += 1
            resting = False
    return RestFigures(peak_speed=float(np.max(speed)), breakaways=breakaways)


@dataclass(frozen=True)
class StandardFigures:
    """The figures of :data:`STANDARD_SCENARIO` for one motor.

    Attributes
    ----------
    forward, backward : StepFigures
        Steps 0 -> 40 rad/s and 0 -> -30 rad/s.
    forward_recovery, backward_recovery : float
        Recovery after the 1 N m load steps against the motion, s.
    forward_load_error, backward_load_error : float
        (mean speed - setpoint) / |setpoint| over the last 0.3 s under load, %.
    rest : RestFigures
        Setpoint 0 from 0.5 s after the stop command to the backward step.
    """

    forward: StepFigures
    forward_recovery: float
    forward_load_error: float
    rest: RestFigures
    backward: StepFigures
    backward_recovery: float
    backward_load_error: float


def standard_figures(params: MotorParams, config: ControllerConfig) -> StandardFigures:
    """Run :data:`STANDARD_SCENARIO` with the speed loop and measure it.

    Parameters
    ----------
    params : MotorParams
        The motor.
    config : ControllerConfig
        The controller.

    Returns
    -------
    StandardFigures
        The figures to compare with :data:`TARGETS`.
    """
    return measure_standard(run_closed_loop(params, config, STANDARD_SCENARIO))


def measure_standard(run: ClosedLoopResult) -> StandardFigures:
    """Return the figures of a run of :data:`STANDARD_SCENARIO` (offline or recorded)."""
    return StandardFigures(
        forward=step_figures(run, 0.0, 1.0, 0.0, FORWARD_SPEED),
        forward_recovery=recovery_time(run, 1.0, 1.6, FORWARD_SPEED),
        forward_load_error=_relative_error(run, 1.3, 1.6, FORWARD_SPEED),
        rest=rest_figures(run, 2.1, 5.1),
        backward=step_figures(run, 5.1, 5.9, 0.0, BACKWARD_SPEED),
        backward_recovery=recovery_time(run, 5.9, 6.5, BACKWARD_SPEED),
        backward_load_error=_relative_error(run, 6.2, 6.5, BACKWARD_SPEED),
    )
