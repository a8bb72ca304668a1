"""Simulation tools: the model run with given inputs, without ROS.

Simulate one run, batch and sweep many, compare the volume models, soak the model with
random commands, state its accuracy against a tight reference (and the offline
benchmarks' run), figures and tables. What builds on these lives apart:
:mod:`airmotor_sim.evaluation` closes a loop around the motor and judges it,
:mod:`airmotor_sim.characteristics` measures and calibrates catalogue figures; the
host's readings of the benchmarks are in :mod:`airmotor_sim.harness.host`.

May import: :mod:`airmotor_sim.physics`, :mod:`airmotor_sim.driver` (the node's
settings, for the soak and the node's integrator in the benchmarks' solvers),
matplotlib (figures only). Never rclpy or rosbags.
"""
