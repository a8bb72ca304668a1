"""Evaluation of speed controllers: scenarios and their targets, the loops that run a
controller against the motor, the figures of a run, the controller benchmark.

Apart from :mod:`airmotor_sim.offline` (which runs the model with given inputs) because
an evaluation closes the loop: a controller reads the motor and commands it, and a run
is judged by its figures against targets. The same scenarios and figures judge a run
over DDS (:mod:`airmotor_sim.harness.dds_loop` returns its recording as a
:class:`~airmotor_sim.evaluation.runners.ClosedLoopResult`).

May import: :mod:`airmotor_sim.physics`, :mod:`airmotor_sim.control`,
:mod:`airmotor_sim.driver` (the runtime the driver loop closes around, as motor_node).
Never rclpy, rosbags or matplotlib.
"""
