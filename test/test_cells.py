"""The per-cell model (volume_model: cells) against the lumped model, its invariants and
what it adds (blow-by, trapped cells)."""

import math

import numpy as np
import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.offline.simulate import SolverConfig, simulate, summarize, write_csv
from airmotor_sim.physics import cells
from airmotor_sim.physics.cells import (
    CV_PRESSURES,
    CellIntegrator,
    CellMotorModel,
    cell_columns,
    crossing_k,
    motor_model,
)
from airmotor_sim.physics.integrators import BS3, NonFiniteStateError
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

OPEN = 0.002
FORWARD = ValveCommand(OPEN, -OPEN, 0.0)
TIGHT = SolverConfig(rtol=1e-9, atol=1e-9, max_step=1e-4)


def cell_params(**overrides) -> MotorParams:
    return MotorParams(volume_model='cells', vane_transition='conservative', **overrides)


def steady(params: MotorParams, command: ValveCommand = FORWARD,
           duration: float = 1.2) -> dict[str, float]:
    return summarize(simulate(params, command, duration))


def test_cells_reproduce_the_lumped_model_where_every_cell_is_sealed() -> None:
    params = cell_params(vanes=16)
    model = CellMotorModel(params)
    pitch = 2 * math.pi / 16
    assert not any(model.blow_by(phi) for phi in np.linspace(0.0, pitch, 200))
    cell = steady(params)
    lumped = steady(params.replace(volume_model='exact'))
    assert cell['mean_speed'] == pytest.approx(lumped['mean_speed'], rel=0.02)
    assert abs(cell['mean_p_a'] - lumped['mean_p_a']) < 3e3
    assert abs(cell['mean_p_b'] - lumped['mean_p_b']) < 3e3
    assert lumped['mean_speed'] > 30.0


def test_port_a_is_the_papers_driving_chamber() -> None:
    """Port A's gas is chamber A of (3.5) without the isolated volume V_n: the cells from
    the contact line up to the first vane at psi >= -alpha."""
    params = cell_params(vanes=8)
    model, lumped = CellMotorModel(params), AirMotorModel(params.replace(volume_model='exact'))
    for phi in np.linspace(-0.5, 0.5, 23):
        volume, _ = model.control_volumes(phi)
        turns, across, labels = model.topology(phi)
        v_a, _, _ = lumped.geometry.volumes(phi, lumped.geometry.sector_of(phi, True), True)
        assert volume[labels == 0].sum() == pytest.approx(v_a - lumped.geometry.isolated_volume,
                                                          rel=1e-12)


def test_control_volumes_fill_the_motor_at_every_angle() -> None:
    model = CellMotorModel(cell_params(vanes=7))
    total = model.geometry.total_volume
    for phi in np.linspace(-4.0, 4.0, 101):
        volume, rate = model.control_volumes(phi)
        assert volume[:8].sum() == pytest.approx(total, rel=1e-12)
        assert abs(rate[:8].sum()) < 1e-15
        assert (volume[:8] >= -1e-18).all()


def test_torque_is_the_gas_power_per_radian() -> None:
    model = CellMotorModel(cell_params(vanes=6))
    run = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.037)
    volume, rate = model.control_volumes_of(run)
    pressures = np.array(run.x[CV_PRESSURES:CV_PRESSURES + 9])
    torque = model.applied_torque(run, ValveCommand())
    assert torque == pytest.approx(pressures @ rate, rel=1e-12)
    assert torque > 0.1


def test_mass_is_conserved_to_round_off_with_flows() -> None:
    params = cell_params(vanes=8, tip_leakage=1e-9, dead_volume_b=2e-6, internal_leakage=1e-10,
                         external_leakage=1e-10)
    model = CellMotorModel(params)
    start = model.initial_state()
    end = CellIntegrator(model, 1e-4).advance(start, FORWARD, 0.4)
    assert end.phi > 2 * math.pi              # many crossings
    balance = model.gas_mass(end) - model.gas_mass(start) - end.x[6] + end.x[7]
    assert abs(balance) < 1e-12 * model.gas_mass(end)


