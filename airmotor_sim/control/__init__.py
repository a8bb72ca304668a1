"""Control without ROS: the discrete PID, the speed loop of ``speed_controller``, the
position loop cascaded on it and the reading of ros2_control's joint commands.

May import: :mod:`airmotor_sim.config_schema` and the standard library. Never rclpy, nor
the physics (a controller sees only measurements).
"""
