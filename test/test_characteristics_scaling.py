"""The motor scaled to a datasheet (issue 28 item 1): its size from the torque, its
proportions in the usual ranges, its valves from the consumption, its losses from their
laws."""

from __future__ import annotations

import pytest

from airmotor_sim.characteristics.datasheet import read_datasheet
from airmotor_sim.characteristics.measure import rated_figures
from airmotor_sim.characteristics.scaling import (
    ASPECT,
    CAPACITY_RATIO,
    FREE_AIR_RATIO,
    VISCOUS_SHARE,
    Design,
    design_params,
    mean_displacement,
    physical_estimates,
    stall_torque_target,
    start_design,
    valve_capacity,
)
from airmotor_sim.cli import load_params
from airmotor_sim.harness.processes import shipped_config

REALISTIC = str(shipped_config('motor_realistic.yaml'))


@pytest.fixture(scope='module')
def base():
    return load_params(REALISTIC, [])


@pytest.mark.parametrize('sheet_name', ['small_0.2kW.yaml', 'medium_0.5kW.yaml',
                                        'large_3.5kW.yaml'])
def test_scaled_motor_has_the_sheets_size_and_usual_proportions(base, sheet_name) -> None:
    sheet = read_datasheet(shipped_config(f'datasheets/{sheet_name}'), base)
    rated = base.replace(supply_pressure=sheet.supply_pressure)
    design = start_design(sheet.figures, rated)
    params = design_params(rated, design)
    # The proportions: L/D as scaled, e/B and the rotor's gap those of the base.
    assert params.vane_length / (2 * params.body_radius) == pytest.approx(ASPECT)
    assert params.eccentricity / params.body_radius == pytest.approx(
        base.eccentricity / base.body_radius)
    assert mean_displacement(params) == pytest.approx(design.displacement)
    # The valves pass CAPACITY_RATIO times the estimated free-speed air.
    free_air = FREE_AIR_RATIO * sheet.figures['air_consumption_at_max_power']
    assert valve_capacity(params) == pytest.approx(CAPACITY_RATIO * free_air)
    assert params.sonic_conductance_b == params.sonic_conductance_a
    # Viscous drag at free speed a small share of the stall torque.
    stall = stall_torque_target(sheet.figures)
    assert params.viscous_friction * sheet.figures['free_speed'] == pytest.approx(
        VISCOUS_SHARE * stall)
    # The losses at their estimates; the inertia of a solid rotor, J ~ r^4 L.
    estimates = physical_estimates(params)
    assert params.vane_friction == pytest.approx(estimates['vane_friction'])
    assert params.internal_leakage == pytest.approx(estimates['internal_leakage'])
    assert params.inertia == pytest.approx(base.inertia * (
        params.rotor_radius / base.rotor_radius) ** 4 * params.vane_length / base.vane_length)
    # Already close to the sheet before any fit: the stall torque within 5 %, the free
    # speed and power within 30 %.
    summary = rated_figures([params], params.max_spool_displacement)[0][0]
    assert summary.stall_torque == pytest.approx(stall, rel=0.05)
    assert summary.free_speed == pytest.approx(sheet.figures['free_speed'], rel=0.3)
    assert summary.max_power == pytest.approx(sheet.figures['max_power'], rel=0.3)


def test_known_dimensions_are_kept_and_the_displacement_sets_the_others(base) -> None:
    design = Design(displacement=5e-6, aspect=1.0, capacity=0.03, viscous_friction=1e-4)
    params = design_params(base, design, {'body_radius': 0.03})
    assert params.body_radius == 0.03
    assert mean_displacement(params) == pytest.approx(5e-6)
    params = design_params(base, design, {'vane_length': 0.05})
    assert params.vane_length == 0.05
    assert mean_displacement(params) == pytest.approx(5e-6)


def test_physical_estimates_follow_their_laws(base) -> None:
    # Vane friction N mu m_v r_c B with m_v ~ L B^2: as L B^4 and N.
    one = physical_estimates(base)
    doubled = physical_estimates(base.replace(
        body_radius=2 * base.body_radius, eccentricity=2 * base.eccentricity,
        rotor_radius=2 * base.rotor_radius, vane_length=2 * base.vane_length))
    assert doubled['vane_friction'] == pytest.approx(32 * one['vane_friction'])
    fewer = physical_estimates(base.replace(vanes=4))
    assert fewer['vane_friction'] == pytest.approx(one['vane_friction'] / 2)
    # The realistic profile's own values are of the laws' order (their sources in the
    # file): 8e-6 N m s^2 and 1.2e-9 kg/(s Pa).
    assert one['vane_friction'] == pytest.approx(base.vane_friction, rel=0.5)
    assert one['internal_leakage'] == pytest.approx(base.internal_leakage, rel=0.5)
    # Poiseuille flow of a gas: the conductance grows with the mean density.
    high = physical_estimates(base.replace(supply_pressure=2 * base.supply_pressure
                                           + base.exhaust_pressure))
    assert high['internal_leakage'] == pytest.approx(2 * one['internal_leakage'])
