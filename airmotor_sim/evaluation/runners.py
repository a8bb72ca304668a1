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
        Controller settings (its ``initial_setpoint`` is replaced by 0; the scenario sets it).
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
    loop = SpeedLoop(config.replace(initial_setpoint=0.0))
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
