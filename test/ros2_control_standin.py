"""A stand-in for ros2_control (not installable here): controller_manager at 100 Hz with
``joint_state_topic_hardware_interface/JointStateTopicSystem`` and forward command
controllers, as one process.

What it does is what the plugin does (ros-controls/topic_based_hardware_interfaces,
joint_state_topic_hardware_interface.cpp), cycle by cycle:

- read(): the latest sensor_msgs/JointState from ``joint_states_topic`` (SensorDataQoS:
  best effort, keep last 5); each finite entry of a joint it knows sets that state
  interface; state interfaces start at NaN;
- the forward command controllers: ``<interface>_controller/commands``
  (std_msgs/Float64MultiArray, one value per joint) sets that command interface;
  command interfaces start at NaN, an unclaimed one stays NaN;
- write(): unless sum |state - command| over the declared command interfaces is <=
  ``trigger_joint_command_threshold`` (:func:`plugin_publishes`), a JointState on
  ``joint_commands_topic`` (reliable, keep last 1): ``name`` the joint, stamped with
  now(), only the arrays of the declared command interfaces filled.

Run: ``python -P ros2_control_standin.py --ros-args -p joint:=rotor_joint
-p command_interfaces:="['velocity', 'position']" -p trigger_joint_command_threshold:=0.001``.
"""

from __future__ import annotations

import math
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from airmotor_sim.control.joint_command import (
    JointValues,
    command_difference,
    joint_entry,
    plugin_publishes,
)
from airmotor_sim.ros.support import stop_on_signals

#: The controller_manager's update_rate, Hz.
UPDATE_RATE = 100.0
#: rclcpp::QoS(1): reliable, volatile, keep last 1.
COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
INTERFACES = ('position', 'velocity', 'effort')


class Ros2ControlStandIn(Node):
    """controller_manager + JointStateTopicSystem + forward command controllers, one joint."""

    def __init__(self) -> None:
        super().__init__('controller_manager')
        self.joint = self.declare_parameter('joint', 'rotor_joint').value
        self.declared = tuple(self.declare_parameter(
            'command_interfaces', ['velocity', 'position']).value)
        self.threshold = self.declare_parameter('trigger_joint_command_threshold', 1e-5).value
        commands_topic = self.declare_parameter('joint_commands_topic', '/joint_commands').value
        states_topic = self.declare_parameter('joint_states_topic', '/joint_states').value
        self.state = {name: math.nan for name in INTERFACES}
        self.command = {name: math.nan for name in self.declared}
        self._latest: JointState | None = None
        self._publisher = self.create_publisher(JointState, commands_topic, COMMAND_QOS)
        self.create_subscription(JointState, states_topic, self._on_state,
                                 qos_profile_sensor_data)
        for interface in self.declared:
            self.create_subscription(
                Float64MultiArray, f'{interface}_controller/commands',
                lambda message, interface=interface: self._on_controller(interface, message),
                10)
        self.create_timer(1.0 / UPDATE_RATE, self._update)

    def _on_state(self, message: JointState) -> None:
        self._latest = message

    def _on_controller(self, interface: str, message: Float64MultiArray) -> None:
        if len(message.data) == 1:
            self.command[interface] = float(message.data[0])

    def _update(self) -> None:
        # read()
        entry = None if self._latest is None else joint_entry(self._latest, self.joint)
        if entry is not None:
            for name in INTERFACES:
                value = getattr(entry, name)
                if value is not None and math.isfinite(value):
                    self.state[name] = value
        # write()
        command = JointValues(**self.command)
        if not plugin_publishes(command_difference(command, JointValues(**self.state)),
                                self.threshold):
            return
        message = JointState(name=[self.joint])
        message.header.stamp = self.get_clock().now().to_msg()
        for name in self.declared:
            getattr(message, name).append(self.command[name])
        self._publisher.publish(message)


def main() -> int:
    """Spin the stand-in until SIGINT or SIGTERM."""
    with stop_on_signals() as stop:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
        node = Ros2ControlStandIn()
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.1)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
