# The sensors and the valve driver of a typical motor test bench, for motor_node's sensor
# models (docs/sensors.md). A second params file beside a motor's:
#   ros2 run airmotor_sim motor_node --ros-args --params-file motor_realistic.yaml \
#     --params-file sensors_realistic.yaml
# The controller benchmark (python -m airmotor_sim benchmark-controller) uses it by default.
/**:
  ros__parameters:
    # A 1024-line incremental encoder, quadrature decoded: 4096 counts per revolution,
    # 1.5 mrad; over the 10 ms publish period a velocity resolution of 0.15 rad/s.
    encoder_counts_per_rev: 4096
    # Electrical noise on the velocity channel of the drive, a third of that resolution.
    velocity_noise_std: 0.05  # [rad/s]
    # A 0-10 bar piezoresistive transducer, 0.05 % of its span as noise.
    pressure_noise_std: 500.0  # [Pa]
    pressure_sensor_bandwidth: 200.0  # its anti-aliasing filter (first order) [Hz]
    # A fieldbus cycle of 1 ms each way and the drive's sample-and-hold.
    sensor_delay: 0.002  # [s]
    command_delay: 0.002  # [s]
    noise_seed: 1
