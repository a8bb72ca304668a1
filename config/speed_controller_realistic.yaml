# The speed controller tuned for the realistic motor (config/motor_realistic.yaml) as real
# sensors see it (config/sensors_realistic.yaml): a gentle PI with a little derivative, a
# feedforward of the reference (the opening the motor needs at that speed, with the
# valve's overlap) and a rate-limited reference, found with
#   python -m airmotor_sim benchmark-controller --controller THIS_FILE
# where it meets the targets (within 2 % in 0.3 s, at most 10 % overshoot) on every speed
# step, with these sensor models and with ideal ones; docs/sensors.md has the figures
# and what each part is for. Not for the paper's motor (config/motor.yaml, valves
# without overlap): there the dead-band compensation makes the rotor reverse by 4-7
# rad/s when it stops; use config/speed_controller.yaml there.
# Use: ros2 run airmotor_sim speed_controller --ros-args --params-file THIS_FILE
/**:
  ros__parameters:
    kp: 3.0e-06  # proportional gain [m/(rad/s)]
    ki: 0.0006  # integral gain [m/rad]
    kd: 5.0e-08  # derivative gain on the filtered measured acceleration [m s^2/rad]
    derivative_filter_time: 0.001  # time constant of the derivative filter [s]
    output_limit: 0.005  # largest valve opening |u| commanded [m]
    feedforward_gain: 1.7e-05  # valve opening per rad/s of the reference (less than the 1/37 mm per rad/s the motor needs at a steady speed: the integral supplies the rest, and more overshoots the steps) [m/(rad/s)]
    dead_band_compensation: 0.000125  # opening added in the reference's direction: the realistic valve's 0.1 mm overlap and the breakaway; none for a position loop's setpoints [m]
    dead_band_compensation_speed: 0.1  # below this |reference| the compensation falls linearly to 0 [rad/s]
    setpoint_rate_limit: 300.0  # the reference follows a setpoint change at most this fast [rad/s^2]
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
