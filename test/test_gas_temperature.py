"""The energy model of the chamber gas (thermal_model 'energy'): conservation, the
isothermal limit, physical temperatures where the paper's fixed T_s fails."""

from __future__ import annotations

import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import (
    M_A,
    M_B,
    AirMotorModel,
    MotorState,
    ValveCommand,
    chamber_volumes_k,
)
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

RUNNING = ValveCommand(0.005, -0.005)


def _energy_and_mass(model: AirMotorModel, state: MotorState) -> tuple[float, float]:
    """Internal energy of both chambers plus the rotor's kinetic energy, and gas mass."""
    v_a, v_b, _ = chamber_volumes_k(model.constants, state.phi, state.mode.sector,
                                    state.mode.a_drives)
    k = model.params.heat_capacity_ratio
    energy = (state.p_a * v_a + state.p_b * v_b) / (k - 1.0)
    return energy + 0.5 * model.params.inertia * state.omega ** 2, state.x[M_A] + state.x[M_B]


# Exact volumes only: the Fourier model's dV_a/dphi (5.3) is by design not the
# derivative of its V_a (5.1) (docs/fourier.md), so P dV there is not the volume work.
@pytest.mark.parametrize('vanes', [4, 5, 8, 16])
def test_closed_adiabatic_motor_conserves_mass_and_energy(vanes: int) -> None:
    # No friction, valves closed, no wall heat: the gas springs the rotor back and
    # forth across vane passages and leaks from A to B; nothing leaves the system.
    params = MotorParams(vanes=vanes, thermal_model='energy',
                         vane_transition='conservative', stiction_torque=0.0,
                         viscous_friction=0.0, internal_leakage=1e-9,
                         initial_pressure_a=5e5, initial_pressure_b=1.2e5)
    model = AirMotorModel(params)
    start = model.initial_state()
    end = FixedStepIntegrator(model).advance(start, ValveCommand(), 0.2)
    (e0, m0), (e1, m1) = _energy_and_mass(model, start), _energy_and_mass(model, end)
    assert end.mode.sector != start.mode.sector          # across a vane passage
    assert m1 == pytest.approx(m0, rel=1e-9)
    assert e1 == pytest.approx(e0, rel=1e-9)


def test_large_wall_heat_transfer_tends_to_the_isothermal_motor() -> None:
    # Isothermal reference: the fixed-temperature pressure equations with k -> 1; the
    # ISO 6358 flow law does not depend on k, so the two motors differ only in the gas.
    command = ValveCommand(0.003, -0.003, 0.3)

    def run(**changes) -> tuple[MotorState, AirMotorModel]:
        model = AirMotorModel(MotorParams(flow_model='iso6358', vane_transition='conservative',
                                          **changes))
        return FixedStepIntegrator(model).advance(model.initial_state(), command, 0.5), model

    isothermal, _ = run(heat_capacity_ratio=1.0001)
    errors = []
    for heat in (200.0, 1000.0):
        state, model = run(thermal_model='energy', heat_transfer=heat)
        out = model.outputs(state, command)
        errors.append(abs(state.p_b - isothermal.p_b))
        if heat == 1000.0:
            assert out.temperature_a == pytest.approx(293.0, abs=1.0)
            assert out.temperature_b == pytest.approx(293.0, abs=1.0)
            assert state.omega == pytest.approx(isothermal.omega, rel=5e-3)
            assert state.p_a == pytest.approx(isothermal.p_a, rel=1e-3)
            assert state.p_b == pytest.approx(isothermal.p_b, rel=1.5e-2)
    assert errors[1] < 0.5 * errors[0]


def test_running_chamber_temperatures_stay_physical() -> None:
    # With the paper's fixed T_s and the conservative transition the masses the
    # pressures imply drift: T = P V / (m R) of the exhaust chamber falls to a few
    # kelvin. The energy model keeps both chambers at a physical temperature.
    def temperatures(thermal_model: str) -> tuple[float, float, float]:
        model = AirMotorModel(MotorParams(thermal_model=thermal_model,
                                          vane_transition='conservative'))
        state = FixedStepIntegrator(model).advance(model.initial_state(), RUNNING, 2.0)
        out = model.outputs(state, RUNNING)
        return state.omega, out.temperature_a, out.temperature_b

    speed, t_a, t_b = temperatures('energy')
    assert speed > 40.0
    assert 230.0 < t_a < 310.0 and 230.0 < t_b < 310.0
    assert temperatures('paper')[2] < 20.0


def test_gas_that_expands_cools_and_wall_heat_warms_it_back() -> None:
    def exhaust_temperature(heat: float) -> float:
        model = AirMotorModel(MotorParams(thermal_model='energy', vane_transition='conservative',
                                          heat_transfer=heat))
        state = FixedStepIntegrator(model).advance(model.initial_state(), RUNNING, 1.0)
        return model.outputs(state, RUNNING).temperature_b

    adiabatic, cooled = exhaust_temperature(0.0), exhaust_temperature(5.0)
    assert adiabatic < 290.0
    assert adiabatic < cooled < 293.0 + 1e-6


def test_wall_temperature_zero_means_the_supply_temperature() -> None:
    hot = AirMotorModel(MotorParams(thermal_model='energy', heat_transfer=1.0,
                                    wall_temperature=350.0))
    same = AirMotorModel(MotorParams(thermal_model='energy', heat_transfer=1.0,
                                     wall_temperature=293.0))
    default = AirMotorModel(MotorParams(thermal_model='energy', heat_transfer=1.0))
    assert default.constants == same.constants
    state = FixedStepIntegrator(hot).advance(hot.initial_state(), ValveCommand(), 0.5)
    assert hot.outputs(state, ValveCommand()).temperature_a > 300.0


def test_thermal_model_is_a_choice_and_read_only() -> None:
    assert PARAM_SPECS['thermal_model'].read_only
    with pytest.raises(ParameterError, match="'thermal_model' = 'isothermal': must be one of"):
        MotorParams(thermal_model='isothermal')
