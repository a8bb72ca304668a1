"""The ROS 2 shell: everything that imports rclpy.

The nodes, one per module: motor_node (and motor_lifecycle_node, its managed form),
speed_controller, the bag recorder (``record``) and live_view. motor_node's real-time
machinery has rooms of its own: its physics thread (physics_thread), the rclpy internals
of its input fast path (rclpy_fast_path), its state topics (sample_topics) and the
serialized templates they publish (serialized). Shared by the nodes: node support
(parameters from specs, signals, main loop: support), the QoS profiles (qos) and the
launch configuration (launch_config).

Nodes only translate between ROS messages and the cores below them.

May import: rclpy and ROS messages, and every sub-package except
:mod:`airmotor_sim.harness`.
"""
