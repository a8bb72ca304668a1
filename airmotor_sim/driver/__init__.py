"""The real-time motor runtime without ROS: node settings, tick, watchdog, pacing,
diagnostics report.

``motor_node`` is a thin shell around :class:`~airmotor_sim.driver.runtime.MotorRuntime`;
everything that decides what the motor does between two messages lives here and is
tested without DDS.

May import: :mod:`airmotor_sim.physics`, :mod:`airmotor_sim.config_schema`,
:mod:`airmotor_sim.interfaces`. Never rclpy.
"""
