"""Choices of ``launch/airmotor.launch.py`` that need no ``launch`` package (testable here)."""

from __future__ import annotations

from pathlib import Path

from airmotor_sim.node_config import NODE_SPECS
from airmotor_sim.params import PARAM_SPECS, parse_value

#: Parameter files of the paper's motors by number of vanes (in the package's config/).
VANE_FILES = {4: 'motor_n4.yaml', 5: 'motor_n5.yaml', 8: 'motor.yaml', 16: 'motor_n16.yaml'}
#: Parameters of the default motor, the base for any other number of vanes.
DEFAULT_MOTOR_FILE = 'motor.yaml'
CONTROLLER_FILE = 'speed_controller.yaml'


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
