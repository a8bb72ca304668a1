"""The options of a real motor beyond the paper: ISO 6358 flow, valve dead band, leakage,
dead volumes, Stribeck and vane friction. Each against its own law, and the motor
with them against conservation and the laminar time constants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from airmotor_sim.cli import load_params
from airmotor_sim.config_schema import ParameterError, shipped_config
from airmotor_sim.physics import friction
from airmotor_sim.physics.flow import (
    ISO_REFERENCE_DENSITY,
    ISO_REFERENCE_TEMPERATURE,
    FlowFunction,
    Valve,
    flow_slope,
)
from airmotor_sim.physics.integrators import (
    SAMPLE_COLUMNS,
    AdaptiveIntegrator,
    ErrorControlledIntegrator,
    FixedStepIntegrator,
)
from airmotor_sim.physics.model import (
    M_A,
    M_B,
    M_EXHAUSTED,
    M_SUPPLIED,
    P_A,
    P_B,
    SPOOL_A,
    AirMotorModel,
    MotorState,
    ValveCommand,
    chamber_volumes_k,
)
from airmotor_sim.physics.params import MotorParams

ISO = MotorParams(flow_model='iso6358', critical_pressure_ratio=0.3,
                  sonic_conductance_a=1.5e-8, sonic_conductance_b=1.0e-8).validated()


def _iso_formula(conductance: float, upstream: float, ratio: float, b: float,
                 temperature: float) -> float:
    """ISO 6358-1 mass flow rate, written out independently of the package."""
    choked = conductance * upstream * ISO_REFERENCE_DENSITY * math.sqrt(
        ISO_REFERENCE_TEMPERATURE / temperature)
    if ratio <= b:
        return choked
    return choked * math.sqrt(1.0 - ((ratio - b) / (1.0 - b)) ** 2)


@pytest.mark.parametrize('ratio', [0.1, 0.3, 0.31, 0.5, 0.7, 0.9, 0.99, 0.998])
def test_iso6358_flow_is_the_standards_formula(ratio: float) -> None:
    valve = Valve(ISO, 'a')
    upstream = ISO.supply_pressure
    full = ISO.max_spool_displacement
    for opening in (full, 0.4 * full):
        expected = _iso_formula(ISO.sonic_conductance_a * opening / full, upstream, ratio,
                                0.3, ISO.supply_temperature)
        assert valve.mass_flow(opening, ratio * upstream) == pytest.approx(expected,
                                                                           rel=1e-12)
    # Out of the chamber to the exhaust, the chamber upstream: the same law reversed.
    chamber = ISO.exhaust_pressure / ratio
    expected = _iso_formula(ISO.sonic_conductance_a, chamber, ratio, 0.3,
                            ISO.supply_temperature)
    assert valve.mass_flow(-full, chamber) == pytest.approx(-expected, rel=1e-12)


def test_iso6358_flow_function_is_continuous_at_b_and_at_the_laminar_ratio() -> None:
    f = FlowFunction(1.4, 0.3, 0.999, iso6358=True)
    assert f(0.3) == 1.0
    assert f(0.3 + 1e-12) == pytest.approx(1.0, abs=1e-9)
    assert f(0.999 + 1e-12) == pytest.approx(f(0.999), rel=1e-9)
    assert f(1.0) == 0.0
    assert f(0.9995) == pytest.approx(0.5 * f(0.999), rel=1e-9)   # linear to zero
    values = [f(r) for r in np.linspace(0.0, 1.0, 5001)]
    assert all(a >= b for a, b in zip(values, values[1:]))


@pytest.mark.parametrize('spool', [0.002, -0.002, 0.005])
def test_iso6358_flow_slope_is_the_derivative_of_the_mass_flow(spool: float) -> None:
    valve = Valve(ISO, 'b')
    for pressure in [0.95e5, 1.5e5, 2.9e5, 4.0e5, 5.9e5, 5.9999e5, 6.5e5]:
        h = pressure * 1e-7
        numeric = (valve.mass_flow(spool, pressure + h)
                   - valve.mass_flow(spool, pressure - h)) / (2 * h)
        assert flow_slope(valve.constants, spool, pressure) == pytest.approx(
            abs(numeric), rel=1e-4, abs=1e-14)


def test_default_sonic_conductance_is_the_paper_valves_choked_flow() -> None:
    paper = Valve(MotorParams().validated(), 'a')
    iso = Valve(MotorParams(flow_model='iso6358').validated(), 'a')
    # Choked (the subsonic laws differ by design): from the supply, and to the exhaust.
    for spool, chamber in ((0.005, 1.2e5), (0.002, 1.2e5), (-0.003, 5e5)):
        assert iso.mass_flow(spool, chamber) == pytest.approx(
            paper.mass_flow(spool, chamber), rel=2e-3)


@pytest.mark.parametrize('flow_model', ['paper', 'iso6358'])
def test_no_flow_inside_the_dead_band_and_the_opening_beyond_it(flow_model: str) -> None:
    dead = 0.001
    with_band = Valve(MotorParams(flow_model=flow_model, valve_dead_band=dead).validated(),
                      'a')
    for spool in (0.0, 0.5 * dead, dead, -dead, -0.999 * dead):
        assert with_band.mass_flow(spool, 2e5) == 0.0
    paper = Valve(MotorParams().validated(), 'a')
    beyond = 0.0025
    if flow_model == 'paper':
        # The paper's area A (|X| - d): the flow of an ideal valve opened |X| - d.
        assert with_band.mass_flow(beyond, 2e5) == pytest.approx(
            paper.mass_flow(beyond - dead, 2e5), rel=1e-12)
    # Full opening is the same valve with or without the band.
    without = Valve(MotorParams(flow_model=flow_model).validated(), 'a')
    limit = with_band.max_spool
    if flow_model == 'iso6358':
        assert with_band.mass_flow(limit, 2e5) == pytest.approx(
            without.mass_flow(limit, 2e5), rel=1e-12)
    assert with_band.opening(0.0025) == pytest.approx(0.0015)


def test_dead_band_must_leave_the_valve_an_opening() -> None:
    with pytest.raises(ParameterError, match="'valve_dead_band' = 0.005: must be < "
                                             'max_spool_displacement'):
        MotorParams(valve_dead_band=0.005).validated()


def _held_rotor(**changes) -> tuple[AirMotorModel, MotorState]:
    """A motor held still by a large stiction torque, with chosen start pressures."""
    params = MotorParams(stiction_torque=100.0, initial_pressure_a=5e5,
                         initial_pressure_b=1.5e5, **changes).validated()
    model = AirMotorModel(params)
    return model, model.initial_state()


def test_internal_leakage_equalises_the_pressures_with_the_laminar_time_constant() -> None:
    conductance = 2e-9
    model, state = _held_rotor(internal_leakage=conductance)
    v_a, v_b, _ = chamber_volumes_k(model.constants, 0.0, state.mode.sector, True)
    p = model.params
    krt = p.heat_capacity_ratio * p.gas_constant * p.supply_temperature
    tau = 1.0 / (krt * conductance * (1.0 / v_a + 1.0 / v_b))
    rows, final = FixedStepIntegrator(model).sample(state, ValveCommand(), tau / 20, 40)
    difference = rows[:, 3] - rows[:, 4]
    expected = difference[0] * np.exp(-rows[:, 0] / tau)
    assert final.omega == 0.0 and final.mode.stuck
    np.testing.assert_allclose(difference, expected, rtol=1e-6)
    # The gas only moves from A to B: total mass conserved, nothing to the exhaust.
    assert rows[-1, 10] + rows[-1, 11] == pytest.approx(rows[0, 10] + rows[0, 11], rel=1e-12)
    assert rows[-1, 13] == 0.0


def test_external_leakage_empties_each_chamber_to_the_exhaust() -> None:
    conductance = 1e-9
    model, state = _held_rotor(external_leakage=conductance)
    v_a, _, _ = chamber_volumes_k(model.constants, 0.0, state.mode.sector, True)
    p = model.params
    tau = v_a / (p.heat_capacity_ratio * p.gas_constant * p.supply_temperature * conductance)
    rows, final = FixedStepIntegrator(model).sample(state, ValveCommand(), tau / 10, 30)
    np.testing.assert_allclose(rows[:, 3] - p.exhaust_pressure,
                               (5e5 - p.exhaust_pressure) * np.exp(-rows[:, 0] / tau),
                               rtol=1e-6)
    lost = (rows[0, 10] + rows[0, 11]) - (rows[-1, 10] + rows[-1, 11])
    assert rows[-1, 13] == pytest.approx(lost, rel=1e-9)     # counted as exhausted


def test_air_consumption_at_stall_is_the_leakage_at_the_stall_pressures() -> None:
    inner, outer = 1e-9, 3e-10
    # Stall: the rotor held still (here by a stiction torque no drive torque reaches,
    # as a brake holds it on a test bench), valve A on supply and B on exhaust.
    params = MotorParams(internal_leakage=inner, external_leakage=outer,
                         stiction_torque=100.0).validated()
    model = AirMotorModel(params)
    state = model.initial_state()
    command = ValveCommand(0.005, -0.005)
    integrator = FixedStepIntegrator(model)
    state = integrator.advance(state, command, 0.5)
    rows, end = integrator.sample(state, command, 0.01, 10)
    assert end.omega == 0.0 and end.mode.stuck
    consumption = (rows[-1, 12] - rows[0, 12]) / (rows[-1, 0] - rows[0, 0])
    p_a, p_b = end.x[P_A], end.x[P_B]
    leakage = inner * (p_a - p_b) + outer * (p_a - params.exhaust_pressure)
    assert consumption > 0.0
    assert consumption == pytest.approx(leakage, rel=1e-6)
    # and the paper's motor at stall consumes nothing once the chambers are full
    ideal = AirMotorModel(MotorParams(stiction_torque=100.0).validated())
    start = FixedStepIntegrator(ideal).advance(ideal.initial_state(), command, 0.5)
    rows, _ = FixedStepIntegrator(ideal).sample(start, command, 0.01, 10)
    assert rows[-1, 12] - rows[0, 12] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
def test_mass_balance_holds_with_leakage_and_dead_volumes(transition: str) -> None:
    params = MotorParams(vanes=5, vane_transition=transition, internal_leakage=1e-9,
                         external_leakage=5e-10, dead_volume_a=8e-6,
                         dead_volume_b=4e-6).validated()
    model = AirMotorModel(params)
    start = model.initial_state()
    final = FixedStepIntegrator(model).advance(start, ValveCommand(0.003, -0.003), 0.3)
    x0, x1 = start.x, final.x
    stored = (x1[M_A] + x1[M_B]) - (x0[M_A] + x0[M_B])
    assert stored == pytest.approx(x1[M_SUPPLIED] - x1[M_EXHAUSTED], rel=1e-9, abs=1e-15)
    assert final.omega > 10.0


def test_dead_volumes_add_to_the_chambers_and_slow_the_pressure_rise() -> None:
    dead = 1e-5
    ideal = AirMotorModel(MotorParams(stiction_torque=100.0).validated())
    hosed = AirMotorModel(MotorParams(stiction_torque=100.0, dead_volume_a=dead,
                                      dead_volume_b=2 * dead).validated())
    v0 = chamber_volumes_k(ideal.constants, 0.3, 0, True)
    v1 = chamber_volumes_k(hosed.constants, 0.3, 0, True)
    assert v1[0] == pytest.approx(v0[0] + dead, rel=1e-12)
    assert v1[1] == pytest.approx(v0[1] + 2 * dead, rel=1e-12)
    assert v1[2] == v0[2]                                  # no extra displacement
    command = ValveCommand(0.002, 0.0)
    rates = [model.derivatives(model.initial_state().x, model.initial_state().mode,
                               command)[P_A] for model in (ideal, hosed)]
    v_ideal, _, _ = chamber_volumes_k(ideal.constants, 0.0, 0, True)
    assert rates[1] / rates[0] == pytest.approx(v_ideal / (v_ideal + dead), rel=1e-9)
    # The gas in the dead volume is gas of the chamber from the start.
    assert hosed.initial_state().x[M_A] > ideal.initial_state().x[M_A]


@pytest.mark.parametrize('omega', [0.01, 0.5, 2.0, 10.0, 80.0])
def test_stribeck_and_vane_friction_against_speed(omega: float) -> None:
    stiction, ratio, viscous, stribeck, vane = 0.5, 0.6, 0.02, 1.5, 2e-5
    params = MotorParams(stiction_torque=stiction, coulomb_ratio=ratio,
                         viscous_friction=viscous, stribeck_velocity=stribeck,
                         vane_friction=vane).validated()
    c = friction.friction_constants(params)
    coulomb = ratio * stiction
    expected = (coulomb + (stiction - coulomb) * math.exp(-(omega / stribeck) ** 2)
                + viscous * omega + vane * omega ** 2)
    assert friction.sliding_torque(c, omega, 1.0) == pytest.approx(expected, rel=1e-12)
    assert friction.sliding_torque(c, -omega, -1.0) == pytest.approx(-expected, rel=1e-12)


def test_stribeck_friction_starts_at_the_stiction_level_and_falls_to_coulomb() -> None:
    params = MotorParams(stribeck_velocity=2.0).validated()
    c = friction.friction_constants(params)
    assert friction.sliding_torque(c, 0.0, 1.0) == pytest.approx(params.stiction_torque)
    far = friction.sliding_torque(c, 50.0, 1.0) - params.viscous_friction * 50.0
    assert far == pytest.approx(params.coulomb_ratio * params.stiction_torque, rel=1e-9)


def test_vane_friction_lowers_the_free_speed_and_the_motor_still_starts() -> None:
    def free_speed(**changes) -> float:
        model = AirMotorModel(MotorParams(**changes).validated())
        state = FixedStepIntegrator(model).advance(model.initial_state(),
                                                   ValveCommand(0.005, -0.005), 1.0)
        return state.omega

    ideal, worn = free_speed(), free_speed(vane_friction=1e-4, stribeck_velocity=1.0)
    assert 0.0 < worn < ideal


def _spool_response(bandwidth: float, damping: float, step: float, interval: float,
                    count: int, max_step: float = 1e-5) -> np.ndarray:
    params = MotorParams(valve_bandwidth=bandwidth, valve_damping=damping,
                         stiction_torque=100.0).validated()
    model = AirMotorModel(params)
    rows, _ = FixedStepIntegrator(model, max_step=max_step).sample(
        model.initial_state(), ValveCommand(step, -step), interval, count)
    return rows


def test_first_order_spool_reaches_63_percent_at_its_time_constant() -> None:
    bandwidth, step = 50.0, 0.004
    tau = 1.0 / (2.0 * math.pi * bandwidth)
    rows = _spool_response(bandwidth, 0.0, step, tau / 10, 50)
    x_a, x_b = rows[:, 14], rows[:, 15]
    assert x_a[0] == 0.0
    assert x_a[10] == pytest.approx(step * (1.0 - math.exp(-1.0)), rel=1e-6)
    np.testing.assert_allclose(x_a, step * (1.0 - np.exp(-rows[:, 0] / tau)), rtol=1e-6,
                               atol=1e-12)
    np.testing.assert_allclose(x_b, -x_a, rtol=1e-12)
    assert np.all(np.diff(x_a) > 0.0)                  # a lag never overshoots


@pytest.mark.parametrize('damping', [0.2, 0.5, 0.7])
def test_second_order_spool_overshoots_as_its_damping_says(damping: float) -> None:
    bandwidth, step = 100.0, 0.002
    rows = _spool_response(bandwidth, damping, step, 2e-5, 10000)
    overshoot = rows[:, 14].max() / step - 1.0
    assert overshoot == pytest.approx(math.exp(-math.pi * damping / math.sqrt(1 - damping ** 2)),
                                      rel=2e-3)
    assert rows[-1, 14] == pytest.approx(step, rel=1e-3)


def test_spool_follows_a_command_beyond_its_stroke_only_to_the_stroke() -> None:
    rows = _spool_response(200.0, 0.0, 0.02, 1e-3, 40)
    assert rows[-1, 14] == pytest.approx(MotorParams().max_spool_displacement, rel=1e-9)


def test_slow_spool_delays_the_flow_and_the_dead_band_holds_it_back() -> None:
    command = ValveCommand(0.004, -0.004)

    def supplied_after(seconds: float, **changes) -> float:
        model = AirMotorModel(MotorParams(stiction_torque=100.0, **changes).validated())
        state = FixedStepIntegrator(model).advance(model.initial_state(), command, seconds)
        return state.x[M_SUPPLIED]

    assert 0.0 < supplied_after(0.005, valve_bandwidth=20.0) < supplied_after(0.005)
    # With the band, the spool must travel 1 mm before air flows: tau ln(4/3) = 2.3 ms.
    banded = dict(valve_bandwidth=20.0, valve_dead_band=0.001)
    assert supplied_after(0.002, **banded) == 0.0
    assert supplied_after(0.004, **banded) > 0.0


def test_a_state_of_the_wrong_length_is_refused() -> None:
    with pytest.raises(ValueError, match='12 continuous values'):
        MotorState(0.0, (0.0,) * 8, AirMotorModel(MotorParams().validated()).initial_state().mode)


@pytest.mark.parametrize('bandwidth, damping', [(5000.0, 0.0), (10000.0, 0.7), (2000.0, 5.0)])
def test_a_fast_spool_is_integrated_stably_at_the_nodes_step(bandwidth: float,
                                                             damping: float) -> None:
    # 2 pi f far beyond RK4's limit at the node's 0.1 ms step: the step is cut to it.
    rows = _spool_response(bandwidth, damping, 0.003, 1e-3, 20, max_step=1e-4)
    assert np.all(np.isfinite(rows))
    assert rows[-1, 14] == pytest.approx(0.003, rel=1e-6)


def _realistic() -> MotorParams:
    """config/motor_realistic.yaml: a second-order spool (80 Hz, damping 0.7), 5 mm stroke."""
    return load_params(str(shipped_config('motor_realistic.yaml')), [])


def _full_command_spools(params: MotorParams, integrator: str, command: float,
                         interval: float = 1e-4,
                         count: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Spool states (rows x_a, v_a, x_b, v_b) and times over ``count`` intervals of a
    constant command (command, -command) from rest, integrated as ``integrator`` does."""
    model = AirMotorModel(params)
    stepper = {'node': FixedStepIntegrator, 'offline': ErrorControlledIntegrator,
               'reference': AdaptiveIntegrator}[integrator](model)
    state, valves = model.initial_state(), ValveCommand(command, -command)
    spools = [state.x[SPOOL_A:]]
    for _ in range(count):
        state = stepper.advance(state, valves, interval)
        spools.append(state.x[SPOOL_A:])
    return interval * np.arange(count + 1), np.array(spools)


