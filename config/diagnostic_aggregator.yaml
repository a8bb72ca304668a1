# diagnostic_aggregator analyzers for air motors (airmotor_sim motor_node): one group per
# motor under "Air motors", so that motors in different namespaces stay apart in
# rqt_robot_monitor and on /diagnostics_agg.
# Use: ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file THIS_FILE
# Each motor_node publishes one status named "<node FQN>: simulated air motor", for
# example "/left/air_motor: simulated air motor". Written for the two motors of the
# README's example (-r __ns:=/left and -r __ns:=/right); for other motors copy an
# analyzer and change its path and prefix (the motor of a plain `ros2 run` is /air_motor).
# find_and_remove_prefix is spelt as the status name is published, slashes included:
# the aggregator matches it against the name as published, and before it strips it
# turns the "/" of both into spaces (docs/launch.md, "Several motors and
# diagnostic_aggregator"). The status is then shown as
# "/Aggregation/Air motors/Left motor/simulated air motor"; num_items: 1 turns the
# group to ERROR while its motor is missing.
analyzers:
  ros__parameters:
    path: Aggregation
    air_motors:
      type: diagnostic_aggregator/AnalyzerGroup
      path: Air motors
      analyzers:
        left:
          type: diagnostic_aggregator/GenericAnalyzer
          path: Left motor
          find_and_remove_prefix: ['/left/air_motor:']
          num_items: 1
        right:
          type: diagnostic_aggregator/GenericAnalyzer
          path: Right motor
          find_and_remove_prefix: ['/right/air_motor:']
          num_items: 1
