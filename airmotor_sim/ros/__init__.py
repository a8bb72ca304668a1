"""The ROS 2 shell: everything that imports rclpy. motor_node, speed_controller, the
bag recorder node, node support (parameters from specs, signals), launch configuration.

Nodes only translate between ROS messages and the cores below them.

May import: rclpy and ROS messages, and every sub-package except
:mod:`airmotor_sim.harness`.
"""