@pytest.mark.parametrize('integrator', ['node', 'offline', 'reference'])
@pytest.mark.parametrize('command', [0.005, 0.02])            # the stroke, and beyond it
def test_a_second_order_spool_stops_at_its_stroke_and_stays_there(integrator: str,
                                                                  command: float) -> None:
    # Without end stops the realistic spool swung to 5.23 mm on its 5 mm stroke.
    params = _realistic()
    stroke = params.max_spool_displacement
    assert params.valve_bandwidth > 0.0 and params.valve_damping > 0.0
    _, spools = _full_command_spools(params, integrator, command)
    x_a, v_a, x_b, v_b = spools.T
    assert np.abs(spools[:, [0, 2]]).max() == stroke           # reached, never passed
    at_stop = np.flatnonzero(x_a == stroke)
    assert at_stop.size > 0 and np.all(np.diff(at_stop) == 1)  # no bounce off the stop
    assert at_stop[-1] == len(x_a) - 1                         # held while commanded there
    assert np.all(v_a[at_stop] == 0.0) and np.all(v_b[at_stop] == 0.0)
    np.testing.assert_array_equal(x_b, -x_a)                   # the two valves mirrored
    np.testing.assert_array_equal(v_b, -v_a)


def test_the_end_stop_gains_no_energy() -> None:
    # E = v^2 / 2 + omega^2 (x - X)^2 / 2 of the spool towards its command X: the
    # damping only loses it, and so does the inelastic stop (it takes the kinetic part).
    params = _realistic()
    stroke, omega = params.max_spool_displacement, 2.0 * math.pi * params.valve_bandwidth
    _, spools = _full_command_spools(params, 'node', stroke, interval=2e-5, count=2000)
    energy = 0.5 * spools[:, 1] ** 2 + 0.5 * omega ** 2 * (spools[:, 0] - stroke) ** 2
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] == 0.0                                   # at rest on the stop


