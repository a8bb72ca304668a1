"""The fixed-step integrator against the adaptive reference, events and failure."""

import math

import numpy as np
import pytest

from airmotor_sim.offline.simulate import SolverConfig, simulate
from airmotor_sim.physics.integrators import (
    AdaptiveIntegrator,
    ErrorControlledIntegrator,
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
    model = AirMotorModel(MotorParams(vane_transition=transition))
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
    model = AirMotorModel(MotorParams())
    integrator = FixedStepIntegrator(model)
    one = integrator.advance(model.initial_state(), COMMANDS[0], 0.01)
    state = model.initial_state()
    for _ in range(7):
        state = integrator.advance(state, COMMANDS[0], 0.01 / 7)
    assert state.t == pytest.approx(0.01, abs=1e-15)
    assert state.omega == pytest.approx(one.omega, rel=1e-7)


def test_error_control_keeps_wide_open_valves_stable() -> None:
    """At 5 mm openings the laminar band would make plain RK4 at 1e-4 s unstable: the
    error estimate cuts the step there."""
    model = AirMotorModel(MotorParams(vanes=8))
    command = ValveCommand(0.005, -0.005)
    fixed = run_fixed(model, command, 0.2, max_step=1e-4)
    reference = AdaptiveIntegrator(model, rtol=1e-10).advance(model.initial_state(),
                                                             command, 0.2)
    assert fixed.p_b == pytest.approx(reference.p_b, abs=20.0)
    assert fixed.omega == pytest.approx(reference.omega, rel=1e-4)


@pytest.mark.parametrize('integrator', [FixedStepIntegrator, ErrorControlledIntegrator])
def test_a_state_no_step_can_continue_raises_and_leaves_the_input_state_unchanged(
        integrator) -> None:
    """A corrupted state (a NaN pressure): every step, down to MIN_STEP, is non-finite."""
    model = AirMotorModel(MotorParams())
    good = model.initial_state()
    start = MotorState(0.0, (*good.x[:2], math.nan, *good.x[3:]), good.mode)
    with pytest.raises(NonFiniteStateError, match='non-finite or non-positive'):
        integrator(model).advance(start, ValveCommand(0.005, -0.005), 1e-3)
    assert start.t == 0.0 and math.isnan(start.p_a) and start.x[3:] == good.x[3:]


@pytest.mark.timeout(60)
def test_breakaway_whose_torque_reverses_inside_a_step_does_not_hang() -> None:
    """A state the 10-minute soak reached: omega = 0 at breakaway, and the drive torque
    reverses within the next step. The zero-speed event used to be found at tau = 0 over
    and over, and advance() never returned."""
    model = AirMotorModel(MotorParams())
    state = MotorState(558.1766734708152, (
        202.87346399175516, 0.008442925790414522, 119255.75731071379, 600065.7499472863,
        0.29611411827190903, 0.22618276485733185, 1.0583471434079887, 0.5360967531170268,
        0.0, 0.0, 0.0, 0.0),
        Mode(258, False, False))
    command = ValveCommand(0.0023338544459365783, -0.004571039126420994, 5.580498059424276)
    end = FixedStepIntegrator(model, 1e-4).advance(state, command, 0.05505779843056006)
    assert end.t == pytest.approx(state.t + 0.05505779843056006)
    assert end.is_finite() and end.omega > 50.0        # load and valve A drive it forward


#: The motor of issue 15 (N = 12, smaller and lighter than the paper's): at the old offline
#: default, RK4 at 1e-3 s, omega was 42.20 rad/s and p_b 111.5 kPa at 0.3 s instead of
#: 43.45 rad/s and 102.4 kPa (viscous_friction / inertia = 486 1/s; the step limiter saw
#: only the valve flow).
ISSUE_15_MOTOR = {
    'vanes': 12, 'body_radius': 0.030239, 'eccentricity': 0.00403, 'rotor_radius': 0.026209,
    'vane_length': 0.041981, 'sealing_angle': 0.332986, 'inertia': 0.000263,
    'stiction_torque': 0.866728, 'coulomb_ratio': 0.299546, 'viscous_friction': 0.127846,
    'supply_pressure': 708618.0, 'exhaust_pressure': 101300.0,
    'vane_transition': 'conservative'}
ISSUE_15_COMMAND = ValveCommand(0.003696, -0.004414)


@pytest.fixture(scope='module')
def issue_15_reference() -> MotorState:
    model = AirMotorModel(MotorParams(**ISSUE_15_MOTOR))
    return AdaptiveIntegrator(model, rtol=1e-10).advance(model.initial_state(),
                                                         ISSUE_15_COMMAND, 0.3)


def test_issue_15_motor_reference_is_the_one_the_issue_reports(issue_15_reference) -> None:
    assert issue_15_reference.omega == pytest.approx(43.45, abs=0.005)
    assert issue_15_reference.p_b == pytest.approx(102.4e3, abs=50.0)


@pytest.mark.parametrize('solver', [
    SolverConfig(),                                     # the offline default
    SolverConfig(method='rk4', max_step=1e-3),          # the old default step, now safe
    SolverConfig(method='rk4', max_step=1e-4),          # the node's
])
def test_issue_15_motor_is_right_at_the_defaults_and_at_any_rk4_step(
        issue_15_reference, solver: SolverConfig) -> None:
    params = MotorParams(**ISSUE_15_MOTOR)
    result = simulate(params, ISSUE_15_COMMAND, 0.3, solver)
    assert result['omega'][-1] == pytest.approx(issue_15_reference.omega, rel=1e-3)
    assert result['p_b'][-1] == pytest.approx(issue_15_reference.p_b, abs=1000.0)
    assert result['p_a'][-1] == pytest.approx(issue_15_reference.p_a, abs=1000.0)


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
@pytest.mark.parametrize('command', COMMANDS)
def test_error_controlled_pair_converges_to_the_reference_as_the_tolerance_tightens(
        transition: str, command: ValveCommand) -> None:
    model = AirMotorModel(MotorParams(vane_transition=transition))
    reference = AdaptiveIntegrator(model, rtol=1e-10).advance(model.initial_state(), command,
                                                             0.3)
    errors = []
    for tolerance in (1e-5, 1e-7, 1e-9):
        end = ErrorControlledIntegrator(model, rtol=tolerance, atol=tolerance).advance(
            model.initial_state(), command, 0.3)
        assert end.mode == reference.mode
        errors.append(max(abs(end.p_a - reference.p_a), abs(end.p_b - reference.p_b)))
    assert errors[2] < errors[0] and errors[2] < 1.0
    assert end.omega == pytest.approx(reference.omega, rel=1e-7)


def test_samples_interpolated_inside_steps_agree_with_the_states_stepped_to() -> None:
    """BS3 samples by cubic Hermite interpolation; RK4 steps end on the sample times."""
    model = AirMotorModel(MotorParams(vanes=5, vane_transition='conservative'))
    command = ValveCommand(0.003, -0.002, -0.2)
    times = np.arange(1, 201) * 1e-3
    reference = AdaptiveIntegrator(model, rtol=1e-10).trajectory(model.initial_state(),
                                                                 command, times)
    for integrator in (ErrorControlledIntegrator(model), FixedStepIntegrator(model)):
        rows, final = integrator.sample(model.initial_state(), command, 1e-3, 200)
        assert rows[-1, 2] == final.omega and final.t == pytest.approx(0.2)
        np.testing.assert_allclose(rows[1:, 0], times, atol=1e-15)
        omega_ref = np.array([s.omega for s in reference])
        assert np.max(np.abs(rows[1:, 2] - omega_ref)) < 1e-3 * np.max(np.abs(omega_ref))


def test_a_light_motor_is_integrated_stably_by_the_nodes_rk4_at_its_largest_step() -> None:
    """J = 2e-6 kg m^2: viscous_friction / inertia = 4.5e4 1/s, h * rate = 45 at 1 ms.
    The error estimate cuts RK4's step to its stability limit, and it stays accurate."""
    model = AirMotorModel(MotorParams(inertia=2e-6))
    command = ValveCommand(0.002, -0.002)
    fixed = run_fixed(model, command, 0.1, max_step=1e-3)
    reference = AdaptiveIntegrator(model, rtol=1e-10).advance(model.initial_state(), command,
                                                             0.1)
    assert fixed.omega == pytest.approx(reference.omega, rel=1e-5)
    assert fixed.p_a == pytest.approx(reference.p_a, abs=10.0)
