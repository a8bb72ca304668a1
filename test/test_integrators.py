"""The fixed-step integrator against the adaptive reference, events and failure."""

import math

import pytest

from airmotor_sim.physics.integrators import (
    AdaptiveIntegrator,
    FixedStepIntegrator,
    NonFiniteStateError,
)
from airmotor_sim.physics.model import AirMotorModel, Mode, MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

COMMANDS = [ValveCommand(0.002, -0.002), ValveCommand(-0.001, 0.004, 0.3)]


def run_fixed(model: AirMotorModel, command: ValveCommand, duration: float,
              max_step: float = 1e-4, tick: float = 1e-3):
    integrator = FixedStepIntegrator(model, max_step=max_step)
    state = model.initial_state()
    for _ in range(int(round(duration / tick))):
        state = integrator.advance(state, command, tick)
    return state


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
@pytest.mark.parametrize('command', COMMANDS)
def test_fixed_step_matches_tight_adaptive_reference(transition: str,
                                                     command: ValveCommand) -> None:
    """Documented accuracy at max_step = 1e-4 s: speed to 1e-5, pressures to 5 Pa."""
    model = AirMotorModel(MotorParams(vane_transition=transition).validated())
    duration = 0.3
    fixed = run_fixed(model, command, duration)
    reference = AdaptiveIntegrator(model, method='LSODA', rtol=1e-10).advance(
        model.initial_state(), command, duration)
    assert fixed.mode == reference.mode
    assert abs(fixed.omega) > 10
    assert fixed.omega == pytest.approx(reference.omega, rel=1e-5)
    assert fixed.phi == pytest.approx(reference.phi, rel=1e-6)
    assert fixed.p_a == pytest.approx(reference.p_a, abs=5.0)
    assert fixed.p_b == pytest.approx(reference.p_b, abs=5.0)


def test_advance_is_split_exactly_at_tick_boundaries() -> None:
    model = AirMotorModel(MotorParams().validated())
    integrator = FixedStepIntegrator(model)
    one = integrator.advance(model.initial_state(), COMMANDS[0], 0.01)
    state = model.initial_state()
    for _ in range(7):
        state = integrator.advance(state, COMMANDS[0], 0.01 / 7)
    assert state.t == pytest.approx(0.01, abs=1e-15)
    assert state.omega == pytest.approx(one.omega, rel=1e-7)


def test_stiffness_limit_keeps_wide_open_valves_stable() -> None:
    """At 5 mm openings the laminar band would make plain RK4 at 1e-4 s unstable."""
    model = AirMotorModel(MotorParams(vanes=8).validated())
    command = ValveCommand(0.005, -0.005)
    fixed = run_fixed(model, command, 0.2, max_step=1e-4)
    reference = AdaptiveIntegrator(model, rtol=1e-10).advance(model.initial_state(),
                                                             command, 0.2)
    assert fixed.p_b == pytest.approx(reference.p_b, abs=20.0)
    assert fixed.omega == pytest.approx(reference.omega, rel=1e-4)


def test_non_finite_state_raises_and_leaves_input_state_unchanged() -> None:
    params = MotorParams(inertia=1e-12, viscous_friction=0.0, stiction_torque=0.0).validated()
    model = AirMotorModel(params)
    integrator = FixedStepIntegrator(model, max_step=1e-3)
    start = model.initial_state()
    with pytest.raises(NonFiniteStateError, match='non-finite or non-positive'):
        state = start
        for _ in range(100):
            state = integrator.advance(state, ValveCommand(0.005, -0.005), 1e-3)
    assert start.is_finite() and start.t == 0.0 and math.isfinite(start.p_a)


@pytest.mark.timeout(60)
def test_breakaway_whose_torque_reverses_inside_a_step_does_not_hang() -> None:
    """A state the 10-minute soak reached: omega = 0 at breakaway, and the drive torque
    reverses within the next step. The zero-speed event used to be found at tau = 0 over
    and over, and advance() never returned."""
    model = AirMotorModel(MotorParams().validated())
    state = MotorState(558.1766734708152, (
        202.87346399175516, 0.008442925790414522, 119255.75731071379, 600065.7499472863,
        0.29611411827190903, 0.22618276485733185, 1.0583471434079887, 0.5360967531170268,
        0.0, 0.0, 0.0, 0.0),
        Mode(258, False, False))
    command = ValveCommand(0.0023338544459365783, -0.004571039126420994, 5.580498059424276)
    end = FixedStepIntegrator(model, 1e-4).advance(state, command, 0.05505779843056006)
    assert end.t == pytest.approx(state.t + 0.05505779843056006)
    assert end.is_finite() and end.omega > 50.0        # load and valve A drive it forward