@pytest.mark.parametrize('thermal', ['paper', 'energy'])
def test_energy_is_conserved_with_closed_valves_and_no_friction(thermal: str) -> None:
    params = cell_params(vanes=8, stiction_torque=0.0, viscous_friction=0.0,
                         initial_velocity=500.0, initial_pressure_a=3e5, initial_pressure_b=3e5,
                         thermal_model=thermal, tip_leakage=2e-9)
    model = CellMotorModel(params)
    integrator = CellIntegrator(model, 1e-4, BS3, rtol=1e-11, atol=1e-11)
    start = model.initial_state()

    def energy(state) -> float:
        return model.gas_energy(state) + 0.5 * params.inertia * state.omega ** 2

    end = integrator.advance(start, ValveCommand(), 0.3)
    assert abs(end.mode.sector - start.mode.sector) >= 10      # crossings happened
    assert energy(end) == pytest.approx(energy(start), rel=1e-8)
    assert model.gas_mass(end) == pytest.approx(model.gas_mass(start), rel=1e-13)


def test_a_crossing_mixes_conserving_mass_and_internal_energy() -> None:
    model = CellMotorModel(cell_params(vanes=5))
    state = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.02)
    x = np.array(state.x)
    segment = state.mode.sector
    phi = cells.segment_start(model.cell_constants, segment + 1)
    x[0] = phi
    before = model.gas_energy(state.__class__(state.t, tuple(x), state.mode))
    after_x = crossing_k(model.constants, model.cell_constants, x, segment, segment + 1)
    after = state.__class__(state.t, tuple(after_x), state.mode.__class__(segment + 1, True,
                                                                           False))
    assert model.gas_energy(after) == pytest.approx(before, rel=1e-12)
    assert model.gas_mass(after) == pytest.approx(float(sum(x[CV_PRESSURES + 8:])), rel=1e-14)


@pytest.mark.parametrize('vanes', [5, 8])
def test_reverse_run_is_the_forward_run_reflected(vanes: int) -> None:
    params = cell_params(vanes=vanes)
    forward = simulate(params, FORWARD, 0.3, TIGHT)
    backward = simulate(params, ValveCommand(-OPEN, OPEN, 0.0), 0.3, TIGHT)
    np.testing.assert_allclose(backward['phi'], -forward['phi'], atol=1e-7)
    np.testing.assert_allclose(backward['omega'], -forward['omega'], atol=1e-4)
    np.testing.assert_allclose(backward['p_a'], forward['p_b'], atol=1.0)
    np.testing.assert_allclose(backward['p_b'], forward['p_a'], atol=1.0)
    assert forward['omega'][-1] > 20.0


def locked_air_flow(vanes: int, angle_deg: float) -> tuple[float, float, bool]:
    """Supply and exhaust flow (kg/s) through a rotor held at an angle."""
    params = cell_params(vanes=vanes, stiction_torque=1000.0,
                         initial_angle=math.radians(angle_deg))
    result = simulate(params, FORWARD, 0.3)
    tail = result['t'] >= 0.2
    span = result['t'][tail][-1] - result['t'][tail][0]
    supplied = np.ptp(result['m_supplied'][tail]) / span
    exhausted = np.ptp(result['m_exhausted'][tail]) / span
    assert np.all(result['omega'] == 0.0)
    return supplied, exhausted, CellMotorModel(params).blow_by(params.initial_angle)


@pytest.mark.parametrize('angle', [40.0, 45.0, 55.0])
def test_a_locked_four_vane_rotor_blows_air_through_at_some_angles(angle: float) -> None:
    supplied, exhausted, blow_by = locked_air_flow(4, angle)
    assert blow_by
    assert supplied > 1e-3                       # g/s of air from supply ...
    assert exhausted == pytest.approx(supplied, rel=1e-3)   # ... straight to the exhaust


