"""urdf/airmotor.urdf.xacro and config/ros2_controllers.yaml as installed: processed by
xacro (the PyPI package, as ``xacro`` on a ROS machine), parsed by urdf_parser_py, and
checked against the nodes' parameters and the shipped params files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
import xacro
import yaml
from urdf_parser_py.urdf import URDF

from airmotor_sim.config_schema import read_params_file
from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.interfaces import JOINT_COMMANDS, JOINT_STATES, fully_qualified_name
from airmotor_sim.physics.params import MotorParams
from airmotor_sim.ros.launch_config import (
    DESCRIPTION_FILE,
    HARDWARE_NAMESPACE,
    ROS2_CONTROLLERS_FILE,
    normalised_namespace,
    robot_description,
)

MOTOR = read_params_file(shipped_config('motor.yaml'))
CONTROLLER = read_params_file(shipped_config('speed_controller.yaml'), 'speed_controller')
PLUGIN = 'joint_state_topic_hardware_interface/JointStateTopicSystem'


def _xacro(**mappings: str) -> str:
    path = shipped_config('motor.yaml').parent.parent / 'urdf' / DESCRIPTION_FILE
    assert path.is_file(), f'{path} is not installed'
    return xacro.process_file(str(path), mappings=mappings).toxml()


def _ros2_control(text: str) -> ET.Element:
    systems = ET.fromstring(text).findall('ros2_control')
    assert len(systems) == 1
    return systems[0]


def test_joint_and_rotor_inertia_follow_the_nodes_parameters() -> None:
    robot = URDF.from_xml_string(_xacro())
    joint, = robot.joints
    # One name everywhere: the URDF, motor_node's joint_states, speed_controller's joint.
    assert (joint.name == MOTOR['joint_name'] == NodeConfig().joint_name
            == CONTROLLER['joint_name'] == ControllerConfig().joint_name)
    assert joint.type == 'continuous' and joint.axis == [0.0, 0.0, 1.0]
    rotor = robot.link_map[joint.child]
    inertia = rotor.inertial.inertia
    assert inertia.izz == MOTOR['inertia'] == MotorParams().inertia
    # A solid cylinder of the rotor's radius and length with that axial inertia.
    r, length = MOTOR['rotor_radius'], MOTOR['vane_length']
    mass = rotor.inertial.mass
    assert mass == pytest.approx(2.0 * MOTOR['inertia'] / r ** 2)
    assert inertia.ixx == inertia.iyy == pytest.approx(mass * (3 * r ** 2 + length ** 2) / 12)
    assert inertia.ixx + inertia.iyy >= inertia.izz                # a physical body
    assert robot.get_root() == joint.parent


def test_ros2_control_block_drives_the_motor_through_the_topic_plugin() -> None:
    system = _ros2_control(_xacro(hardware_namespace=HARDWARE_NAMESPACE))
    hardware = system.find('hardware')
    assert hardware.findtext('plugin') == PLUGIN
    params = {p.get('name'): p.text for p in hardware.findall('param')}
    assert params == {
        'joint_commands_topic': f'/{HARDWARE_NAMESPACE}/{JOINT_COMMANDS}',
        'joint_states_topic': f'/{HARDWARE_NAMESPACE}/{JOINT_STATES}',
        'trigger_joint_command_threshold': repr(CONTROLLER['trigger_joint_command_threshold'])}
    assert (float(params['trigger_joint_command_threshold'])
            == ControllerConfig().trigger_joint_command_threshold)
    joint, = system.findall('joint')
    assert joint.get('name') == MOTOR['joint_name']
    assert [c.get('name') for c in joint.findall('command_interface')] == ['velocity',
                                                                           'position']
    states = joint.findall('state_interface')
    assert [s.get('name') for s in states] == ['position', 'velocity', 'effort']
    initial = {s.get('name'): float(s.findtext('param')) for s in states[:2]}
    assert initial == {'position': MOTOR['initial_angle'], 'velocity': MOTOR['initial_velocity']}


def test_mock_hardware_switches_to_generic_system_and_namespace_sets_the_topics() -> None:
    hardware = _ros2_control(_xacro(mock_hardware='true')).find('hardware')
    assert hardware.findtext('plugin') == 'mock_components/GenericSystem'
    assert [p.get('name') for p in hardware.findall('param')] == ['calculate_dynamics']
    hardware = _ros2_control(_xacro(hardware_namespace='')).find('hardware')
    topics = {p.get('name'): p.text for p in hardware.findall('param')}
    assert topics['joint_commands_topic'] == '/' + JOINT_COMMANDS
    assert topics['joint_states_topic'] == '/' + JOINT_STATES


def _plugin_topics(text: str) -> tuple[str, str]:
    params = {p.get('name'): p.text for p in _ros2_control(text).find('hardware').findall('param')}
    return params['joint_commands_topic'], params['joint_states_topic']


#: Spellings of one namespace, and of none, as users write them.
SPELLINGS = ['left', '/left', '/left/', 'left/', 'robot/left', '/robot/left/', '', '/']


@pytest.mark.parametrize('namespace', SPELLINGS)
def test_every_spelling_of_the_namespace_gives_the_topics_of_the_nodes_in_it(
        namespace: str) -> None:
    # Where rcl puts a node's relative topics in that namespace (fully_qualified_name is
    # the node FQN rule, the same for a topic name); the launch file's spelling too.
    expected = (fully_qualified_name(namespace, JOINT_COMMANDS),
                fully_qualified_name(namespace, JOINT_STATES))
    assert _plugin_topics(_xacro(hardware_namespace=namespace)) == expected
    assert _plugin_topics(_xacro(hardware_namespace=normalised_namespace(namespace))) == expected


@pytest.mark.parametrize('arguments, namespace', [
    ([], ''), (['hardware_namespace:='], ''), (['hardware_namespace:=/left'], 'left'),
    (['hardware_namespace:=left/'], 'left'), (['hardware_namespace:=/'], ''),
])
def test_the_xacro_command_line_takes_the_namespace_empty_for_the_root(
        arguments: list[str], namespace: str) -> None:
    config = shipped_config('motor.yaml').parent
    result = subprocess.run(
        [str(Path(sys.executable).parent / 'xacro'),
         str(config.parent / 'urdf' / DESCRIPTION_FILE), f'motor_params:={config / "motor.yaml"}',
         f'controller_params:={config / "speed_controller.yaml"}', *arguments],
        capture_output=True, text=True, timeout=60.0, check=True)
    assert _plugin_topics(result.stdout) == (fully_qualified_name(namespace, JOINT_COMMANDS),
                                             fully_qualified_name(namespace, JOINT_STATES))


def test_the_launch_files_description_is_the_xacros(tmp_path: Path) -> None:
    config = shipped_config('motor.yaml').parent
    assert robot_description(config, str(config / 'motor.yaml'), HARDWARE_NAMESPACE) == _xacro(
        hardware_namespace=HARDWARE_NAMESPACE)
    # Another motor's params file: its values, not the shipped ones.
    other = tmp_path / 'motor.yaml'
    other.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        **MOTOR, 'inertia': 0.002, 'joint_name': 'left_motor'}}}))
    robot = URDF.from_xml_string(robot_description(config, str(other), 'left', True))
    assert robot.joints[0].name == 'left_motor'
    assert robot.link_map['rotor_link'].inertial.inertia.izz == 0.002


def test_controllers_yaml_names_the_joint_and_interfaces_of_the_description() -> None:
    path = shipped_config(ROS2_CONTROLLERS_FILE)
    controllers = yaml.safe_load(path.read_text())
    manager = controllers['controller_manager']['ros__parameters']
    assert manager['update_rate'] == 100
    assert manager['joint_state_broadcaster']['type'] == (
        'joint_state_broadcaster/JointStateBroadcaster')
    commands = [c.get('name') for c in
                _ros2_control(_xacro()).find('joint').findall('command_interface')]
    for name, interface in (('velocity_controller', 'velocity'),
                            ('position_controller', 'position')):
        assert manager[name]['type'] == 'forward_command_controller/ForwardCommandController'
        settings = controllers[name]['ros__parameters']
        assert settings == {'joints': [MOTOR['joint_name']], 'interface_name': interface}
        assert interface in commands
    # The command watchdog waits for more than a few controller_manager cycles.
    assert ControllerConfig().joint_command_timeout >= 10.0 / manager['update_rate']
