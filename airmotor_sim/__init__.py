"""Simulation of an N-vane air motor (Luo, Wang et al., WCE 2008) for ROS 2 Jazzy.

The physics core (``params``, ``geometry``, ``fourier``, ``flow``, ``friction``,
``model``, ``integrators``, ``simulate``, ``compare``) imports no ROS module; the nodes
translate between ROS topics and this core.
"""

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.physics.model import AirMotorModel, MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

__all__ = ['AirMotorModel', 'MotorParams', 'MotorState', 'ParameterError', 'ValveCommand']