@pytest.mark.parametrize('angle', [0.0, 15.0, 75.0])
def test_a_locked_four_vane_rotor_draws_no_air_where_the_cells_are_sealed(angle: float) -> None:
    supplied, exhausted, blow_by = locked_air_flow(4, angle)
    assert not blow_by
    # Less than 1e-5 of the blow-by flow (5 g/s): what is left of the filling.
    assert supplied < 5e-8 and abs(exhausted) < 5e-8


def test_the_lumped_model_never_blows_by() -> None:
    params = MotorParams(vanes=4, stiction_torque=1000.0, initial_angle=math.radians(45))
    result = simulate(params, FORWARD, 0.3)
    assert np.ptp(result['m_supplied'][result['t'] >= 0.2]) < 1e-9


def test_blow_by_window_of_four_vanes_is_the_cell_wider_than_the_seal() -> None:
    model = CellMotorModel(cell_params(vanes=4))
    angles = np.radians(np.arange(0.5, 90.0, 1.0))
    window = angles[[model.blow_by(phi) for phi in angles]]
    # A 90 deg cell spans both port edges at -30 and +30 deg while its trailing vane is
    # between -60 and -30 deg: phi in (30, 60) deg modulo 90.
    assert np.degrees(window.min()) == pytest.approx(30.5)
    assert np.degrees(window.max()) == pytest.approx(59.5)


def test_a_trapped_cell_is_compressed_on_its_own() -> None:
    """With ports of 90 deg (arcs ending at -/+ 90 deg), a cell of 45 deg is trapped
    around the widest gap; its pressure follows P V^k = const there."""
    params = cell_params(vanes=8, port_a_end=-math.pi / 2, port_b_start=math.pi / 2)
    model = CellMotorModel(params)
    state = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.5)
    turns, across, labels = model.topology(state.phi)
    trapped = [i for i in range(8) if labels[i] >= 2]
    assert trapped
    p = model.cell_pressures(state)
    assert all(state.p_b + 1e3 < p[i] for i in trapped)


@pytest.mark.parametrize('vanes', range(3, 33))
def test_any_number_of_vanes_from_3_to_32_runs(vanes: int) -> None:
    alpha = max(math.pi / 6, math.pi / vanes + 0.05)    # no cell wider than the seal
    params = cell_params(vanes=vanes, sealing_angle=alpha)
    result = simulate(params, FORWARD, 0.4)
    assert all(np.isfinite(result[c]).all() for c in cell_columns(vanes))
    assert result['omega'][-1] > 10.0
    assert len([c for c in result.columns if c.startswith('p_cell_')]) == vanes


#: Each realism option of the lumped model, with the figure of the steady state it moves.
REALISM = {
    'valves': (dict(valve_bandwidth=20.0, valve_damping=0.7, valve_dead_band=5e-4),
               'mean_speed'),
    'leakage': (dict(internal_leakage=5e-11, external_leakage=2e-11), 'air_consumption'),
    'dead volumes': (dict(dead_volume_a=2e-5, dead_volume_b=2e-5), 'ripple_p_b'),
    'iso6358': (dict(flow_model='iso6358', sonic_conductance_a=1.5e-8,
                     sonic_conductance_b=1.5e-8), 'mean_speed'),
    'friction': (dict(stribeck_velocity=5.0, vane_friction=2e-4), 'mean_speed'),
    'energy': (dict(thermal_model='energy', heat_transfer=0.5), 'mean_p_b'),
}


@pytest.mark.parametrize('option', sorted(REALISM))
def test_realism_options_work_with_cells(option: str) -> None:
    """Each option moves the cells' steady state as it moves the lumped model's."""
    overrides, figure = REALISM[option]
    params = cell_params(vanes=16, **overrides)
    cell = steady(params, duration=1.0)
    lumped = steady(params.replace(volume_model='exact'), duration=1.0)
    cell_plain = steady(cell_params(vanes=16), duration=1.0)
    lumped_plain = steady(cell_params(vanes=16).replace(volume_model='exact'), duration=1.0)
    assert cell['mean_speed'] == pytest.approx(lumped['mean_speed'], rel=0.03)
    assert abs(cell['mean_p_b'] - lumped['mean_p_b']) < 6e3
    effect = cell[figure] - cell_plain[figure]
    lumped_effect = lumped[figure] - lumped_plain[figure]
    assert abs(lumped_effect) > 1e-3 * abs(lumped_plain[figure])
    assert 0.5 < effect / lumped_effect < 2.0


