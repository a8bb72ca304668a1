"""Simulation of an N-vane air motor (Luo, Wang et al., WCE 2008) for ROS 2 Jazzy.

The functional core (``physics``, ``control``, ``driver``, ``recording``, ``offline``,
``evaluation``, ``characteristics``) imports no rclpy; the nodes in ``ros`` translate
between ROS topics and this core (the layers: test/test_layering.py).
:func:`shipped_config` finds the parameter files the package installs, for every part
that defaults to one.
"""

from pathlib import Path

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.physics.model import AirMotorModel, MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

__all__ = ['AirMotorModel', 'MotorParams', 'MotorState', 'ParameterError', 'ValveCommand',
           'shipped_config']


def shipped_config(name: str) -> Path:
    """Return an installed parameter file of the package (``share/airmotor_sim/config``).

    Parameters
    ----------
    name : str
        File name under config/, e.g. ``'motor.yaml'``.

    Returns
    -------
    Path
        Where ``ros2 pkg prefix airmotor_sim`` finds it.

    Raises
    ------
    LookupError
        If the package is not installed and sourced (ament's PackageNotFoundError).
    """
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('airmotor_sim')) / 'config' / name
