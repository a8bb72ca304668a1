"""motor_node's own parameters: defaults, rules, and the shared params files."""

from __future__ import annotations

from pathlib import Path

import pytest

from airmotor_sim.cli import load_params
from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.driver.node_config import NODE_SPECS, NodeConfig
from airmotor_sim.physics.params import MotorParams

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_defaults_are_valid_and_as_documented() -> None:
    config = NodeConfig()
    assert (config.physics_rate, config.publish_rate, config.max_step, config.command_timeout,
            config.joint_name) == (1000.0, 100.0, 1e-3, 0.5, 'rotor_joint')
    assert config.physics_period == pytest.approx(1e-3)
    assert NODE_SPECS['joint_name'].read_only
    assert (config.publish_clock, config.real_time_factor, config.lockstep,
            config.lockstep_timeout, config.physics_priority) == (False, 1.0, False, 1.0, 0)


@pytest.mark.parametrize('changes, message', [
    ({'physics_rate': 5.0}, "parameter 'physics_rate' = 5.0: must be a finite number >= 10"),
    ({'publish_rate': 0.0}, "parameter 'publish_rate' = 0.0: must be a finite number > 0"),
    ({'publish_rate': 2000.0}, "parameter 'publish_rate' = 2000.0: must be <= physics_rate "
                               "(1000 Hz)"),
    ({'max_step': 0.01}, "parameter 'max_step' = 0.01: must be a finite number > 0 and <= 0.001"),
    ({'command_timeout': -1.0}, "parameter 'command_timeout' = -1.0: must be a finite number "
                                ">= 0"),
    ({'joint_name': ''}, "parameter 'joint_name' = '': must be a non-empty string"),
    ({'joint_name': 3}, "parameter 'joint_name' = 3: must be a non-empty string"),
    ({'physics_rate': float('nan')}, "parameter 'physics_rate' = nan"),
])
def test_invalid_values_name_parameter_value_and_rule(changes: dict, message: str) -> None:
    with pytest.raises(ParameterError) as info:
        NodeConfig.from_mapping(changes)
    assert str(info.value).startswith(message)


def test_integer_rates_are_accepted_as_floats() -> None:
    config = NodeConfig.from_mapping({'physics_rate': 2000, 'publish_rate': 2000})
    assert config.physics_rate == 2000.0 and isinstance(config.publish_rate, float)


@pytest.mark.parametrize('name, vanes', [('motor.yaml', 8), ('motor_n4.yaml', 4),
                                         ('motor_n5.yaml', 5), ('motor_n16.yaml', 16)])
def test_shipped_files_hold_both_parameter_sets(name: str, vanes: int) -> None:
    values = read_params_file(CONFIG / name)
    assert set(NODE_SPECS) <= set(values)
    assert NodeConfig.from_mapping({k: v for k, v in values.items() if k in NODE_SPECS}
                                   ) == NodeConfig()
    # The offline command line reads the same file and skips the node's parameters.
    assert load_params(str(CONFIG / name), []) == MotorParams(vanes=vanes)


@pytest.mark.parametrize('changes, message', [
    ({'real_time_factor': 2.0}, "parameter 'real_time_factor' = 2.0: must be 1 unless "
                                "publish_clock is true"),
    ({'real_time_factor': 0.0}, "parameter 'real_time_factor' = 0.0: must be 1 unless"),
    ({'lockstep': True}, "parameter 'lockstep' = True: needs publish_clock true"),
    ({'publish_clock': True, 'real_time_factor': -1.0},
     "parameter 'real_time_factor' = -1.0: must be a finite number >= 0 and <= 1000"),
    ({'publish_clock': 1}, "parameter 'publish_clock' = 1: must be true or false"),
    ({'publish_clock': True, 'lockstep': True, 'lockstep_timeout': 0.0},
     "parameter 'lockstep_timeout' = 0.0: must be a finite number > 0"),
    ({'publish_clock': True, 'real_time_factor': 0.0, 'physics_priority': 50},
     "parameter 'real_time_factor' = 0.0: must be > 0 with physics_priority = 50"),
    ({'physics_priority': 100}, "parameter 'physics_priority' = 100: must be an integer >= 0 "
                                "and <= 99"),
])
def test_clock_settings_are_checked_together(changes: dict, message: str) -> None:
    with pytest.raises(ParameterError) as info:
        NodeConfig.from_mapping(changes)
    assert str(info.value).startswith(message)


def test_simulated_clock_settings_are_valid_together() -> None:
    config = NodeConfig.from_mapping({'publish_clock': True, 'real_time_factor': 0,
                                      'lockstep': True})
    assert config.real_time_factor == 0.0 and config.lockstep
    assert NODE_SPECS['publish_clock'].read_only and NODE_SPECS['lockstep'].read_only
    assert not NODE_SPECS['real_time_factor'].read_only
