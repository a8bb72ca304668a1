"""launch/airmotor.launch.py as installed: what can be checked without ``launch``, and
``generate_launch_description()`` where ``launch`` and ``launch_ros`` are installed."""

from __future__ import annotations

import ast
import importlib.util
import os
from pathlib import Path

import pytest

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.ros.launch_config import (
    CONTROLLER_FILE,
    DEFAULT_MOTOR_FILE,
    LAUNCH_ARGUMENTS,
    VANE_FILES,
    launch_values,
    launched_nodes,
    motor_parameters,
    recorder_arguments,
    sim_time_parameters,
)


def _share() -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('airmotor_sim'))


def _launch_file() -> Path:
    path = _share() / 'launch' / 'airmotor.launch.py'
    assert path.is_file(), f'{path} is not installed'
    return path


def _installed_executable_ok(name: str) -> bool:
    executable = _share().parent.parent / 'lib' / 'airmotor_sim' / name
    return executable.is_file() and os.access(executable, os.X_OK)


def test_default_launch_starts_motor_and_controller_with_the_shipped_files() -> None:
    config = _share() / 'config'
    nodes = launched_nodes({}, config)
    assert [(n.executable, n.name) for n in nodes] == [('motor_node', 'air_motor'),
                                                       ('speed_controller', 'speed_controller')]
    assert nodes[0].parameters == [str(config / DEFAULT_MOTOR_FILE), {}]
    assert nodes[1].parameters == [str(config / CONTROLLER_FILE), {}]
    assert all(_installed_executable_ok(n.executable) for n in nodes)


def test_record_true_adds_the_installed_recorder_with_the_bag_directory() -> None:
    nodes = launched_nodes({'record': 'true', 'bag': 'runs/a', 'real_time_factor': '2'},
                           _share() / 'config')
    recorder = nodes[-1]
    assert (recorder.executable, recorder.name) == ('record', 'airmotor_recorder')
    assert recorder.arguments == ['-o', 'runs/a', '--use-sim-time']
    assert _installed_executable_ok(recorder.executable)
    assert nodes[0].parameters[-1] == {'publish_clock': True, 'real_time_factor': 2.0}


@pytest.mark.parametrize('given, words', [
    ({'record': 'yes'}, "parameter 'record' = 'yes': must be one of 'true', 'false'"),
    ({'vane': '8'}, "did you mean 'vanes'"),
])
def test_bad_launch_arguments_are_refused_with_the_rule(given: dict, words: str) -> None:
    with pytest.raises(ParameterError, match=words):
        launched_nodes(given, '/nonexistent')


def test_launch_file_takes_arguments_and_nodes_from_launch_config() -> None:
    # The file must not name an argument or an executable of its own: all of them come
    # from LAUNCH_ARGUMENTS and launched_nodes, which the tests above check.
    tree = ast.parse(_launch_file().read_text())
    literals = {node.value for node in ast.walk(tree)
                if isinstance(node, ast.Constant) and isinstance(node.value, str)}
    names = {a.name for a in LAUNCH_ARGUMENTS} | {'motor_node', 'speed_controller', 'record'}
    assert not literals & names
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and node.module == 'airmotor_sim.ros.launch_config' for alias in node.names}
    assert {'LAUNCH_ARGUMENTS', 'launched_nodes'} <= imported


def test_every_parameter_file_the_launch_can_choose_is_installed_and_right() -> None:
    config = _share() / 'config'
    assert (config / CONTROLLER_FILE).is_file()
    for vanes, name in VANE_FILES.items():
        assert motor_parameters(str(vanes), config) == [str(config / name)]
        assert read_params_file(config / name)['vanes'] == vanes
    params = motor_parameters('6', config)
    assert params == [str(config / DEFAULT_MOTOR_FILE), {'vanes': 6}]
    assert Path(params[0]).is_file()


@pytest.mark.parametrize('vanes', ['2', '257', 'eight', '8.0', ''])
def test_bad_vanes_argument_is_refused_with_the_rule(vanes: str) -> None:
    with pytest.raises(ParameterError, match="parameter 'vanes'"):
        motor_parameters(vanes, '/nonexistent')


def test_recorder_arguments() -> None:
    assert recorder_arguments('') == []
    assert recorder_arguments('runs/a') == ['-o', 'runs/a']
    assert recorder_arguments('runs/a', '5') == ['-o', 'runs/a', '--use-sim-time']


def test_real_time_factor_argument_puts_all_three_nodes_on_simulated_time() -> None:
    assert sim_time_parameters('') == ({}, {})
    motor, controller = sim_time_parameters('5')
    assert motor == {'publish_clock': True, 'real_time_factor': 5.0}
    assert controller == {'use_sim_time': True}
    assert sim_time_parameters('0')[0]['real_time_factor'] == 0.0
    with pytest.raises(ParameterError, match="'real_time_factor' = -1.0: must be a finite number "
                                             '>= 0'):
        sim_time_parameters('-1')


def test_generate_launch_description_where_launch_is_installed() -> None:
    missing = [m for m in ('launch', 'launch_ros') if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f'{" and ".join(missing)} not installed (not on PyPI; ROS 2 machines '
                    'have them): the launch file itself cannot be run here')
    from launch import LaunchContext, LaunchDescription
    from launch_ros.actions import Node

    spec = importlib.util.spec_from_file_location('airmotor_launch', _launch_file())
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert isinstance(description, LaunchDescription)
    arguments = {a.name: a.default_value for a in description.get_launch_arguments()}
    assert list(arguments) == [a.name for a in LAUNCH_ARGUMENTS]
    given = {'vanes': '16', 'record': 'true', 'bag': 'b'}
    context = LaunchContext()
    context.launch_configurations.update(launch_values(given))
    nodes = description.entities[-1].execute(context)
    expected = launched_nodes(given, _share() / 'config')
    assert len(nodes) == len(expected) and all(isinstance(n, Node) for n in nodes)
    assert [n.node_executable for n in nodes] == [e.executable for e in expected]
