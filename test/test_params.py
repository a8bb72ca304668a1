"""Parameter table, validation messages and YAML loading."""

import math
from pathlib import Path

import pytest

from airmotor_sim.config_schema import ParameterError, parse_value, read_params_file
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

CONFIG = Path(__file__).resolve().parent.parent / 'config'


def test_defaults_are_the_papers_section_iv_values() -> None:
    p = MotorParams().validated()
    assert (p.vanes, p.body_radius, p.eccentricity, p.rotor_radius, p.vane_length) == \
        (8, 0.0365, 0.004, 0.0325, 0.0445)
    assert p.sealing_angle == pytest.approx(math.pi / 6)
    assert p.inertia == pytest.approx(6.08e-4 + 2.69e-4)
    assert (p.stiction_torque, p.viscous_friction, p.supply_pressure) == (0.5, 0.09, 6e5)
    assert (p.discharge_coefficient, p.flow_constant, p.port_width_a) == (0.8, 0.0404, 0.003)
    assert set(PARAM_SPECS) == set(p.as_dict())


@pytest.mark.parametrize('name, value, words', [
    ('vanes', 2, 'integer >= 3'),
    ('vanes', 8.5, 'integer'),
    ('vanes', True, 'integer'),
    ('inertia', -1.0, '> 0'),
    ('coulomb_ratio', 1.5, '<= 1'),
    ('supply_pressure', 1e5, 'exhaust_pressure'),
    ('vane_transition', 'magic', "'paper', 'conservative'"),
    ('body_radius', 'big', 'finite number'),
    ('viscous_friction', math.nan, 'finite number'),
    ('exhaust_pressure', math.inf, 'finite number'),
])
def test_bad_value_names_parameter_value_and_rule(name: str, value, words: str) -> None:
    with pytest.raises(ParameterError) as info:
        MotorParams.from_mapping({name: value})
    message = str(info.value)
    assert message.startswith(f"parameter '{name}' = {value!r}: ")
    assert words in message
    assert info.value.name == name


@pytest.mark.parametrize('changes, lead, words', [
    # The one changed from the defaults leads; the reason names every one of the rule.
    ({'body_radius': 0.03}, 'body_radius',
     'rotor_radius + eccentricity must be <= body_radius (0.0325 + 0.004 > 0.03 m)'),
    ({'rotor_radius': 0.034}, 'rotor_radius', 'rotor_radius + eccentricity must be <='),
    ({'eccentricity': 0.005}, 'eccentricity', 'rotor_radius + eccentricity must be <='),
    ({'body_radius': 0.003}, 'body_radius', 'must be > eccentricity (0.004 m)'),
    ({'eccentricity': 0.04}, 'eccentricity', 'must be < body_radius (0.0365 m)'),
    ({'exhaust_pressure': 7e5}, 'exhaust_pressure', 'must be < supply_pressure (600000 Pa)'),
    ({'supply_pressure': 1e5}, 'supply_pressure', 'must be > exhaust_pressure (101325 Pa)'),
    ({'valve_dead_band': 0.005}, 'valve_dead_band', 'must be < max_spool_displacement'),
    # Both changed, each fine alone: the first of the rule leads.
    ({'max_spool_displacement': 0.001, 'valve_dead_band': 0.002}, 'valve_dead_band',
     'must be < max_spool_displacement (0.001 m): the valve would never open'),
])
def test_a_broken_relation_names_the_parameter_that_breaks_it(changes: dict, lead: str,
                                                              words: str) -> None:
    with pytest.raises(ParameterError) as info:
        MotorParams.from_mapping(changes)
    assert info.value.name == lead
    assert str(info.value).startswith(f"parameter '{lead}' = {changes[lead]!r}: ")
    assert words in str(info.value)


def test_unknown_name_suggests_the_close_one() -> None:
    with pytest.raises(ParameterError, match="did you mean 'inertia'"):
        MotorParams.from_mapping({'inertial': 1e-3})


def test_extra_names_are_allowed_when_declared() -> None:
    p = MotorParams.from_mapping({'physics_rate': 500.0, 'vanes': 4}, allowed_extra={'physics_rate'})
    assert p.vanes == 4


def test_integers_are_accepted_for_float_parameters() -> None:
    p = MotorParams.from_mapping({'supply_pressure': 500000})
    assert isinstance(p.supply_pressure, float)


def test_replace_validates() -> None:
    p = MotorParams().validated()
    assert p.replace(vanes=16).vanes == 16
    with pytest.raises(ParameterError):
        p.replace(eccentricity=0.0)


@pytest.mark.parametrize('name, vanes', [('motor.yaml', 8), ('motor_n4.yaml', 4),
                                         ('motor_n5.yaml', 5), ('motor_n16.yaml', 16)])
def test_shipped_config_files_load(name: str, vanes: int) -> None:
    values = read_params_file(CONFIG / name)
    p = MotorParams.from_mapping(values, allowed_extra=values.keys() - PARAM_SPECS.keys())
    assert p.vanes == vanes
    assert p == MotorParams(vanes=vanes).validated()


def test_ros_params_file_sections_merge(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    vanes: 5\n    inertia: 0.001\n'
                    'air_motor:\n  ros__parameters:\n    vanes: 16\n'
                    'other_node:\n  ros__parameters:\n    vanes: 3\n')
    assert read_params_file(path) == {'vanes': 16, 'inertia': 0.001}


def test_flat_params_file(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('vanes: 4\n')
    assert read_params_file(path) == {'vanes': 4}


def test_malformed_yaml_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    vanes: [8\n    inertia: 1\n')
    with pytest.raises(ParameterError) as info:
        read_params_file(path)
    assert str(path) in str(info.value) and 'line' in str(info.value)


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match='cannot be read'):
        read_params_file(tmp_path / 'nope.yaml')


def test_section_without_ros_parameters_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  vanes: 4\n')
    with pytest.raises(ParameterError, match="'ros__parameters'"):
        read_params_file(path)


def test_parse_value_uses_yaml_scalars() -> None:
    assert parse_value('8') == 8 and parse_value('0.5') == 0.5
    assert parse_value('conservative') == 'conservative'


def test_a_bool_spec_takes_true_or_false_only() -> None:
    from airmotor_sim.config_schema import ParamSpec
    spec = ParamSpec('flag', bool, '', 'a switch')
    assert spec.check(True) is True and spec.check(False) is False
    for bad in (1, 0, 'true', None):
        with pytest.raises(ParameterError, match=r"parameter 'flag' = .*: must be true or false"):
            spec.check(bad)


def test_zero_initial_pressure_is_the_exhaust_pressure_bit_for_bit() -> None:
    from airmotor_sim.physics.model import AirMotorModel
    default = MotorParams().validated()
    assert (default.initial_pressure_a, default.initial_pressure_b) == (0.0, 0.0)
    explicit = default.replace(initial_pressure_a=default.exhaust_pressure,
                               initial_pressure_b=default.exhaust_pressure)
    assert AirMotorModel(default).initial_state().x == AirMotorModel(explicit).initial_state().x
    lower = default.replace(exhaust_pressure=90000.0)
    assert AirMotorModel(lower).initial_state().p_a == 90000.0       # follows the exhaust
    assert default.replace(initial_pressure_b=2e5).start_pressure_b == 2e5
    with pytest.raises(ParameterError, match="'initial_pressure_a' = -1.0: must be a finite "
                                             'number >= 0 and <= 1e'):
        default.replace(initial_pressure_a=-1.0)
