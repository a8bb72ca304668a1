"""Everything ``launch/airmotor.launch.py`` decides, without the ``launch`` package.

The launch file declares :data:`LAUNCH_ARGUMENTS` and starts the nodes
:func:`launched_nodes` returns; it holds no choice of its own, so this module (testable
where ``launch`` is not installed) and the tests that run the launch file where it is
installed read their expectations from the same place.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from airmotor_sim.config_schema import ParameterError, parse_value, unknown_name_error
from airmotor_sim.driver.node_config import NODE_SPECS
from airmotor_sim.physics.params import PARAM_SPECS

#: Parameter files of the paper's motors by number of vanes (in the package's config/).
VANE_FILES = {4: 'motor_n4.yaml', 5: 'motor_n5.yaml', 8: 'motor.yaml', 16: 'motor_n16.yaml'}
#: Parameters of the default motor, the base for any other number of vanes.
DEFAULT_MOTOR_FILE = 'motor.yaml'
CONTROLLER_FILE = 'speed_controller.yaml'
#: The package whose executables the launch file starts.
PACKAGE = 'airmotor_sim'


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
)


@dataclass(frozen=True)
class NodeLaunch:
    """One node the launch file starts, as ``launch_ros.actions.Node`` takes it.

    Attributes
    ----------
    executable, name : str
        The package's console script and the node name.
    parameters : list
        Params files and ``{name: value}`` overrides, in order.
    arguments : list of str
        The executable's own command-line arguments.
    """

    executable: str
    name: str
    parameters: list = field(default_factory=list)
    arguments: list[str] = field(default_factory=list)


def launch_values(given: Mapping[str, str]) -> dict[str, str]:
    """Return every launch argument's value: ``given`` over the defaults.

    Parameters
    ----------
    given : Mapping[str, str]
        Values as ``name:=value`` gives them.

    Returns
    -------
    dict of str to str
        A value for each of :data:`LAUNCH_ARGUMENTS`.

    Raises
    ------
    ParameterError
        For a name that is not an argument or a value outside an argument's choices.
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
    return values


def launched_nodes(given: Mapping[str, str], config_dir: str | Path) -> list[NodeLaunch]:
    """Return the nodes the launch file starts for these argument values.

    Parameters
    ----------
    given : Mapping[str, str]
        Launch argument values (missing ones take their defaults).
    config_dir : str or Path
        The package's installed ``share/airmotor_sim/config``.

    Returns
    -------
    list of NodeLaunch
        motor_node (``air_motor``) and speed_controller, then the recorder with
        ``record:=true``.

    Raises
    ------
    ParameterError
        For a bad argument value (see :func:`launch_values`, :func:`motor_parameters`,
        :func:`sim_time_parameters`).
    """
    values = launch_values(given)
    config_dir = Path(config_dir)
    factor = values['real_time_factor']
    motor_sim, controller_sim = sim_time_parameters(factor)
    nodes = [
        NodeLaunch('motor_node', 'air_motor',
                   motor_parameters(values['vanes'], config_dir) + [motor_sim]),
        NodeLaunch('speed_controller', 'speed_controller',
                   [str(config_dir / CONTROLLER_FILE), controller_sim]),
    ]
    if values['record'] == 'true':
        nodes.append(NodeLaunch('record', 'airmotor_recorder',
                                arguments=recorder_arguments(values['bag'], factor)))
    return nodes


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
    count = PARAM_SPECS['vanes'].check(parse_value(vanes))
    config_dir = Path(config_dir)
    if count in VANE_FILES:
        return [str(config_dir / VANE_FILES[count])]
    return [str(config_dir / DEFAULT_MOTOR_FILE), {'vanes': count}]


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
    factor = NODE_SPECS['real_time_factor'].check(parse_value(real_time_factor))
    return {'publish_clock': True, 'real_time_factor': factor}, {'use_sim_time': True}
