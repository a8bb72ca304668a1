"""The one configuration pattern: every table refuses an unknown name with a hint, and
checks its values with the same rules."""

from __future__ import annotations

import math

import pytest

from airmotor_sim.config_schema import ConfigTable, ParameterError, ParamSpec, specs_table
from airmotor_sim.control.pid import PIDGains
from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.physics.params import MotorParams

TABLES = [(MotorParams, 'inertia'), (NodeConfig, 'publish_rate'),
          (ControllerConfig, 'feedback_timeout'), (PIDGains, 'output_limit')]


@pytest.mark.parametrize('table, name', TABLES)
def test_every_table_refuses_a_misspelt_name_with_the_close_one(
        table: type[ConfigTable], name: str) -> None:
    misspelt = name[:-1]
    with pytest.raises(ParameterError) as info:
        table.from_mapping({misspelt: 1.0})
    assert str(info.value) == (f"parameter '{misspelt}' = 1.0: is not a known parameter "
                               f"(did you mean '{name}'?)")


@pytest.mark.parametrize('table, name', TABLES)
def test_every_table_checks_values_with_its_specs(table: type[ConfigTable], name: str) -> None:
    with pytest.raises(ParameterError, match=f"parameter '{name}' = -1.0: must be"):
        table.from_mapping({name: -1.0})
    assert table.from_mapping({}) == table()
    assert set(table().as_dict()) == set(table.SPECS)


@pytest.mark.parametrize('table, name', TABLES)
def test_every_table_is_checked_and_normalised_on_construction(
        table: type[ConfigTable], name: str) -> None:
    with pytest.raises(ParameterError, match=f"parameter '{name}' = -1.0: must be"):
        table(**{name: -1.0})


def test_construction_normalises_integers_for_floats() -> None:
    assert isinstance(MotorParams(supply_pressure=500000).supply_pressure, float)
    assert isinstance(NodeConfig(physics_rate=2000).physics_rate, float)


def test_a_table_breaking_a_rule_between_values_cannot_be_built() -> None:
    with pytest.raises(ParameterError, match="parameter 'vanes' = 2: must be an integer >= 3"):
        MotorParams(vanes=2)
    with pytest.raises(ParameterError, match="parameter 'publish_rate' = 2000.0: must be <= "):
        NodeConfig(publish_rate=2000.0)


@pytest.mark.parametrize('table, name', TABLES)
def test_replace_validates_and_refuses_unknown_names(table: type[ConfigTable], name: str) -> None:
    base = table()
    with pytest.raises(ParameterError, match='is not a known parameter'):
        base.replace(no_such_name=1)
    with pytest.raises(ParameterError, match=f"'{name}'"):
        base.replace(**{name: float('nan')})


def test_a_table_refuses_the_names_of_another() -> None:
    # motor_node's two tables together: test_motor_parameters.py.
    with pytest.raises(ParameterError, match="'physics_rate'"):
        MotorParams.from_mapping({'vanes': 4, 'physics_rate': 500.0})


def test_a_table_cannot_specify_a_name_twice() -> None:
    spec = ParamSpec('x', float, 'm', 'a length')
    with pytest.raises(ValueError, match="'x' is specified twice"):
        specs_table(spec, spec)


def test_the_controller_gains_are_the_pid_defaults_and_validated_once() -> None:
    config = ControllerConfig()
    gains = config.gains()
    assert (gains.kp, gains.ki, gains.kd, gains.output_limit) == (
        config.kp, config.ki, config.kd, config.output_limit)
    assert gains.sample_time == pytest.approx(1.0 / config.control_rate)
    assert gains == PIDGains()


@pytest.mark.parametrize('table', [MotorParams, NodeConfig, ControllerConfig])
def test_every_numeric_ros_parameter_has_a_finite_range_holding_its_default(
        table: type[ConfigTable]) -> None:
    # The ROS descriptors publish these bounds: a GUI slider cannot span infinity.
    defaults = table().as_dict()
    for name, spec in table.SPECS.items():
        if spec.kind in (int, float):
            assert spec.low is not None and spec.high is not None, name
            assert math.isfinite(spec.low) and math.isfinite(spec.high), name
            assert spec.check(defaults[name]) == defaults[name], name
        assert defaults[name] is not None, name          # every parameter has a value
