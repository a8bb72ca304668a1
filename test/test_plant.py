"""The plant stage alone (airmotor_sim.driver.plant): integration, the plant faults, the
recovery from a non-finite state, air accounting and new parameters."""

from __future__ import annotations

import math

import pytest

from airmotor_sim.driver.events import EventLog
from airmotor_sim.driver.faults import LEAK, SENSOR_FREEZE, SUPPLY_LOSS
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.plant import Plant, PlantSettings
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import SPOOL_A, SPOOL_A_RATE, MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

FORWARD = ValveCommand(0.002, -0.002)


def plant(config: NodeConfig = NodeConfig(), **params: object) -> tuple[Plant, EventLog]:
    log = EventLog()
    return Plant(MotorParams(**params), PlantSettings.of(config),
                 log), log


def test_the_settings_are_the_stages_sub_table_of_the_node_config() -> None:
    settings = PlantSettings.of(NodeConfig(max_step=5e-4, fault_time_constant=0.2,
                                           fault_leak_conductance=1e-9))
    assert settings == PlantSettings(5e-4, 0.2, 1e-9)


def test_the_plant_integrates_what_its_integrator_integrates() -> None:
    motor, _ = plant()
    assert motor.advance(FORWARD, 0.01, 0)
    reference = FixedStepIntegrator(motor.model, 1e-3).advance(motor.model.initial_state(),
                                                               FORWARD, 0.01)
    assert motor.state == reference
    assert motor.air_consumed()[0] > 0.0


def test_the_supply_falls_after_supply_loss_from_the_time_of_injection() -> None:
    motor, _ = plant(NodeConfig(fault_time_constant=0.1))
    p = motor.params
    motor.advance(FORWARD, 0.05, 0)
    motor.set_fault(SUPPLY_LOSS, True)
    assert motor.supply_pressure == p.supply_pressure and motor.needs_every_period
    motor.advance(FORWARD, 0.1, 0)
    assert motor.supply_pressure == pytest.approx(
        p.exhaust_pressure + (p.supply_pressure - p.exhaust_pressure) * math.exp(-1.0),
        rel=1e-12)
    motor.set_fault(SUPPLY_LOSS, False)
    assert motor.supply_pressure == p.supply_pressure and not motor.needs_every_period


def test_a_leak_empties_a_closed_chamber_a_and_only_while_injected() -> None:
    motor, _ = plant(NodeConfig(fault_leak_conductance=1e-8), stiction_torque=100.0)
    motor.advance(ValveCommand(0.002, 0.0), 0.05, 0)          # fill A, rotor held
    closed = ValveCommand()
    motor.advance(closed, 0.01, 0)
    held = motor.state.p_a
    motor.advance(closed, 0.01, 0)
    assert motor.state.p_a == held
    motor.set_fault(LEAK, True)
    motor.advance(closed, 0.01, 0)
    assert motor.state.p_a < held
    motor.set_fault(LEAK, False)
    leaked = motor.state.p_a
    motor.advance(closed, 0.01, 0)
    assert motor.state.p_a == leaked


def test_a_fault_of_another_stage_is_refused() -> None:
    motor, _ = plant()
    with pytest.raises(ValueError, match='sensor_freeze is not a fault of the plant'):
        motor.set_fault(SENSOR_FREEZE, True)


def test_a_held_spool_stops_where_it_is() -> None:
    motor, _ = plant(valve_bandwidth=80.0, valve_damping=0.7)
    motor.advance(FORWARD, 0.005, 0)
    position = motor.state.x[SPOOL_A]
    assert motor.hold_spool('a') == position != 0.0
    assert motor.state.x[SPOOL_A_RATE] == 0.0


def test_a_non_finite_state_is_replaced_latched_and_reported_once_per_interval() -> None:
    motor, log = plant()
    motor.advance(FORWARD, 0.01, 0)
    supplied = motor.air_consumed()[0]
    x = motor.state.x
    broken = MotorState(motor.state.t, (*x[:2], math.nan, *x[3:]), motor.state.mode)
    motor.state = broken
    assert not motor.advance(FORWARD, 0.001, 0)
    assert motor.state == motor.model.initial_state(broken.t)
    assert motor.air_consumed()[0] == supplied               # counted before the restart
    for now_ns in (500_000_000, 1_000_000_000):
        motor.state = broken
        assert not motor.advance(FORWARD, 0.001, now_ns)
    assert motor.recoveries == 3 and motor.latched_error is not None
    events = log.drain()
    assert [e.level for e in events] == ['error', 'error']
    assert events[1].text.endswith('(1 more since the last such error)')
    motor.reset()
    assert motor.latched_error is None
    motor.state = broken
    motor.advance(FORWARD, 0.001, 1_000_000_001)             # reported at once again
    assert [e.level for e in log.drain()] == ['error']


def test_new_parameters_carry_the_state_over_and_the_same_ones_keep_the_model() -> None:
    motor, _ = plant()
    motor.advance(FORWARD, 0.02, 0)
    state, model = motor.state, motor.model
    settings = PlantSettings.of(NodeConfig(max_step=5e-4))
    motor.configure(motor.params, settings, FORWARD)
    assert motor.model is model and motor.integrator.max_step == 5e-4
    params = motor.params.replace(supply_pressure=400_000.0)
    motor.configure(params, settings, FORWARD)
    assert motor.model.params is params and motor.state.x == state.x
