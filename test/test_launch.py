"""launch/airmotor.launch.py as installed: what can be checked without ``launch``, and
``generate_launch_description()`` where ``launch`` and ``launch_ros`` are installed."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
import yaml
from urdf_parser_py.urdf import URDF

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.interfaces import (
    JOINT_COMMANDS,
    JOINT_STATES,
    MOTOR_NODE,
    fully_qualified_name,
)
from airmotor_sim.recording.live import NODE_NAME as LIVE_VIEW_NODE
from airmotor_sim.recording.live import LiveViewConfig
from airmotor_sim.ros.launch_config import (
    CONTROLLER_FILE,
    CONTROLLER_MANAGER,
    DEFAULT_MOTOR_FILE,
    HARDWARE_NAMESPACE,
    LAUNCH_ARGUMENTS,
    MOTOR_EXECUTABLES,
    ROBOT_STATE_PUBLISHER,
    ROS2_CONTROLLERS_FILE,
    SENSOR_FILES,
    VANE_FILES,
    launch_plan,
    launch_values,
    launched_nodes,
    motor_parameters,
    normalised_namespace,
    package_installed,
    recorder_arguments,
    sim_time_parameters,
)

SOURCE = Path(__file__).resolve().parents[1]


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
    assert {'LAUNCH_ARGUMENTS', 'launch_plan'} <= imported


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
    nodes = [n for n in nodes if isinstance(n, Node)]
    assert len(nodes) == len(expected)
    assert [n.node_executable for n in nodes] == [e.executable for e in expected]


def _everything_installed(_name: str) -> bool:
    return True


def test_description_true_adds_robot_state_publisher_where_it_is_installed() -> None:
    config = _share() / 'config'
    plan = launch_plan({'description': 'true', 'namespace': 'left'}, config,
                       _everything_installed)
    motor, controller, publisher = plan.nodes
    assert (publisher.package, publisher.executable) == (ROBOT_STATE_PUBLISHER,) * 2
    # In the motor's namespace, so that it reads the motor's joint_states.
    assert motor.namespace == controller.namespace == publisher.namespace == 'left'
    robot = URDF.from_xml_string(publisher.parameters[0]['robot_description'])
    assert [j.name for j in robot.joints] == [NodeConfig().joint_name]
    assert plan.notes == []
    # Here (no robot_state_publisher) the ament index is asked and says no.
    here = launch_plan({'description': 'true'}, config)
    assert len(here.nodes) == 2 + package_installed(ROBOT_STATE_PUBLISHER)
    missing = launch_plan({'description': 'true'}, config, lambda name: False)
    assert len(missing.nodes) == 2
    assert missing.notes == ['description:=true: robot_state_publisher is not installed, so '
                             'it is not started']


def test_ros2_control_true_makes_motor_and_controller_the_plugins_hardware() -> None:
    config = _share() / 'config'
    nodes = launched_nodes({'ros2_control': 'true'}, config, _everything_installed)
    motor, controller, publisher, manager, active, inactive = nodes
    assert motor.namespace == controller.namespace == HARDWARE_NAMESPACE
    assert publisher.namespace == manager.namespace == ''       # reads JSB's /joint_states
    assert (manager.package, manager.executable) == (CONTROLLER_MANAGER, 'ros2_control_node')
    assert manager.parameters == [str(config / ROS2_CONTROLLERS_FILE)]
    assert Path(manager.parameters[0]).is_file()
    assert manager.remappings == [('~/robot_description', '/robot_description')]
    assert active.arguments[:2] == ['joint_state_broadcaster', 'velocity_controller']
    assert inactive.arguments[:2] == ['position_controller', '--inactive']
    controllers = yaml.safe_load(Path(manager.parameters[0]).read_text())
    declared = set(controllers[CONTROLLER_MANAGER]['ros__parameters']) - {'update_rate'}
    assert declared == {*active.arguments[:2], inactive.arguments[0]}
    # The plugin's topics are the ones the two nodes use in their namespace.
    hardware = ET.fromstring(publisher.parameters[0]['robot_description']).find(
        'ros2_control/hardware')
    params = {p.get('name'): p.text for p in hardware.findall('param')}
    assert params['joint_commands_topic'] == f'/{HARDWARE_NAMESPACE}/{JOINT_COMMANDS}'
    assert params['joint_states_topic'] == f'/{HARDWARE_NAMESPACE}/{JOINT_STATES}'
    other = launched_nodes({'ros2_control': 'true', 'namespace': 'm2', 'vanes': '16'},
                           config, _everything_installed)
    assert other[0].namespace == 'm2' and other[0].parameters[0].endswith('motor_n16.yaml')
    assert 'm2/joint_states' in other[2].parameters[0]['robot_description']


def test_ros2_control_true_refuses_to_start_without_ros2_control() -> None:
    with pytest.raises(ParameterError, match="parameter 'ros2_control' = 'true': needs the "
                                             'packages controller_manager'):
        launched_nodes({'ros2_control': 'true'}, _share() / 'config',
                       lambda name: name == ROBOT_STATE_PUBLISHER)


def _plugin_topics(description: str) -> tuple[str, str]:
    hardware = ET.fromstring(description).find('ros2_control/hardware')
    params = {p.get('name'): p.text for p in hardware.findall('param')}
    return params['joint_commands_topic'], params['joint_states_topic']


@pytest.mark.parametrize('namespace', ['left', '/left', '/left/', 'left/', '/robot/left/'])
def test_ros2_control_in_a_namespace_gives_the_plugin_the_nodes_topics(namespace: str) -> None:
    nodes = launched_nodes({'ros2_control': 'true', 'namespace': namespace}, _share() / 'config',
                           _everything_installed)
    motor, controller, publisher = nodes[:3]
    assert motor.namespace == controller.namespace == namespace.strip('/')
    # Where rcl puts the nodes' relative joint_commands and joint_states in it.
    assert _plugin_topics(publisher.parameters[0]['robot_description']) == (
        fully_qualified_name(namespace, JOINT_COMMANDS),
        fully_qualified_name(namespace, JOINT_STATES))


@pytest.mark.parametrize('namespace', ['', '/'])
def test_ros2_control_without_a_namespace_takes_the_hardware_namespace(namespace: str) -> None:
    nodes = launched_nodes({'ros2_control': 'true', 'namespace': namespace}, _share() / 'config',
                           _everything_installed)
    assert nodes[0].namespace == HARDWARE_NAMESPACE
    assert _plugin_topics(nodes[2].parameters[0]['robot_description']) == (
        fully_qualified_name(HARDWARE_NAMESPACE, JOINT_COMMANDS),
        fully_qualified_name(HARDWARE_NAMESPACE, JOINT_STATES))
    assert launched_nodes({'namespace': namespace}, _share() / 'config')[0].namespace == ''


@pytest.mark.parametrize('namespace', ['left right', 'left//right', '1left', 'left-1'])
def test_an_invalid_namespace_is_refused_naming_the_argument(namespace: str) -> None:
    with pytest.raises(ParameterError, match=f"parameter 'namespace' = '{namespace}': is not "
                                             'a valid ROS namespace: '):
        normalised_namespace(namespace)
    with pytest.raises(ParameterError, match="parameter 'namespace'"):
        launched_nodes({'namespace': namespace}, '/nonexistent')


def test_params_file_comes_after_the_shipped_files_and_reaches_the_description(
        tmp_path: Path) -> None:
    config = _share() / 'config'
    own = tmp_path / 'mine.yaml'
    own.write_text(yaml.safe_dump({MOTOR_NODE: {'ros__parameters': {
        'joint_name': 'left_motor', 'inertia': 0.002}}}))
    motor = launched_nodes({'params_file': str(own)}, config)[0]
    assert motor.parameters == [str(config / DEFAULT_MOTOR_FILE), str(own), {}]
    motor = launched_nodes({'params_file': str(own), 'vanes': '6', 'sensors': 'realistic',
                            'real_time_factor': '1'}, config)[0]
    assert motor.parameters == [str(config / DEFAULT_MOTOR_FILE), {'vanes': 6},
                                str(config / SENSOR_FILES['realistic']), str(own),
                                {'publish_clock': True, 'real_time_factor': 1.0}]
    # The description follows the files as the node reads them: the own file's values.
    publisher = launched_nodes({'params_file': str(own), 'description': 'true'}, config,
                               _everything_installed)[2]
    robot = URDF.from_xml_string(publisher.parameters[0]['robot_description'])
    assert robot.joints[0].name == 'left_motor'
    assert robot.link_map['rotor_link'].inertial.inertia.izz == 0.002


def test_a_bad_params_file_is_refused_with_the_reason(tmp_path: Path) -> None:
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ParameterError, match=f"parameter 'params_file' = '{missing}': cannot be "
                                             'read: No such file or directory'):
        launched_nodes({'params_file': str(missing)}, '/nonexistent')
    typo = tmp_path / 'typo.yaml'
    typo.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'inertai': 0.002}}}))
    with pytest.raises(ParameterError, match="parameter 'params_file' = .*: holds parameter "
                                             "'inertai' = 0.002: is not a known parameter "
                                             r"\(did you mean 'inertia'\?\)"):
        launched_nodes({'params_file': str(typo)}, '/nonexistent')


def test_the_sensor_profile_adds_its_installed_params_file() -> None:
    config = _share() / 'config'
    for profile, name in SENSOR_FILES.items():
        files = launched_nodes({'sensors': profile}, config)[0].parameters[1:-1]
        assert files == ([] if name is None else [str(config / name)])
        assert all(Path(f).is_file() and read_params_file(f) for f in files)
    with pytest.raises(ParameterError, match="parameter 'sensors' = 'noisy': must be one of "
                                             "'ideal', 'realistic'"):
        launched_nodes({'sensors': 'noisy'}, config)


def test_lifecycle_true_starts_the_managed_motor_node_under_the_same_name() -> None:
    config = _share() / 'config'
    plain, = [n for n in launched_nodes({}, config) if n.name == MOTOR_NODE]
    managed, = [n for n in launched_nodes({'lifecycle': 'true', 'namespace': '/left'}, config)
                if n.name == MOTOR_NODE]
    assert (plain.executable, managed.executable) == (MOTOR_EXECUTABLES['false'],
                                                      MOTOR_EXECUTABLES['true'])
    assert managed.parameters == plain.parameters and managed.namespace == 'left'
    assert all(_installed_executable_ok(e) for e in MOTOR_EXECUTABLES.values())


def test_live_view_true_adds_live_view_in_the_namespace_on_its_port() -> None:
    config = _share() / 'config'
    assert all(n.name != LIVE_VIEW_NODE for n in launched_nodes({}, config))
    view = launched_nodes({'live_view': 'true', 'namespace': 'left'}, config)[-1]
    assert (view.executable, view.name, view.namespace) == ('live_view', LIVE_VIEW_NODE, 'left')
    assert view.parameters == [{'port': LiveViewConfig().port}]
    assert _installed_executable_ok(view.executable)
    view = launched_nodes({'live_view': 'true', 'live_view_port': '0'}, config)[-1]
    assert view.parameters == [{'port': 0}]
    with pytest.raises(ParameterError, match="parameter 'live_view_port' = '70000': must be an "
                                             'integer >= 0 and <= 65535'):
        launched_nodes({'live_view': 'true', 'live_view_port': '70000'}, config)


def test_every_argument_is_described_and_documented_with_its_default() -> None:
    # What --show-args prints: each argument's description (and its choices).
    for argument in LAUNCH_ARGUMENTS:
        assert argument.description.strip(), argument.name
        if argument.default in ('true', 'false'):
            assert argument.choices == ('true', 'false'), argument.name
        assert launch_values({})[argument.name] == argument.default
    rows = re.findall(r'^\| `(\w+)` \| (?:`([^`]+)`|empty) \|',
                      (SOURCE / 'docs' / 'launch.md').read_text(), re.MULTILINE)
    assert rows == [(a.name, a.default) for a in LAUNCH_ARGUMENTS]


def test_launch_arguments_are_numbers_as_ros_reads_them() -> None:
    # PyYAML read 1e1 as a string, refused as a factor; ROS reads a double.
    assert sim_time_parameters('1e1')[0]['real_time_factor'] == 10.0
