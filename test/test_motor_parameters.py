"""motor_node's parameter set (airmotor_sim.driver.motor_parameters): the union of the
model's and the node's tables, one hint over both, and the rule between them."""

from __future__ import annotations

import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.motor_parameters import MotorNodeParameters, check_integrable
from airmotor_sim.driver.node_config import NODE_SPECS, NodeConfig
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams


def test_the_specs_are_the_model_table_then_the_node_table_and_every_one_has_a_default() -> None:
    assert list(MotorNodeParameters.SPECS) == [*PARAM_SPECS, *NODE_SPECS]
    assert not set(PARAM_SPECS) & set(NODE_SPECS)
    assert MotorNodeParameters.DEFAULTS == {**MotorParams().as_dict(), **NodeConfig().as_dict()}


def test_one_mapping_builds_both_tables() -> None:
    parameters = MotorNodeParameters.from_mapping({'vanes': 4, 'physics_rate': 500,
                                                   'use_sim_time': False})
    assert parameters.params == MotorParams(vanes=4)
    assert parameters.config == NodeConfig(physics_rate=500.0)
    assert parameters.as_dict() == {**MotorNodeParameters.DEFAULTS, 'vanes': 4,
                                    'physics_rate': 500.0}
    assert parameters.replace(publish_rate=50.0).config.publish_rate == 50.0
    assert MotorNodeParameters.from_mapping({}) == MotorNodeParameters(MotorParams(), NodeConfig())


@pytest.mark.parametrize('misspelt, meant', [('inertial', 'inertia'),
                                             ('physics_rat', 'physics_rate')])
def test_an_unknown_name_is_refused_with_the_closest_name_of_either_table(
        misspelt: str, meant: str) -> None:
    for build in (MotorNodeParameters.from_mapping, MotorNodeParameters.model_from_mapping,
                  MotorNodeParameters.check_names):
        with pytest.raises(ParameterError) as info:
            build({misspelt: 1.0})
        assert str(info.value) == (f"parameter '{misspelt}' = 1.0: is not a known parameter "
                                   f"(did you mean '{meant}'?)")


def test_the_offline_tools_read_the_model_table_and_pass_over_the_node_values() -> None:
    values = {'vanes': 16, 'publish_rate': 5000.0, 'use_sim_time': True}
    assert MotorNodeParameters.model_from_mapping(values) == MotorParams(vanes=16)
    with pytest.raises(ParameterError, match="'publish_rate' = 5000.0: must be <= physics_rate"):
        MotorNodeParameters.from_mapping(values)


def test_check_integrable_passes_the_default_motor_and_warns_of_a_stiff_valve_flow() -> None:
    assert check_integrable(MotorParams(), NodeConfig()) is None
    # Six vanes (docs/recording.md's example): the smallest chamber is a thirteenth of
    # eight vanes', so its valve flow needs 223 steps of a tick there; they take about
    # 0.6 ms of the 1 ms tick (as many as eight vanes take on average): not late.
    assert check_integrable(MotorParams(vanes=6), NodeConfig()) is None
    # A port 17 times the default's: 572 steps, 1.5 ms of a 1 ms tick (343, 0.9 ms, fit).
    wide = MotorParams(port_width_a=0.05, max_spool_displacement=0.01)
    assert ('572 per tick at physics_rate 1000 Hz, about 1.5 ms of wall time for a 1 ms '
            'tick: ticks are late then') in check_integrable(wide, NodeConfig())
    assert MotorNodeParameters(wide, NodeConfig()).warning == check_integrable(wide, NodeConfig())
    assert MotorNodeParameters(MotorParams(), NodeConfig()).warning is None


def test_a_motor_the_node_cannot_integrate_is_refused_on_construction() -> None:
    with pytest.raises(ParameterError, match="'inertia' = 1e-12: too small for the node: "):
        MotorNodeParameters.from_mapping({'inertia': 1e-12})


def test_the_changes_name_each_value_that_differs_with_its_unit() -> None:
    old = MotorNodeParameters.from_mapping({})
    new = old.replace(supply_pressure=4e5, vanes=5, publish_rate=50.0)
    assert new.changes_from(old) == ['vanes = 5', 'supply_pressure = 400000.0 Pa',
                                     'publish_rate = 50.0 Hz']
    assert old.changes_from(old) == []


def test_the_summary_names_the_options_pressures_rates_and_clock() -> None:
    summary = MotorNodeParameters.from_mapping({'publish_clock': True, 'lockstep': True,
                                                'real_time_factor': 0.0}).summary()
    assert summary.startswith("air motor ready: vanes = 8, vane_transition = 'paper', ")
    assert summary.endswith("joint 'rotor_joint'; simulated clock on /clock, real_time_factor "
                            '0 (as fast as possible), lockstep (timeout 1 s)')
