# PID speed controller of the air motor (airmotor_sim speed_controller node).
# One set for the paper's motor (config/motor.yaml, N = 4, 8 and 16 without retuning)
# and for the realistic motor (config/motor_realistic.yaml) as real sensors see it
# (config/sensors_realistic.yaml): a gentle PI with a little derivative, a feedforward
# of a rate-limited reference with a compensation of the valve's overlap, and stop rules
# for the integral. It meets the targets (within 2 % in 0.3 s, at most 10 % overshoot)
# on README.md's scenario and on every step of
#   python -m airmotor_sim benchmark-controller
# with these sensor models and with ideal ones; README.md ("The speed controller") and
# docs/sensors.md ("What the controller needed") say what each part is for.
# The controller output u (m) drives valve_a = u, valve_b = -u.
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
    setpoint_rate_limit: 300.0  # the reference follows a setpoint change at most this fast; 0 = at once [rad/s^2]
    stop_rest_speed: 0.5  # after a stop (setpoint 0) the integral may not drive against the motion until the measured speed falls to this (then it is cleared); at reference 0 it is held while |speed| <= this [rad/s]
    control_rate: 200.0  # control loop and valve command rate [Hz]
    initial_setpoint: 0.0  # speed setpoint at start-up, until speed_setpoint or joint_commands sends one; read-only (the setpoint in force: topic ~/setpoint_in_force) [rad/s]
    feedback_timeout: 0.2  # no joint_states for this long: valves closed, integral held [s]
    joint_name: "rotor_joint"  # joint whose velocity is controlled
    lockstep: false  # one command per new joint_states stamp instead of the timer, for motor_node's lockstep (read-only; docs/sim_time.md)
    # joint_commands (sensor_msgs/JointState, from ros2_control's JointStateTopicSystem; README "Using it with ros2_control"):
    position_gain: 5.0  # position loop: speed setpoint per position error [1/s]
    max_position_speed: 20.0  # position loop: largest |speed setpoint| [rad/s]
    position_tolerance: 0.01  # position loop: speed setpoint 0 within this of the position setpoint [rad]
    joint_command_timeout: 0.2  # no joint_commands for this long while the joint is off its command: command lost, motor stopped; 0 disables [s]
    trigger_joint_command_threshold: 0.001  # the plugin's threshold, as in urdf/airmotor.urdf.xacro (which reads it from here); -1 = the plugin always sends
