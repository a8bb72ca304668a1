"""A motor state (:class:`~airmotor_sim.driver.runtime.Sample`) on motor_node's topics.

One set of topics is the measured state (``joint_states``, ``chamber_{a,b}/pressure`` and,
with the energy model, ``chamber_{a,b}/temperature``); another, with a sensor model on,
the true state (``ground_truth/...``). Every message is written into a serialized
template (:mod:`airmotor_sim.ros.serialized`): converting Python messages was about 40 %
of the publish path.
"""

from __future__ import annotations

from typing import Callable

from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from sensor_msgs.msg import FluidPressure, JointState, Temperature

from airmotor_sim.driver.runtime import Sample
from airmotor_sim.ros.serialized import SerializedTemplate

#: The stamp fields of every template.
_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')


class SampleTopics:
    """The publishers of one set of state topics, and the templates they publish.

    Parameters
    ----------
    create : callable
        ``create(message_type, topic, qos)`` creates a publisher (the node's
        ``create_publisher``, or a managed node's lifecycle one).
    qos : QoSProfile
        Of every topic.
    joint_name : str
        The joint in the JointState.
    joint_states, pressure_a, pressure_b : str
        The topics of the joint state and the two chamber pressures.
    temperatures : tuple of two str, optional
        The topics of the two chamber temperatures (none if not given).
    """

    def __init__(self, create: Callable[[type, str, QoSProfile], Publisher], qos: QoSProfile,
                 joint_name: str, joint_states: str, pressure_a: str, pressure_b: str,
                 temperatures: tuple[str, str] | None = None) -> None:
        self.joint_states = create(JointState, joint_states, qos)
        self._pressures = (create(FluidPressure, pressure_a, qos),
                           create(FluidPressure, pressure_b, qos))
        self._temperatures = (None if temperatures is None else
                              tuple(create(Temperature, topic, qos) for topic in temperatures))
        self._joint_template = SerializedTemplate(
            JointState(name=[joint_name], position=[0.0], velocity=[0.0], effort=[0.0]),
            (*_STAMP, 'position[0]', 'velocity[0]', 'effort[0]'))
        self._pressure_template = SerializedTemplate(FluidPressure(),
                                                     (*_STAMP, 'fluid_pressure', 'variance'))
        self._temperature_template = SerializedTemplate(Temperature(), (*_STAMP, 'temperature'))

    @property
    def publishers(self) -> tuple[Publisher, ...]:
        """Every publisher of the set."""
        return (self.joint_states, *self._pressures, *(self._temperatures or ()))

    def publish(self, sample: Sample, pressure_variance: float) -> None:
        """Publish ``sample`` on every topic of the set.

        Parameters
        ----------
        sample : Sample
            The state and its stamp.
        pressure_variance : float
            The variance of the pressure readings in Pa^2 (0: unknown or exact).
        """
        sec, nanosec = divmod(sample.stamp_ns, 1_000_000_000)
        self.joint_states.publish(self._joint_template.pack(
            sec, nanosec, sample.position, sample.velocity, sample.effort))
        pressure = self._pressure_template
        self._pressures[0].publish(pressure.pack(sec, nanosec, sample.pressure_a,
                                                 pressure_variance))
        self._pressures[1].publish(pressure.pack(sec, nanosec, sample.pressure_b,
                                                 pressure_variance))
        if self._temperatures is not None:
            temperature = self._temperature_template
            self._temperatures[0].publish(
                temperature.pack(sec, nanosec, sample.temperature_a - 273.15))
            self._temperatures[1].publish(
                temperature.pack(sec, nanosec, sample.temperature_b - 273.15))