def test_tip_leakage_costs_speed_and_air() -> None:
    tight = steady(cell_params(vanes=8), duration=1.0)
    leaky = steady(cell_params(vanes=8, tip_leakage=2e-10), duration=1.0)
    assert leaky['mean_speed'] < tight['mean_speed']
    assert leaky['air_consumption'] > tight['air_consumption']


def test_the_csv_has_a_pressure_column_per_cell(tmp_path) -> None:
    result = simulate(cell_params(vanes=5), FORWARD, 0.05)
    path = tmp_path / 'run.csv'
    write_csv(result, path)
    header = path.read_text().splitlines()[0].split(',')
    assert header[-5:] == [f'p_cell_{k}' for k in range(5)]
    lumped = tmp_path / 'lumped.csv'
    write_csv(simulate(MotorParams(vanes=5), FORWARD, 0.05), lumped)
    assert 'p_cell_0' not in lumped.read_text().splitlines()[0]


def test_port_pressures_are_the_pressures_of_the_gas_at_each_port() -> None:
    params = cell_params(vanes=8, dead_volume_a=1e-6)
    model = CellMotorModel(params)
    state = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.3)
    _, _, labels = model.topology(state.phi)
    pressures = np.array(state.x[CV_PRESSURES:CV_PRESSURES + 11])
    np.testing.assert_allclose(pressures[labels == 0], state.p_a, rtol=1e-12)
    np.testing.assert_allclose(pressures[labels == labels[10]], state.p_b, rtol=1e-12)


def test_motor_model_selects_the_cells() -> None:
    assert isinstance(motor_model(cell_params()), CellMotorModel)
    assert isinstance(motor_model(MotorParams()), AirMotorModel)


def test_port_arcs_default_to_the_sealing_angle_and_are_checked() -> None:
    assert cell_params(sealing_angle=0.4).port_arcs == (-0.4, 0.4)
    assert cell_params(port_a_end=-1.0, port_b_start=0.7).port_arcs == (-1.0, 0.7)
    with pytest.raises(ParameterError, match='port_a_end'):
        cell_params(port_a_end=0.2)
    with pytest.raises(ParameterError, match='port_b_start'):
        cell_params(port_b_start=-0.2)
    with pytest.raises(ParameterError, match='tip_leakage'):
        cell_params(tip_leakage=-1.0)


def test_a_non_finite_state_raises() -> None:
    model = CellMotorModel(cell_params(vanes=8))
    with pytest.raises(NonFiniteStateError, match='cell model'):
        CellIntegrator(model, 1e-4).advance(model.initial_state(), ValveCommand(load_torque=1e12),
                                            0.01)


def test_compiled_kernels_match_the_plain_python() -> None:
    model = CellMotorModel(cell_params(vanes=6, tip_leakage=1e-9, thermal_model='energy'))
    state = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.05)
    x = np.array(state.x)
    kernel = cells.cell_derivatives_k
    args = (model.constants, model.cell_constants, x, state.mode.sector, False, 1.0, OPEN,
            -OPEN, 0.0)
    plain = getattr(kernel, 'py_func', kernel)
    np.testing.assert_allclose(kernel(*args), plain(*args), rtol=1e-12, atol=1e-18)


def test_the_lumped_model_refuses_the_cells() -> None:
    with pytest.raises(ValueError, match="volume_model = 'cells'"):
        AirMotorModel(cell_params())


def test_a_cell_state_is_a_motor_state_and_checks_its_length() -> None:
    from airmotor_sim.physics.cells import CellState
    from airmotor_sim.physics.model import MotorState

    state = CellMotorModel(cell_params(vanes=4)).initial_state()
    assert isinstance(state, MotorState) and state.is_finite()
    assert state.p_a == state.x[2] and len(state.x) == 12 + 2 * 7
    with pytest.raises(ValueError, match='cell state'):
        CellState(0.0, state.x[:-1], state.mode)


