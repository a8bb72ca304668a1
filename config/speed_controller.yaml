# PID speed controller of the air motor (airmotor_sim speed_controller node).
# Tuned on the motor of config/motor.yaml (N = 8) and checked on N = 4 and 16 without
# retuning: see README.md ("The speed controller") and `make bench`.
# The controller output u (m) drives valve_a = u, valve_b = -u.
# Use: ros2 run airmotor_sim speed_controller --ros-args --params-file THIS_FILE
/**:
  ros__parameters:
    kp: 8.0e-06  # proportional gain [m/(rad/s)]
    ki: 0.0005  # integral gain [m/rad]
    kd: 1.0e-07  # derivative gain on the filtered measured acceleration [m s^2/rad]
    derivative_filter_time: 0.01  # time constant of the derivative filter [s]
    output_limit: 0.005  # largest valve opening |u| commanded [m]
    # Off here; config/speed_controller_realistic.yaml uses them (docs/sensors.md):
    feedforward_gain: 0.0  # valve opening per rad/s of the reference added to the PID output [m/(rad/s)]
    dead_band_compensation: 0.0  # opening added in the reference's direction (the valve's overlap, the breakaway) [m]
    dead_band_compensation_speed: 5.0  # below this |reference| the compensation falls linearly to 0 [rad/s]
    setpoint_rate_limit: 0.0  # the reference follows a setpoint change at most this fast; 0 = at once [rad/s^2]
    control_rate: 200.0  # control loop and valve command rate [Hz]
    setpoint: 0.0  # initial speed setpoint [rad/s]
    feedback_timeout: 0.2  # no joint_states for this long: valves closed, integral held [s]
    joint_name: "rotor_joint"  # joint whose velocity is controlled
    lockstep: false  # one command per new joint_states stamp instead of the timer, for motor_node's lockstep (read-only; docs/sim_time.md)
    # joint_commands (sensor_msgs/JointState, from ros2_control's JointStateTopicSystem; README "Using it with ros2_control"):
    position_gain: 5.0  # position loop: speed setpoint per position error [1/s]
    max_position_speed: 20.0  # position loop: largest |speed setpoint| [rad/s]
    position_tolerance: 0.01  # position loop: speed setpoint 0 within this of the position setpoint [rad]
    joint_command_timeout: 0.2  # no joint_commands for this long while the joint is off its command: command lost, motor stopped; 0 disables [s]
    trigger_joint_command_threshold: 0.001  # the plugin's threshold, as in urdf/airmotor.urdf.xacro (which reads it from here); -1 = the plugin always sends
