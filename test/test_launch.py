"""launch/airmotor.launch.py as installed: what can be checked without ``launch``, and
``generate_launch_description()`` where ``launch`` and ``launch_ros`` are installed."""

from __future__ import annotations

import ast
import importlib.util
import os
from pathlib import Path

import pytest

from airmotor_sim.launch_config import (CONTROLLER_FILE, DEFAULT_MOTOR_FILE, VANE_FILES,
                                        motor_parameters, recorder_arguments,
                                        sim_time_parameters)
from airmotor_sim.params import ParameterError, read_params_file


def _share() -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('airmotor_sim'))


def _launch_file() -> Path:
    path = _share() / 'launch' / 'airmotor.launch.py'
    assert path.is_file(), f'{path} is not installed'
    return path


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [node for node in ast.walk(tree) if isinstance(node, ast.Call)
            and getattr(node.func, 'id', getattr(node.func, 'attr', None)) == name]


def _keyword(call: ast.Call, name: str):
    return next((ast.literal_eval(k.value) for k in call.keywords if k.arg == name), None)


def test_installed_launch_file_uses_only_declared_arguments_and_installed_executables() -> None:
    tree = ast.parse(_launch_file().read_text())
    declared = [ast.literal_eval(c.args[0]) for c in _calls(tree, 'DeclareLaunchArgument')]
    assert declared == ['vanes', 'record', 'bag', 'real_time_factor']
    used = {ast.literal_eval(c.args[0]) for c in _calls(tree, 'LaunchConfiguration')}
    assert used == set(declared)
    nodes = _calls(tree, 'Node')
    assert [_keyword(n, 'executable') for n in nodes] == ['motor_node', 'speed_controller',
                                                          'record']
    for node in nodes:   # package=PACKAGE, the constant checked below
        package = next(k.value for k in node.keywords if k.arg == 'package')
        assert isinstance(package, ast.Name) and package.id == 'PACKAGE'
    lib = _share().parent.parent / 'lib' / 'airmotor_sim'
    for node in nodes:
        executable = lib / _keyword(node, 'executable')
        assert executable.is_file() and os.access(executable, os.X_OK), executable
    assert ast.literal_eval(next(
        n.value for n in tree.body if isinstance(n, ast.Assign)
        and getattr(n.targets[0], 'id', '') == 'PACKAGE')) == 'airmotor_sim'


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
    assert set(arguments) == {'vanes', 'record', 'bag'}
    context = LaunchContext()
    context.launch_configurations.update({'vanes': '16', 'record': 'true', 'bag': 'b'})
    nodes = description.entities[-1].execute(context)
    assert len(nodes) == 3 and all(isinstance(n, Node) for n in nodes)