def test_new_parameters_carry_the_state_over_mixing_the_new_groups() -> None:
    model = CellMotorModel(cell_params(vanes=8))
    state = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.2)
    wider = CellMotorModel(cell_params(vanes=8, port_a_end=-0.2, port_b_start=0.2))
    moved = wider.rebase(state, FORWARD)
    assert moved.phi == state.phi and moved.mode.sector == wider.segment_of(state.phi)
    assert wider.gas_mass(moved) == pytest.approx(model.gas_mass(state), rel=1e-13)
    assert wider.gas_energy(moved) == pytest.approx(model.gas_energy(state), rel=1e-12)


def test_the_command_line_writes_cell_columns_and_refuses_bad_arcs(tmp_path, capsys) -> None:
    from airmotor_sim.cli import main

    path = tmp_path / 'run.csv'
    assert main(['simulate', '--set', 'volume_model=cells', '--set', 'vanes=6',
                 '--duration', '0.02', '--valve-a', '0.002', '--valve-b', '-0.002',
                 '--output', str(path)]) == 0
    assert path.read_text().splitlines()[0].endswith(
        ','.join(f'p_cell_{k}' for k in range(6)))
    assert main(['simulate', '--set', 'volume_model=cells', '--set', 'port_b_start=-0.1',
                 '--duration', '0.02']) == 2
    assert "parameter 'port_b_start' = -0.1" in capsys.readouterr().err


@pytest.mark.parametrize('phi', [0.1, 0.9, 2.3, -1.7])
def test_the_right_hand_side_conserves_mass_and_energy_exactly(phi: float) -> None:
    """Closed valves, no friction, energy model with tip leakage: d/dt of the gas mass and
    of sum P_i V_i / (k - 1) + J omega^2 / 2 vanish to round-off at any state."""
    params = cell_params(vanes=7, stiction_torque=0.0, viscous_friction=0.0,
                         thermal_model='energy', tip_leakage=3e-9, initial_angle=phi,
                         initial_velocity=80.0)
    model = CellMotorModel(params)
    state = CellIntegrator(model, 1e-4).advance(model.initial_state(), FORWARD, 0.01)
    state = CellIntegrator(model, 1e-4).advance(state, ValveCommand(), 0.003)
    x = np.array(state.x)
    c, cc = model.constants, model.cell_constants
    dx = cells.cell_derivatives_k(c, cc, x, state.mode.sector, False, 1.0, 0.0, 0.0, 0.0)
    count = 10
    volume, rate = model.control_volumes_of(state)
    p = x[CV_PRESSURES:CV_PRESSURES + count]
    dp = dx[CV_PRESSURES:CV_PRESSURES + count]
    k = params.heat_capacity_ratio
    gas_power = float(dp @ volume + p @ rate * x[1]) / (k - 1.0)
    mechanical_power = params.inertia * x[1] * dx[1]
    scale = float(p @ volume) / (k - 1.0) * abs(x[1])
    assert abs(gas_power + mechanical_power) < 1e-11 * scale
    assert abs(dx[CV_PRESSURES + count:].sum()) < 1e-11 * x[CV_PRESSURES + count:].sum()
    assert np.ptp(p) > 100.0                        # the cells differ: leakage flows


def test_the_plant_faults_act_on_the_cells() -> None:
    """motor_node's supply_loss and leak faults: disturbed constants of the same model."""
    model = CellMotorModel(cell_params(vanes=8))
    integrator = CellIntegrator(model, 1e-3)
    start = integrator.advance(model.initial_state(), FORWARD, 0.3)
    plain = integrator.advance(start, FORWARD, 0.3)
    weak = integrator.advance(start, FORWARD, 0.3, model.disturbed_constants(3e5, 0.0))
    leaking = integrator.advance(start, FORWARD, 0.3, model.disturbed_constants(6e5, 2e-9))
    assert weak.omega < 0.8 * plain.omega
    assert leaking.x[7] - start.x[7] > plain.x[7] - start.x[7]      # more air exhausted
