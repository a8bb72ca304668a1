"""Simulation of an N-vane air motor (Luo, Wang et al., WCE 2008) for ROS 2 Jazzy.

The functional core (``physics``, ``control``, ``driver``, ``recording``, ``offline``,
``evaluation``, ``characteristics``) imports no rclpy; the nodes in ``ros`` translate
between ROS topics and this core (the layers: test/test_layering.py).
"""

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.physics.model import AirMotorModel, MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

__all__ = ['AirMotorModel', 'MotorParams', 'MotorState', 'ParameterError', 'ValveCommand']

