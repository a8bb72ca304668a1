"""Everything ``launch/airmotor.launch.py`` decides, without the ``launch`` package.

The launch file declares :data:`LAUNCH_ARGUMENTS`, starts the nodes of
:func:`launch_plan` and logs its notes; it holds no choice of its own, so this module
(testable where ``launch`` is not installed) and the tests that run the launch file
where it is installed read their expectations from the same place. The robot
description is ``urdf/airmotor.urdf.xacro`` processed with the ``xacro`` module
(:func:`robot_description`), as ``xacro`` on the command line does. docs/launch.md
describes the arguments for users.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rclpy.exceptions import InvalidNamespaceException
from rclpy.validate_namespace import validate_namespace

from airmotor_sim.config_schema import (
    ParameterError,
    parse_value,
    read_params_file,
    unknown_name_error,
)
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.interfaces import MOTOR_NODE, RECORDER_NODE
from airmotor_sim.recording.live import LIVE_VIEW_SPECS, LiveViewConfig
from airmotor_sim.recording.live import NODE_NAME as LIVE_VIEW_NODE

#: Parameter files of the paper's motors by number of vanes (in the package's config/).
VANE_FILES = {4: 'motor_n4.yaml', 5: 'motor_n5.yaml', 8: 'motor.yaml', 16: 'motor_n16.yaml'}
#: Parameters of the default motor, the base for any other number of vanes.
DEFAULT_MOTOR_FILE = 'motor.yaml'
CONTROLLER_FILE = 'speed_controller.yaml'
#: The ros2_control controllers (controller_manager's parameters).
ROS2_CONTROLLERS_FILE = 'ros2_controllers.yaml'
#: The robot description, in the package's urdf/.
DESCRIPTION_FILE = 'airmotor.urdf.xacro'
#: Params files of the sensor profiles (in config/; None: ideal sensors, no file).
SENSOR_FILES: dict[str, str | None] = {'ideal': None, 'realistic': 'sensors_realistic.yaml'}
#: motor_node's executable, plain and managed (lifecycle:=false/true).
MOTOR_EXECUTABLES = {'false': 'motor_node', 'true': 'motor_lifecycle_node'}
#: The package whose executables the launch file starts.
PACKAGE = 'airmotor_sim'
#: Namespace of motor and controller under ros2_control:=true when none is given (the
#: default of the xacro's hardware_namespace): their joint_states must not be the
#: /joint_states of joint_state_broadcaster.
HARDWARE_NAMESPACE = 'airmotor'
ROBOT_STATE_PUBLISHER = 'robot_state_publisher'
CONTROLLER_MANAGER = 'controller_manager'
#: What ros2_control:=true needs, besides robot_state_publisher.
ROS2_CONTROL_PACKAGES = (CONTROLLER_MANAGER, 'joint_state_topic_hardware_interface',
                         'joint_state_broadcaster', 'forward_command_controller')
#: Controllers of ros2_controllers.yaml the launch spawns: active, then loaded inactive.
ACTIVE_CONTROLLERS = ('joint_state_broadcaster', 'velocity_controller')
INACTIVE_CONTROLLERS = ('position_controller',)


@dataclass(frozen=True)
class LaunchArgument:
    """One argument of the launch file (``ros2 launch airmotor_sim airmotor.launch.py NAME:=V``).

    Attributes
    ----------
    name, default, description : str
        As ``DeclareLaunchArgument`` takes them.
    choices : tuple of str
        The allowed values; empty for any.
    """

    name: str
    default: str
    description: str
    choices: tuple[str, ...] = ()


#: The launch file's arguments, in the order it declares them.
LAUNCH_ARGUMENTS: tuple[LaunchArgument, ...] = (
    LaunchArgument('vanes', '8', "number of vanes N: 4, 5, 8, 16 select the paper's parameter "
                                 'files, other N set vanes'),
    LaunchArgument('record', 'false', 'record the default topics into a bag',
                   ('true', 'false')),
    LaunchArgument('bag', '', 'bag directory for record:=true (default rosbag2_<date>-<time>)'),
    LaunchArgument('real_time_factor', '',
                   'run on simulated time at this factor of the wall clock (0: as fast as '
                   'possible); empty: node clock'),
    LaunchArgument('namespace', '',
                   f'namespace of the motor, the controller, the recorder and live_view '
                   f'(left, /left and /left/ are the same; empty: none, or '
                   f'{HARDWARE_NAMESPACE!r} with ros2_control:=true)'),
    LaunchArgument('params_file', '',
                   "a params file of one's own for the motor (node air_motor), read after "
                   "the vanes' and the sensors' files: its values override theirs (the "
                   'node checks them and ends with one error line for a bad one)'),
    LaunchArgument('sensors', 'ideal',
                   'sensor profile of the motor: ideal (exact measurements) or realistic '
                   '(config/sensors_realistic.yaml: encoder, noise, sensor filters and '
                   'delays of a test bench; docs/sensors.md)', tuple(SENSOR_FILES)),
    LaunchArgument('lifecycle', 'false',
                   'run the managed (lifecycle) motor_lifecycle_node instead of '
                   'motor_node: it starts unconfigured and runs after `ros2 lifecycle set '
                   '<namespace>/air_motor configure`, then `activate`', ('true', 'false')),
    LaunchArgument('live_view', 'false',
                   "also run live_view: the motor's topics in the Foxglove app on "
                   'ws://127.0.0.1:<live_view_port> (needs the pip package foxglove-sdk)',
                   ('true', 'false')),
    LaunchArgument('live_view_port', str(LiveViewConfig().port),
                   "TCP port of live_view's WebSocket server (0: any free port, logged)"),
    LaunchArgument('description', 'false',
                   'also run robot_state_publisher with urdf/airmotor.urdf.xacro, fed by the '
                   "motor's joint_states (where robot_state_publisher is installed)",
                   ('true', 'false')),
    LaunchArgument('ros2_control', 'false',
                   'the motor and the controller as the hardware of ros2_control: '
                   'ros2_control_node with the description and ros2_controllers.yaml, '
                   'robot_state_publisher, joint_state_broadcaster and velocity_controller '
                   'active, position_controller loaded (needs ros2_control and '
                   'joint_state_topic_hardware_interface)', ('true', 'false')),
)


@dataclass(frozen=True)
class NodeLaunch:
    """One node the launch file starts, as ``launch_ros.actions.Node`` takes it.

    Attributes
    ----------
    executable, name : str
        The package's console script and the node name ('' for the executable's own).
    parameters : list
        Params files and ``{name: value}`` overrides, in order.
    arguments : list of str
        The executable's own command-line arguments.
    package : str
        The package of the executable.
    namespace : str
        The node's namespace ('' for none).
    remappings : list of tuple
        (from, to) topic remappings.
    """

    executable: str
    name: str
    parameters: list = field(default_factory=list)
    arguments: list[str] = field(default_factory=list)
    package: str = PACKAGE
    namespace: str = ''
    remappings: list[tuple[str, str]] = field(default_factory=list)


@dataclass(frozen=True)
class LaunchPlan:
    """What the launch file does for a set of argument values.

    Attributes
    ----------
    nodes : list of NodeLaunch
        The nodes to start, in order.
    notes : list of str
        What it could not do and why (a package that is not installed), to log.
    """

    nodes: list[NodeLaunch]
    notes: list[str]


def package_installed(name: str) -> bool:
    """Return whether the ament index knows the package ``name``."""
    try:
        get_package_share_directory(name)
    except PackageNotFoundError:
        return False
    return True


def launch_values(given: Mapping[str, str]) -> dict[str, str]:
    """Return every launch argument's value: ``given`` over the defaults.

    Parameters
    ----------
    given : Mapping[str, str]
        Values as ``name:=value`` gives them.

    Returns
    -------
    dict of str to str
        A value for each of :data:`LAUNCH_ARGUMENTS`, ``namespace`` spelt as
        :func:`normalised_namespace` returns it.

    Raises
    ------
    ParameterError
        For a name that is not an argument, a value outside an argument's choices, or
        an invalid namespace.
    """
    values = {argument.name: argument.default for argument in LAUNCH_ARGUMENTS}
    for name, value in given.items():
        if name not in values:
            raise unknown_name_error(name, value, values)
        values[name] = value
    for argument in LAUNCH_ARGUMENTS:
        if argument.choices and values[argument.name] not in argument.choices:
            raise ParameterError(argument.name, values[argument.name],
                                 'must be one of ' + ', '.join(map(repr, argument.choices)))
    values['namespace'] = normalised_namespace(values['namespace'])
    return values


def normalised_namespace(namespace: str) -> str:
    """Return a namespace as the launch and the xacro use it: no leading or trailing ``/``.

    Parameters
    ----------
    namespace : str
        A namespace as a user spells it: ``left``, ``/left``, ``/left/``, ``robot/left``;
        '' or ``/`` for none.

    Returns
    -------
    str
        ``left``, ``robot/left``, or '' for the root namespace: the spelling that a
        node's ``namespace`` and the xacro's ``hardware_namespace`` both take (the
        xacro strips the slashes the same way).

    Raises
    ------
    ParameterError
        If it is not a valid ROS namespace (rclpy's rule: tokens of letters, digits
        and underscores, none starting with a digit, single slashes between them).
    """
    stripped = namespace.strip('/')
    if stripped:
        try:
            validate_namespace('/' + stripped)
        except InvalidNamespaceException as exc:
            reason = str(exc).splitlines()[0].removeprefix('Invalid namespace: ').rstrip(':')
            raise ParameterError('namespace', namespace,
                                 f'is not a valid ROS namespace: {reason}') from None
    return stripped


def launched_nodes(given: Mapping[str, str], config_dir: str | Path,
                   installed: Callable[[str], bool] = package_installed) -> list[NodeLaunch]:
    """Return the nodes the launch file starts for these argument values.

    Parameters
    ----------
    given, config_dir, installed
        As for :func:`launch_plan`.

    Returns
    -------
    list of NodeLaunch
        ``launch_plan(given, config_dir, installed).nodes``.
    """
    return launch_plan(given, config_dir, installed).nodes


def launch_plan(given: Mapping[str, str], config_dir: str | Path,
                installed: Callable[[str], bool] = package_installed) -> LaunchPlan:
    """Return what the launch file does for these argument values.

    Parameters
    ----------
    given : Mapping[str, str]
        Launch argument values (missing ones take their defaults).
    config_dir : str or Path
        The package's installed ``share/airmotor_sim/config`` (its ``urdf/`` is beside).
    installed : callable, optional
        Whether a package is installed (default: the ament index says so).

    Returns
    -------
    LaunchPlan
        motor_node (``air_motor``; motor_lifecycle_node with ``lifecycle:=true``) and
        speed_controller in ``namespace``, then the recorder with ``record:=true`` and
        live_view with ``live_view:=true``; robot_state_publisher with ``description:=true``
        where it is installed (a note where not); with ``ros2_control:=true``
        robot_state_publisher, ros2_control_node and the controller spawners, the motor
        and the controller in ``namespace`` or :data:`HARDWARE_NAMESPACE`.

    Raises
    ------
    ParameterError
        For a bad argument value (see :func:`launch_values`, :func:`motor_parameters`,
        :func:`own_parameters`, :func:`live_view_port`, :func:`sim_time_parameters`), or ``ros2_control:=true`` where a package it
        needs is not installed.
    """
    values = launch_values(given)
    config_dir = Path(config_dir)
    factor = values['real_time_factor']
    motor_sim, controller_sim = sim_time_parameters(factor)
    motor_files = (motor_parameters(values['vanes'], config_dir)
                   + sensor_parameters(values['sensors'], config_dir)
                   + own_parameters(values['params_file']))
    port = live_view_port(values['live_view_port'])
    ros2_control = values['ros2_control'] == 'true'
    namespace = values['namespace'] or (HARDWARE_NAMESPACE if ros2_control else '')
    nodes = [
        NodeLaunch(MOTOR_EXECUTABLES[values['lifecycle']], MOTOR_NODE,
                   motor_files + [motor_sim], namespace=namespace),
        NodeLaunch('speed_controller', 'speed_controller',
                   [str(config_dir / CONTROLLER_FILE), controller_sim], namespace=namespace),
    ]
    if values['record'] == 'true':
        nodes.append(NodeLaunch('record', RECORDER_NODE, namespace=namespace,
                                arguments=recorder_arguments(values['bag'], factor)))
    if values['live_view'] == 'true':
        nodes.append(NodeLaunch('live_view', LIVE_VIEW_NODE, [{'port': port}],
                                namespace=namespace))
    notes = []
    if ros2_control:
        missing = [name for name in (ROBOT_STATE_PUBLISHER, *ROS2_CONTROL_PACKAGES)
                   if not installed(name)]
        if missing:
            raise ParameterError('ros2_control', 'true',
                                 'needs the packages ' + ', '.join(missing) + ' (not installed)')
        nodes += ros2_control_nodes(
            robot_description(config_dir, description_params(motor_files), namespace),
            config_dir)
    elif values['description'] == 'true':
        if installed(ROBOT_STATE_PUBLISHER):
            nodes.append(robot_state_publisher(
                robot_description(config_dir, description_params(motor_files), namespace),
                namespace))
        else:
            notes.append(f'description:=true: {ROBOT_STATE_PUBLISHER} is not installed, so '
                         'it is not started')
    return LaunchPlan(nodes, notes)


def robot_description(config_dir: str | Path, motor_file: str, hardware_namespace: str,
                      mock_hardware: bool = False) -> str:
    """Return urdf/airmotor.urdf.xacro processed by xacro, as URDF text.

    Parameters
    ----------
    config_dir : str or Path
        The package's installed ``share/airmotor_sim/config``.
    motor_file : str
        The motor's params file (joint name, inertia, initial state).
    hardware_namespace : str
        Namespace of motor_node and speed_controller ('' for none; any spelling of
        :func:`normalised_namespace`): the topics of the JointStateTopicSystem plugin.
    mock_hardware : bool
        mock_components/GenericSystem instead of the plugin.

    Returns
    -------
    str
        The URDF.
    """
    import xacro  # ros-jazzy-xacro on a ROS machine, the PyPI package here

    config_dir = Path(config_dir)
    document = xacro.process_file(
        str(config_dir.parent / 'urdf' / DESCRIPTION_FILE),
        mappings={'motor_params': str(motor_file),
                  'controller_params': str(config_dir / CONTROLLER_FILE),
                  'hardware_namespace': hardware_namespace,
                  'mock_hardware': str(mock_hardware).lower()})
    return document.toxml()


def robot_state_publisher(description: str, namespace: str = '') -> NodeLaunch:
    """Return robot_state_publisher with the description (reads ``joint_states``)."""
    return NodeLaunch(ROBOT_STATE_PUBLISHER, ROBOT_STATE_PUBLISHER,
                      [{'robot_description': description}], package=ROBOT_STATE_PUBLISHER,
                      namespace=namespace)


def ros2_control_nodes(description: str, config_dir: str | Path) -> list[NodeLaunch]:
    """Return ros2_control's side of ``ros2_control:=true``, in the root namespace.

    robot_state_publisher (publishes /robot_description, reads joint_state_broadcaster's
    /joint_states), ros2_control_node with ros2_controllers.yaml (the description from
    /robot_description, as Jazzy's controller_manager takes it) and one spawner per
    controller.

    Parameters
    ----------
    description : str
        The URDF (:func:`robot_description`).
    config_dir : str or Path
        The package's installed ``share/airmotor_sim/config``.

    Returns
    -------
    list of NodeLaunch
        The nodes.
    """
    manager = '/' + CONTROLLER_MANAGER
    return [
        robot_state_publisher(description),
        NodeLaunch('ros2_control_node', CONTROLLER_MANAGER,
                   [str(Path(config_dir) / ROS2_CONTROLLERS_FILE)], package=CONTROLLER_MANAGER,
                   remappings=[('~/robot_description', '/robot_description')]),
        NodeLaunch('spawner', '', arguments=[*ACTIVE_CONTROLLERS, '--controller-manager', manager],
                   package=CONTROLLER_MANAGER),
        NodeLaunch('spawner', '', arguments=[*INACTIVE_CONTROLLERS, '--inactive',
                                             '--controller-manager', manager],
                   package=CONTROLLER_MANAGER),
    ]


def motor_parameters(vanes: str, config_dir: str | Path) -> list[str | dict[str, int]]:
    """Return the ``parameters`` of motor_node for the launch argument ``vanes``.

    Parameters
    ----------
    vanes : str
        The launch argument: 4, 5, 8 or 16 select the paper's parameter file for that
        motor; any other valid N takes ``motor.yaml`` and sets ``vanes`` to N (``vanes``
        is read-only at run time, so it is set at start).
    config_dir : str or Path
        The package's installed ``share/airmotor_sim/config``.

    Returns
    -------
    list
        A params file path, then a ``{'vanes': N}`` override if there is no file for N.

    Raises
    ------
    ParameterError
        If ``vanes`` is not an integer in the range of the ``vanes`` parameter.
    """
    count = MotorNodeParameters.SPECS['vanes'].check(parse_value(vanes))
    config_dir = Path(config_dir)
    if count in VANE_FILES:
        return [str(config_dir / VANE_FILES[count])]
    return [str(config_dir / DEFAULT_MOTOR_FILE), {'vanes': count}]


def sensor_parameters(profile: str, config_dir: str | Path) -> list[str]:
    """Return the params files of the launch argument ``sensors`` (a choice of SENSOR_FILES)."""
    name = SENSOR_FILES[profile]
    return [] if name is None else [str(Path(config_dir) / name)]


def own_parameters(params_file: str) -> list[str]:
    """Return the params files of the launch argument ``params_file``, checked.

    Parameters
    ----------
    params_file : str
        A params file for motor_node ('' for none), in either layout of
        :func:`~airmotor_sim.config_schema.read_params_file`.

    Returns
    -------
    list of str
        The file's absolute path, or nothing.

    Raises
    ------
    ParameterError
        If the file cannot be read, is not a params file, or names a parameter that
        motor_node does not have (its values are the node's to check).
    """
    if not params_file:
        return []
    path = Path(params_file).expanduser().absolute()
    try:
        values = read_params_file(path, MOTOR_NODE)
    except ParameterError as exc:
        raise ParameterError('params_file', params_file, exc.rule) from None
    try:
        MotorNodeParameters.check_names(values)
    except ParameterError as error:
        raise ParameterError('params_file', params_file, f'holds {error}') from None
    return [str(path)]


def description_params(motor_parameters: list[str | dict[str, Any]]) -> str:
    """Return a params file of the motor's parameters for the xacro's ``motor_params``.

    Parameters
    ----------
    motor_parameters : list
        motor_node's params files and overrides, in order (later ones win).

    Returns
    -------
    str
        The only file if there is one; else a file (in the temporary directory, as
        launch_ros writes its parameter files) with the values of all of them merged.
    """
    files = [entry for entry in motor_parameters if isinstance(entry, str)]
    if len(files) == 1:
        return files[0]
    merged: dict[str, Any] = {}
    for entry in motor_parameters:
        merged.update(read_params_file(entry, MOTOR_NODE) if isinstance(entry, str) else entry)
    with tempfile.NamedTemporaryFile('w', prefix='airmotor_description_', suffix='.yaml',
                                     delete=False) as file:
        yaml.safe_dump({'/**': {'ros__parameters': merged}}, file)
    return file.name


def live_view_port(port: str) -> int:
    """Return the launch argument ``live_view_port`` as live_view's ``port``.

    Raises
    ------
    ParameterError
        If it breaks the rule of live_view's ``port``.
    """
    try:
        return LIVE_VIEW_SPECS['port'].check(parse_value(port))
    except ParameterError as exc:
        raise ParameterError('live_view_port', port, exc.rule) from None


def recorder_arguments(bag: str, real_time_factor: str = '') -> list[str]:
    """Return the command line of ``record`` for the launch arguments.

    Parameters
    ----------
    bag : str
        The bag directory ('' = the recorder's default name).
    real_time_factor : str
        The launch argument ('' = node clock); any factor records on simulated time.

    Returns
    -------
    list of str
        The recorder's own arguments.
    """
    return (['-o', bag] if bag else []) + (['--use-sim-time'] if real_time_factor else [])


def sim_time_parameters(real_time_factor: str) -> tuple[dict, dict]:
    """Return the parameter overrides of the motor and the controller for simulated time.

    Parameters
    ----------
    real_time_factor : str
        The launch argument: '' keeps the node clock (no overrides); a factor (0 = as
        fast as possible) runs the motor on its simulated clock, published on
        ``/clock``, and the controller on ``/clock``.

    Returns
    -------
    tuple of dict
        Overrides of motor_node, then of speed_controller.

    Raises
    ------
    ParameterError
        If the factor breaks the rule of ``real_time_factor``.
    """
    if not real_time_factor:
        return {}, {}
    factor = MotorNodeParameters.SPECS['real_time_factor'].check(
        parse_value(real_time_factor))
    return {'publish_clock': True, 'real_time_factor': factor}, {'use_sim_time': True}
