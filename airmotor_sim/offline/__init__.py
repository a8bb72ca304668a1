"""Offline work on the model: simulate, batch and sweep, compare volume models, the
closed loop without ROS, soak, catalogue characteristics and calibration to a datasheet,
figures, CSV tables, benchmark support.

May import: :mod:`airmotor_sim.physics`, :mod:`airmotor_sim.control`,
:mod:`airmotor_sim.driver` (the node's settings, for the soak and the params files the
calibration writes), matplotlib (figures only).
Never rclpy or rosbags.
"""
