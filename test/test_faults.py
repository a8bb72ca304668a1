"""Faults injected at run time in the driver core, and the speed controller's reaction.

Each fault's effect while injected and the motor after clearing it; reset clears all;
diagnostics name them; an unknown fault is refused; the controller's feedback watchdog
on feedback_loss and its anti-windup through a supply_loss (offline closed loop over
the driver core).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.driver.diagnostics import Level
from airmotor_sim.driver.faults import FAULT_NAMES, UnknownFaultError
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.evaluation.metrics import mean_speed
from airmotor_sim.evaluation.runners import run_driver_loop
from airmotor_sim.evaluation.scenario import Event, Scenario
from airmotor_sim.physics.model import SPOOL_A, SPOOL_B
from airmotor_sim.physics.params import MotorParams

SIM = NodeConfig(publish_clock=True, real_time_factor=0.0, command_timeout=0.0)


def runtime_for(config: NodeConfig = SIM, **params: object) -> MotorRuntime:
    runtime = MotorRuntime(MotorParams(**params), config)
    runtime.tick_simulated()
    return runtime


def drive(runtime: MotorRuntime, seconds: float, valve_a: float = 0.002,
          valve_b: float = -0.002) -> list:
    """Command the valves every 5 ms for ``seconds``; return the publications."""
    published = []
    for k in range(round(seconds * 1000)):
        if k % 5 == 0:
            runtime.receive(Input.VALVE_A, valve_a, runtime.clock_ns)
            runtime.receive(Input.VALVE_B, valve_b, runtime.clock_ns)
        sample = runtime.tick_simulated()
        if sample is not None:
            published.append(sample)
    return published


@pytest.mark.parametrize('fault, slot, held', [('valve_a_stuck', SPOOL_A, 'valve_a'),
                                               ('valve_b_stuck', SPOOL_B, 'valve_b')])
def test_a_stuck_spool_holds_its_opening_whatever_is_commanded(fault: str, slot: int,
                                                               held: str) -> None:
    runtime = runtime_for(valve_bandwidth=80.0, valve_damping=0.7)
    drive(runtime, 0.1)
    runtime.set_fault(fault, True)
    position = runtime.state.x[slot]
    assert abs(position) > 0.0019
    drive(runtime, 0.1, valve_a=-0.002, valve_b=0.002)             # reverse the command
    assert runtime.state.x[slot] == position
    free = SPOOL_B if slot == SPOOL_A else SPOOL_A
    assert runtime.state.x[free] == pytest.approx(math.copysign(0.002, runtime.state.x[slot]),
                                                  rel=0.01)
    assert getattr(runtime.command, held) == position
    runtime.set_fault(fault, False)
    drive(runtime, 0.1, valve_a=-0.002, valve_b=0.002)
    assert runtime.state.x[slot] == pytest.approx(-position, rel=0.01)   # follows again


def test_a_stuck_ideal_valve_keeps_the_last_opening_and_the_motor_runs() -> None:
    runtime = runtime_for()
    drive(runtime, 0.3)
    runtime.set_fault('valve_a_stuck', True)
    runtime.set_fault('valve_b_stuck', True)
    drive(runtime, 0.3, valve_a=0.0, valve_b=0.0)
    assert runtime.command.valve_a == 0.002 and runtime.command.valve_b == -0.002
    assert runtime.state.omega > 40.0


def test_supply_loss_lets_the_supply_fall_to_the_exhaust_and_clearing_restores_it() -> None:
    runtime = runtime_for(SIM.replace(fault_time_constant=0.1))
    drive(runtime, 0.5)
    running = runtime.state.omega
    p = runtime.params
    runtime.set_fault('supply_loss', True)
    t0 = runtime.state.t
    drive(runtime, 0.1)
    assert runtime.plant.supply_pressure == pytest.approx(
        p.exhaust_pressure + (p.supply_pressure - p.exhaust_pressure) * math.exp(-1.0),
        rel=1e-9)
    assert runtime.state.t - t0 == pytest.approx(0.1)
    drive(runtime, 0.7)
    assert runtime.plant.supply_pressure < p.exhaust_pressure + 1e3        # 8 time constants
    assert runtime.state.omega < 0.1 * running                       # no more drive
    values = dict(runtime.diagnostics(runtime.clock_ns).values)
    assert float(values['supply pressure in force [Pa]']) < p.exhaust_pressure + 1e3
    runtime.set_fault('supply_loss', False)
    assert runtime.plant.supply_pressure == p.supply_pressure
    drive(runtime, 0.5)
    assert runtime.state.omega == pytest.approx(running, rel=0.05)


def _pressure_rate(runtime: MotorRuntime) -> float:
    before = runtime.state
    runtime.tick_simulated()
    return (runtime.state.p_a - before.p_a) / (runtime.state.t - before.t)


def test_leak_vents_chamber_a_through_the_set_conductance_and_stops_when_cleared() -> None:
    conductance = 5e-9
    runtime = runtime_for(SIM.replace(fault_leak_conductance=conductance), stiction_torque=100.0)
    drive(runtime, 0.05, valve_a=0.002, valve_b=0.0)           # fill A, rotor held
    drive(runtime, 0.01, valve_a=0.0, valve_b=0.0)             # and close it
    assert _pressure_rate(runtime) == 0.0                      # no leak: the pressure holds
    runtime.set_fault('leak', True)
    p = runtime.params
    v_a = runtime.plant.model.outputs(runtime.state, runtime.command).v_a
    # (3.16) with w = -c (P_a - P_e) at a fixed volume: P_a - P_e decays at this rate.
    rate = p.heat_capacity_ratio * p.gas_constant * p.supply_temperature * conductance / v_a
    tick = 1e-3
    expected = -(runtime.state.p_a - p.exhaust_pressure) * -math.expm1(-rate * tick) / tick
    assert _pressure_rate(runtime) == pytest.approx(expected, rel=1e-6)
    exhausted = runtime.plant.air_consumed()[1]
    drive(runtime, 0.2, valve_a=0.0, valve_b=0.0)
    assert runtime.plant.air_consumed()[1] > exhausted               # the leak goes to exhaust
    runtime.set_fault('leak', False)
    assert _pressure_rate(runtime) == 0.0


def test_feedback_loss_stops_the_publications_not_the_ground_truth() -> None:
    runtime = runtime_for(SIM.replace(velocity_noise_std=0.1))
    assert len(drive(runtime, 0.1)) == 10
    runtime.set_fault('feedback_loss', True)
    assert drive(runtime, 0.1) == []
    assert runtime.measurement.take_ground_truth() is not None
    runtime.set_fault('feedback_loss', False)
    assert len(drive(runtime, 0.1)) == 10


def test_sensor_freeze_repeats_the_last_values_with_new_stamps() -> None:
    runtime = runtime_for()
    last = drive(runtime, 0.2)[-1]
    runtime.set_fault('sensor_freeze', True)
    frozen = drive(runtime, 0.1)
    assert [s.stamp_ns for s in frozen] == [last.stamp_ns + k * 10_000_000
                                            for k in range(1, 11)]
    assert all((s.position, s.velocity, s.pressure_a) == (last.position, last.velocity,
                                                          last.pressure_a) for s in frozen)
    assert runtime.state.phi > last.position                  # the motor goes on
    runtime.set_fault('sensor_freeze', False)
    assert drive(runtime, 0.01)[-1].position == runtime.state.phi


def test_faults_are_reported_logged_once_and_cleared_by_reset() -> None:
    runtime = runtime_for()
    runtime.drain_events()
    assert runtime.diagnostics(runtime.clock_ns).level == Level.OK
    for name in FAULT_NAMES:
        assert runtime.set_fault(name, True).startswith(f'fault injected: {name} (')
    assert runtime.set_fault('leak', True) == 'leak already injected'
    events = runtime.drain_events()
    assert [e.level for e in events] == ['warn'] * len(FAULT_NAMES)
    report = runtime.diagnostics(runtime.clock_ns)
    assert report.level == Level.WARN
    assert report.message == 'faults injected: ' + ', '.join(FAULT_NAMES)
    assert dict(report.values)['faults injected'] == ', '.join(FAULT_NAMES)
    runtime.reset()
    assert runtime.faults.active == ()
    texts = [e.text for e in runtime.drain_events()]
    assert texts == [f'fault cleared: {name}' for name in FAULT_NAMES] + [
        'reset to the initial state, valves closed']
    assert runtime.diagnostics(runtime.clock_ns).level == Level.OK
    assert runtime.set_fault('leak', False) == 'leak already clear'


def test_an_unknown_fault_is_refused_in_one_line() -> None:
    runtime = runtime_for()
    with pytest.raises(UnknownFaultError) as info:
        runtime.set_fault('valve_c_stuck', True)
    assert str(info.value) == ("unknown fault 'valve_c_stuck': the faults are valve_a_stuck, "
                               'valve_b_stuck, supply_loss, feedback_loss, sensor_freeze, leak')
    assert runtime.faults.active == ()


def test_the_controller_closes_the_valves_on_feedback_loss_and_resumes() -> None:
    config = ControllerConfig()
    run = run_driver_loop(MotorParams(), NodeConfig(), config, Scenario(2.5, (
        Event(0.0, setpoint=40.0), Event(1.0, fault=('feedback_loss', True)),
        Event(1.6, fault=('feedback_loss', False)))))
    timeout = config.feedback_timeout
    # The last joint_states came at 0.99 s: the watchdog closes at 0.99 s + timeout.
    open_ = run.u[(run.t > 1.0) & (run.t < 0.99 + timeout - 0.006)]
    closed = run.u[(run.t > 0.99 + timeout + 0.006) & (run.t < 1.6)]
    assert np.all(open_ > 0.0) and np.all(closed == 0.0)
    assert run.omega[(run.t > 1.55) & (run.t < 1.6)].max() < 0.5 * 40.0       # coasting down
    assert mean_speed(run, 2.2, 2.5) == pytest.approx(40.0, rel=0.02)          # back in control


def test_the_controller_saturates_without_windup_through_a_supply_loss() -> None:
    config = ControllerConfig()
    params = MotorParams()
    run = run_driver_loop(params, NodeConfig(fault_time_constant=0.05), config, Scenario(3.0, (
        Event(0.0, setpoint=40.0), Event(1.0, fault=('supply_loss', True)),
        Event(1.8, fault=('supply_loss', False)))))
    lost = (run.t > 1.5) & (run.t < 1.8)
    assert np.all(run.u[lost] > 0.95 * config.output_limit)        # it asks for everything
    assert np.all(run.u <= config.output_limit)
    assert run.omega[lost].max() < 5.0
    # Anti-windup: the integral stopped at the limit, so once the supply is back the
    # controller comes off it within a few tenths of a second.
    after = run.t > 1.8
    assert run.omega[after].max() < 40.0 * 1.75
    assert mean_speed(run, 2.5, 3.0) == pytest.approx(40.0, rel=0.02)
