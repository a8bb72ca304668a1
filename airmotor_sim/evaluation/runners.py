"""Closed-loop runs without ROS: the motor and a speed controller in one process,
deterministic.

Every control sample (1 / control_rate) :func:`run_loop` reads the model's speed,
computes the valve commands (:class:`~airmotor_sim.control.speed_loop.SpeedLoop`) and
the :class:`~airmotor_sim.physics.integrators.FixedStepIntegrator` advances the model over
the sample with those commands held (zero-order hold), as the motor node does with the
last command it received.

:func:`run_driver_loop` closes the same loop around the motor driver core instead
(:class:`~airmotor_sim.driver.runtime.MotorRuntime` on its simulated clock, as motor_node
with ``publish_clock``): the controller then sees what motor_node publishes, through
its sensor models, and its commands act through the command dead time; the scenario
can change the supply pressure and inject faults.

A run is a :class:`ClosedLoopResult`; :mod:`airmotor_sim.evaluation.metrics` measures it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from airmotor_sim.control.speed_loop import ControllerConfig, LoopOutput, SpeedLoop
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.evaluation.scenario import Event, Scenario
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams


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
        Controller settings (its ``initial_setpoint`` is replaced by 0; the scenario sets it).
    scenario : Scenario
        Setpoint and load changes.
    **options
        ``max_step``, ``feedback_every``, ``feedback_lag`` of :func:`run_loop`.

    Returns
    -------
    ClosedLoopResult
        The samples of the run.
    """
    loop = SpeedLoop(config.replace(initial_setpoint=0.0))
    return run_loop(params, loop, 1.0 / loop.config.control_rate, scenario, **options)


@dataclass(frozen=True)
class LoopLatency:
    """What the loop over DDS adds to :func:`run_driver_loop`: when the controller's
    timer fires, and how long its inputs and its commands travel.

    In one process the controller samples on the physics grid and what the motor
    publishes reaches it at once; over DDS (:mod:`airmotor_sim.harness.dds_loop`) the
    two nodes run on timers of their own, so the controller fires at some phase of the
    motor's publication grid (a different one in every run), uses the newest
    joint_states its executor has delivered by then, and its command acts from when
    motor_node received it (from the physics period it arrived in; with
    ``command_delay`` that long after). The defaults (all 0) are the loop in one
    process, bit for bit.

    Attributes
    ----------
    timer_phase : float
        The controller's samples come this long after the motor's publications
        (modulo the control period), s.
    state_delivery : float
        From motor_node's publication (or a setpoint's publication by the scenario)
        until the controller has it, s: DDS and the controller's executor.
    command_delivery : float
        From the controller's sample until motor_node has received its valve
        commands, s.
    """

    timer_phase: float = 0.0
    state_delivery: float = 0.0
    command_delivery: float = 0.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) and v >= 0.0 for v in
                   (self.timer_phase, self.state_delivery, self.command_delivery)):
            raise ValueError(f'{self}: every time must be finite and >= 0')


#: The latency of the loop over DDS on one machine, measured by ``bench/controller.py``
#: (its ``latency`` lines): joint_states from its stamp to a Python subscriber of another
#: process, median 0.5 ms and 95 % within 1.5 ms on a quiet machine (the median is 4 ms
#: and more when the cores are shared by several loads). The controller's timer phase is
#: what each DDS run draws, so :data:`DDS_TIMER_PHASES` spans it, and
#: :data:`DDS_LATE_LATENCY` is the loop with late deliveries, for executors that are busy
#: or wait for a core, the second valve's message, a late physics tick: with it the
#: shipped defaults overshoot 0 -> 40 rad/s by 16-21 %, as over DDS on a loaded machine
#: before speed_controller counted its timer's periods on the timer's grid (issue 29:
#: 15-20 %; after, 14 % in one run at a load average of 17).
DDS_LATENCY = LoopLatency(state_delivery=0.0006, command_delivery=0.0006)
DDS_LATE_LATENCY = LoopLatency(state_delivery=0.0015, command_delivery=0.003)
#: Timer phases that span a control period of 5 ms (200 Hz), s.
DDS_TIMER_PHASES = (0.0002, 0.0022, 0.0042)


