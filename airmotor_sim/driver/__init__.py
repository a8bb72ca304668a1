"""The real-time motor runtime without ROS: a pipeline of stages, node settings, pacing,
diagnostics report, warm-up.

``motor_node`` is a thin shell around :class:`~airmotor_sim.driver.runtime.MotorRuntime`;
everything that decides what the motor does between two messages lives here and is
tested without DDS. The runtime composes the stages: ``command`` (inputs to the valve
command), ``plant`` (model, integrator, state), ``measurement`` (sensor models of
``sensors`` and output faults) and ``loop_clock`` (tick timing); ``faults`` says what
every fault does and which stage applies it, ``events`` carries what the node logs.
``node_config`` is the node's own parameter table, ``motor_parameters`` the node's
whole parameter set (the model's table and its own, and the rule between them).

May import: :mod:`airmotor_sim.physics`, :mod:`airmotor_sim.config_schema`,
:mod:`airmotor_sim.interfaces`. Never rclpy.
"""
