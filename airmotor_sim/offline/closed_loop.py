"""Offline closed loop: the motor model and the speed loop in one process, deterministic.

Every control sample (1 / control_rate) the loop reads the model's speed, computes the
valve commands (:class:`~airmotor_sim.control.speed_loop.SpeedLoop`) and the
:class:`~airmotor_sim.physics.integrators.FixedStepIntegrator` advances the model over the
sample with those commands held (zero-order hold), as the motor node does with the last
command it received.

:func:`run_driver_loop` closes the same loop around the motor driver core instead
(:class:`~airmotor_sim.driver.runtime.MotorRuntime` on its simulated clock, as motor_node
with ``publish_clock``): the controller then sees what motor_node publishes, through
its sensor models, and its commands act through the command dead time; the scenario
can change the supply pressure and inject faults.

The figures of a run (:func:`step_figures`, :func:`recovery_time`, :func:`rest_figures`)
are computed on the speed averaged over one vane pitch, (phi(t) - phi(t - T)) / T with
T = 2 pi / (N |setpoint|): the torque of an N-vane motor ripples N times per revolution
(with N = 4 the speed ripples by about +-10 % at 40 rad/s, which no controller sampled at
200 Hz removes), and that average is what a tachometer or the mean of the position
derivative shows. The ripple itself is reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from airmotor_sim.control.speed_loop import ControllerConfig, LoopOutput, SpeedLoop
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams


@dataclass(frozen=True)
class Event:
    """A change of the inputs at time ``time`` (s): a new setpoint and/or load torque.

    Attributes
    ----------
    time : float
        When the change happens, s from the start.
    setpoint : float or None
        New speed setpoint in rad/s; None keeps the current one.
    load_torque : float or None
        New external load torque in N m (positive in +phi); None keeps the current one.
    supply_pressure : float or None
        New absolute supply pressure in Pa (a parameter change, as ``ros2 param set``);
        None keeps the current one. Only :func:`run_driver_loop`.
    fault : tuple of (str, bool), or None
        A fault of :mod:`airmotor_sim.driver.faults` to inject (True) or clear (False).
        Only :func:`run_driver_loop`.
    """

    time: float
    setpoint: float | None = None
    load_torque: float | None = None
    supply_pressure: float | None = None
    fault: tuple[str, bool] | None = None


@dataclass(frozen=True)
class Scenario:
    """A sequence of input changes over a run of ``duration`` seconds, from rest.

    Attributes
    ----------
    duration : float
        Length of the run in s.
    events : tuple of Event
        Changes in time order; before the first, setpoint and load are 0.
    """

    duration: float
    events: tuple[Event, ...]

    def __post_init__(self) -> None:
        times = [event.time for event in self.events]
        if times != sorted(times) or any(not 0.0 <= t <= self.duration for t in times):
            raise ValueError('scenario events must be in time order within [0, duration]')


@dataclass
class ClosedLoopResult:
    """One closed-loop run sampled at the control rate.

    Attributes
    ----------
    t, setpoint, load_torque, phi, omega, u : numpy.ndarray
        Time (s), setpoint (rad/s), load torque (N m), angle (rad), speed (rad/s) at
        each control sample and the output u (m) computed there.
    vanes : int
        N of the motor.
    measured : numpy.ndarray or None
        The speed the controller last received at each sample, rad/s
        (:func:`run_driver_loop`: the published velocity, through the sensor models).
    air_supplied : numpy.ndarray or None
        Air drawn from the supply since the start, kg (:func:`run_driver_loop`).
    """

    t: np.ndarray
    setpoint: np.ndarray
    load_torque: np.ndarray
    phi: np.ndarray
    omega: np.ndarray
    u: np.ndarray
    vanes: int
    measured: np.ndarray | None = None
    air_supplied: np.ndarray | None = None


class Controller(Protocol):
    """What :func:`run_loop` drives: the interface of :class:`SpeedLoop`."""

    def set_setpoint(self, speed: float) -> None: ...

    def measure(self, speed: float, t: float) -> None: ...

    def step(self, t: float) -> LoopOutput: ...


def _due(pending: list[Event], t: float, tolerance: float) -> list[Event]:
    """Remove and return the events due at ``t``: an event at t applies from the first
    sample at or after t (to within ``tolerance``, s)."""
    due = []
    while pending and pending[0].time <= t + tolerance:
        due.append(pending.pop(0))
    return due


def run_loop(params: MotorParams, controller: Controller, sample_time: float,
             scenario: Scenario, max_step: float = 1e-4, feedback_every: int = 1,
             feedback_lag: int = 0) -> ClosedLoopResult:
    """Run the model with a controller sampled every ``sample_time`` from rest.

    Parameters
    ----------
    params : MotorParams
        Validated motor parameters.
    controller : Controller
        A :class:`SpeedLoop` or anything with its interface (a baseline).
    sample_time : float
        Control sample time in s.
    scenario : Scenario
        Setpoint and load changes.
    max_step : float
        Largest integration step in s.
    feedback_every : int
        The controller receives a speed measurement every this many samples (1: every
        sample; 2 at 200 Hz imitates joint_states at 100 Hz).
    feedback_lag : int
        Age of each measurement when it arrives, in samples.

    Returns
    -------
    ClosedLoopResult
        The samples of the run.
    """
    if feedback_every < 1 or feedback_lag < 0:
        raise ValueError('feedback_every must be >= 1 and feedback_lag >= 0')
    if any(e.supply_pressure is not None or e.fault is not None for e in scenario.events):
        raise ValueError('supply pressure changes and faults need run_driver_loop')
    model = AirMotorModel(params)
    integrator = FixedStepIntegrator(model, max_step)
    count = int(round(scenario.duration / sample_time))
    rows = np.empty((count, 6))
    state = model.initial_state()
    pending = list(scenario.events)
    setpoint = load = 0.0
    speeds: list[float] = []
    for k in range(count):
        t = k * sample_time
        for event in _due(pending, t, 1e-9 * sample_time):
            if event.setpoint is not None:
                setpoint = event.setpoint
                controller.set_setpoint(setpoint)
            if event.load_torque is not None:
                load = event.load_torque
        speeds.append(state.omega)
        if k % feedback_every == 0 and k >= feedback_lag:
            controller.measure(speeds[k - feedback_lag], t)
        out = controller.step(t)
        rows[k] = (t, setpoint, load, state.phi, state.omega, out.u)
        state = integrator.advance(state, ValveCommand(out.valve_a, out.valve_b, load),
                                   sample_time)
    return ClosedLoopResult(*rows.T, vanes=params.vanes)


def run_closed_loop(params: MotorParams, config: ControllerConfig, scenario: Scenario,
                    **options: Any) -> ClosedLoopResult:
    """Run the model and the speed loop together from rest (setpoint 0 at start).

    Parameters
    ----------
    params : MotorParams
        Validated motor parameters.
    config : ControllerConfig
        Controller settings (its ``setpoint`` is replaced by 0; the scenario sets it).
    scenario : Scenario
        Setpoint and load changes.
    **options
        ``max_step``, ``feedback_every``, ``feedback_lag`` of :func:`run_loop`.

    Returns
    -------
    ClosedLoopResult
        The samples of the run.
    """
    loop = SpeedLoop(config.replace(setpoint=0.0))
    return run_loop(params, loop, 1.0 / loop.config.control_rate, scenario, **options)


def run_driver_loop(params: MotorParams, node: NodeConfig, config: ControllerConfig,
                    scenario: Scenario) -> ClosedLoopResult:
    """Run the motor driver core and the speed loop together, on the simulated clock.

    Every physics tick (1 / ``node.physics_rate``) the runtime advances; what it
    publishes (every 1 / ``node.publish_rate``, through the sensor models and faults)
    the controller receives at once; every control sample (1 / ``config.control_rate``)
    the controller computes the valve commands, which the runtime receives then and
    which act from the next tick on (after ``node.command_delay``). Deterministic: the
    same arguments give the same run, bit for bit.

    Parameters
    ----------
    params : MotorParams
        Validated motor parameters.
    node : NodeConfig
        motor_node's settings (its sensor models); it runs with ``publish_clock``.
    config : ControllerConfig
        Controller settings (its ``setpoint`` is replaced by 0; the scenario sets it).
    scenario : Scenario
        Setpoint, load, supply pressure and fault changes.

    Returns
    -------
    ClosedLoopResult
        One row per control sample, with ``measured`` and ``air_supplied``; phi and
        omega are the true state.
    """
    runtime = MotorRuntime(params, node.replace(publish_clock=True, lockstep=False,
                                                real_time_factor=0.0))
    loop = SpeedLoop(config.replace(setpoint=0.0))
    tick_ns = round(1e9 / runtime.config.physics_rate)
    control_ns = round(1e9 / loop.config.control_rate)
    pending = list(scenario.events)
    setpoint = load = 0.0
    measured = math.nan
    rows = []
    next_control_ns = 0
    for k in range(round(scenario.duration * 1e9 / tick_ns)):
        now_ns = k * tick_ns
        t = now_ns / 1e9
        for event in _due(pending, t, 1e-9):
            if event.setpoint is not None:
                setpoint = event.setpoint
                loop.set_setpoint(setpoint)
            if event.load_torque is not None:
                load = event.load_torque
                runtime.receive(Input.LOAD_TORQUE, load, now_ns)
            if event.supply_pressure is not None:
                runtime.request(runtime.params.replace(supply_pressure=event.supply_pressure),
                                runtime.config)
            if event.fault is not None:
                runtime.set_fault(*event.fault)
        sample = runtime.tick_simulated()
        if sample is not None:
            measured = sample.velocity
            loop.measure(measured, t)
        if now_ns >= next_control_ns:
            next_control_ns += control_ns
            out = loop.step(t)
            runtime.receive(Input.VALVE_A, out.valve_a, now_ns)
            runtime.receive(Input.VALVE_B, out.valve_b, now_ns)
            state = runtime.state
            rows.append((t, setpoint, load, state.phi, state.omega, out.u, measured,
                         runtime.air_consumed()[0]))
        runtime.drain_events()
    t, setpoints, loads, phi, omega, u, speeds, air = np.array(rows).T
    return ClosedLoopResult(t, setpoints, loads, phi, omega, u, params.vanes, measured=speeds,
                            air_supplied=air)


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


#: Targets of issue 5 for the tuned controller, in the units of the figures.
TARGETS = {
    'settling_time': 0.3,      # s, to +-2 %
    'overshoot': 10.0,         # % of the step
    'steady_state_error': 0.5,  # |%| of the setpoint
    'recovery_time': 0.5,      # s, to +-2 % after a 1 N m load step
    'rest_speed': 0.5,         # rad/s, largest |omega| at setpoint 0
    'rest_breakaways': 0,      # stick-slip cycles at rest (no limit cycle)
}

#: The scenario of the targets, from rest: 0 -> 40 rad/s, a load step, stop and rest,
#: 0 -> -30 rad/s, a load step.
FORWARD_SPEED = 40.0
BACKWARD_SPEED = -30.0
LOAD_TORQUE = 1.0
STANDARD_SCENARIO = Scenario(duration=6.5, events=(
    Event(0.0, setpoint=FORWARD_SPEED),
    Event(1.0, load_torque=-LOAD_TORQUE),           # against forward motion
    Event(1.6, setpoint=0.0, load_torque=0.0),
    Event(5.1, setpoint=BACKWARD_SPEED),            # hunting would show within 3.5 s
    Event(5.9, load_torque=LOAD_TORQUE),            # against backward motion
))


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