def run_driver_loop(params: MotorParams, node: NodeConfig, config: ControllerConfig,
                    scenario: Scenario, latency: LoopLatency = LoopLatency()
                    ) -> ClosedLoopResult:
    """Run the motor driver core and the speed loop together, on the simulated clock.

    Every physics tick (1 / ``node.physics_rate``) the runtime advances; what it
    publishes (every 1 / ``node.publish_rate``, through the sensor models and faults)
    the controller receives ``latency.state_delivery`` later; every control sample
    (1 / ``config.control_rate``, from ``latency.timer_phase``) the controller
    computes the valve commands, which the runtime receives
    ``latency.command_delivery`` later and which act from the physics period they
    arrive in (after ``node.command_delay``). Deterministic: the same arguments give
    the same run, bit for bit.

    Parameters
    ----------
    params : MotorParams
        Validated motor parameters.
    node : NodeConfig
        motor_node's settings (its sensor models); it runs with ``publish_clock``.
    config : ControllerConfig
        Controller settings (its ``initial_setpoint`` is replaced by 0; the scenario sets it).
    scenario : Scenario
        Setpoint, load, supply pressure and fault changes.
    latency : LoopLatency
        What the loop over DDS adds (default: none, the loop in one process).

    Returns
    -------
    ClosedLoopResult
        One row per control sample, with ``measured`` and ``air_supplied``; phi and
        omega are the true state at the physics tick the sample falls in.
    """
    runtime = MotorRuntime(params, node.replace(publish_clock=True, lockstep=False,
                                                real_time_factor=0.0))
    loop = SpeedLoop(config.replace(initial_setpoint=0.0))
    tick_ns = round(1e9 / runtime.config.physics_rate)
    control_ns = round(1e9 / loop.config.control_rate)
    state_ns = round(latency.state_delivery * 1e9)
    command_ns = round(latency.command_delivery * 1e9)
    pending = list(scenario.events)
    # What travels to the controller, in the order sent: (arrival ns, is a setpoint,
    # value); and the valve commands to the motor: (arrival ns, valve_a, valve_b).
    to_controller: deque[tuple[int, bool, float]] = deque()
    to_motor: deque[tuple[int, float, float]] = deque()
    setpoint = load = 0.0
    measured = math.nan
    rows = []
    next_control_ns = round(latency.timer_phase * 1e9) % control_ns
    for k in range(round(scenario.duration * 1e9 / tick_ns)):
        now_ns = k * tick_ns
        t = now_ns / 1e9
        while to_motor and to_motor[0][0] < now_ns:
            arrival_ns, valve_a, valve_b = to_motor.popleft()
            runtime.receive(Input.VALVE_A, valve_a, arrival_ns)
            runtime.receive(Input.VALVE_B, valve_b, arrival_ns)
        for event in _due(pending, t, 1e-9):
            if event.setpoint is not None:
                setpoint = event.setpoint
                to_controller.append((now_ns + state_ns, True, setpoint))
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
            to_controller.append((now_ns + state_ns, False, sample.velocity))
        while next_control_ns < now_ns + tick_ns:
            sample_ns = next_control_ns
            next_control_ns += control_ns
            while to_controller and to_controller[0][0] <= sample_ns:
                arrival_ns, is_setpoint, value = to_controller.popleft()
                if is_setpoint:
                    loop.set_setpoint(value)
                else:
                    measured = value
                    loop.measure(measured, arrival_ns / 1e9)
            out = loop.step(sample_ns / 1e9)
            to_motor.append((sample_ns + command_ns, out.valve_a, out.valve_b))
            state = runtime.state
            rows.append((t, setpoint, load, state.phi, state.omega, out.u, measured,
                         runtime.plant.air_consumed()[0]))
        runtime.drain_events()
    t, setpoints, loads, phi, omega, u, speeds, air = np.array(rows).T
    return ClosedLoopResult(t, setpoints, loads, phi, omega, u, params.vanes, measured=speeds,
                            air_supplied=air)
