"""Control without ROS: the discrete PID and the speed loop of ``speed_controller``.

May import: :mod:`airmotor_sim.config_schema` and the standard library. Never rclpy, nor
the physics (a controller sees only measurements).
"""