def test_the_end_stop_is_mirror_symmetric_and_the_spool_leaves_it_with_the_command() -> None:
    params = _realistic()
    stroke = params.max_spool_displacement
    _, forward = _full_command_spools(params, 'node', stroke)
    _, backward = _full_command_spools(params, 'node', -stroke)
    np.testing.assert_array_equal(backward, -forward)
    # From the stop, a command back inside the stroke pulls the spool off it at once.
    model = AirMotorModel(params)
    state = model.initial_state()
    state = MotorState(state.t, state.x[:SPOOL_A] + (stroke, 0.0, -stroke, 0.0), state.mode)
    after = FixedStepIntegrator(model).advance(state, ValveCommand(0.002, -0.002), 1e-4)
    assert 0.002 < model.spool_position(after, 'a') < stroke
    assert model.spool_position(after, 'b') == -model.spool_position(after, 'a')


def test_a_first_order_spool_never_overshoots_its_stroke() -> None:
    params = _realistic().replace(valve_damping=0.0)
    _, spools = _full_command_spools(params, 'node', 0.02)
    x_a = spools[:, 0]
    assert np.all(np.diff(x_a) >= 0.0) and x_a.max() <= params.max_spool_displacement


@pytest.mark.parametrize('integrator', [FixedStepIntegrator, ErrorControlledIntegrator])
def test_the_sampled_spools_never_pass_the_stroke(integrator) -> None:
    # The rows `simulate` writes: inside error-controlled steps they are interpolated.
    params = _realistic()
    model = AirMotorModel(params)
    rows, _ = integrator(model).sample(model.initial_state(), ValveCommand(0.02, -0.02),
                                       1e-5, 5000)
    spools = rows[:, [SAMPLE_COLUMNS.index('x_a'), SAMPLE_COLUMNS.index('x_b')]]
    assert np.abs(spools).max() == params.max_spool_displacement
