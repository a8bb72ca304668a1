# Default motor: the 8-vane motor of Section IV of Luo, Wang et al. (WCE 2008).
# Parameters of the air motor model (airmotor_sim). SI units, absolute pressures.
# Use: ros2 run airmotor_sim motor_node --ros-args --params-file THIS_FILE
#      python -m airmotor_sim simulate --params THIS_FILE ...
# initial_pressure_a / initial_pressure_b: 0 (the default) = start at exhaust_pressure.
/**:
  ros__parameters:
    vanes: 8  # number of vanes N
    body_radius: 0.0365  # radius B of the motor body (stator bore) [m]
    eccentricity: 0.004  # eccentricity e between rotor and body centres [m]
    rotor_radius: 0.0325  # rotor radius r [m]
    vane_length: 0.0445  # active vane length L along the axis [m]
    sealing_angle: 0.5235987755982988  # sealing angle alpha of the isolating region [rad]
    inertia: 0.000877  # rotor and load inertia J [kg m^2]
    stiction_torque: 0.5  # stiction torque M_c (breakaway level) [N m]
    coulomb_ratio: 0.8  # sliding (Coulomb) friction as a fraction of M_c, the paper's partial_c
    viscous_friction: 0.09  # viscous friction coefficient M_f [N m s/rad]
    supply_pressure: 600000.0  # absolute supply pressure P_s [Pa]
    exhaust_pressure: 101325.0  # absolute exhaust pressure P_e [Pa]
    supply_temperature: 293.0  # supply temperature T_s [K]
    heat_capacity_ratio: 1.4  # ratio of specific heats k
    gas_constant: 287.0  # specific gas constant R [J/(kg K)]
    discharge_coefficient: 0.8  # valve discharge coefficient C_d
    flow_constant: 0.0404  # orifice flow constant C_0 [s K^0.5/m]
    critical_pressure_ratio: 0.528  # critical pressure ratio C_r
    port_width_a: 0.003  # effective port width A_a of valve A [m]
    port_width_b: 0.003  # effective port width A_b of valve B [m]
    max_spool_displacement: 0.005  # largest |X| of a valve spool; commands beyond it are clamped [m]
    vane_transition: "paper"  # pressures at a vane passage: 'paper' keeps both continuous (the paper), 'conservative' moves the passing cell's gas and conserves mass and energy
    volume_model: "exact"  # chamber volumes: 'exact' is the piecewise (3.5)-(3.11) with vane passages, 'fourier' the continuous series (5.1)-(5.4) of Section V, 'cells' every cell between two vanes its own control volume (docs/model.md)
    fourier_harmonics: 10  # number of harmonics kept in the series when volume_model is 'fourier'
    initial_angle: 0.0  # rotor angle phi at start and after reset [rad]
    initial_velocity: 0.0  # rotor speed at start and after reset [rad/s]
    initial_pressure_a: 0.0  # absolute chamber A pressure at start and after reset; 0 = exhaust_pressure [Pa]
    initial_pressure_b: 0.0  # absolute chamber B pressure at start and after reset; 0 = exhaust_pressure [Pa]
    # motor_node's own parameters (the offline simulator ignores them):
    physics_rate: 1000.0  # physics periods per second: inputs act from the period they arrive in [Hz]
    publish_rate: 100.0  # rate of joint_states and chamber pressures, at most physics_rate [Hz]
    max_step: 0.001  # largest RK4 integration step [s]
    command_timeout: 0.5  # both valves close when no valve command came for this long; 0 disables [s]
    joint_name: "rotor_joint"  # name of the rotor joint in joint_states (read-only)
    publish_clock: false  # run on a simulated clock published on /clock; every stamp uses it (read-only; docs/sim_time.md)
    real_time_factor: 1.0  # simulated s per wall-clock s with publish_clock; 0 = as fast as possible [1]
    lockstep: false  # with publish_clock: advance one publish period only after both valve commands answered the last joint_states (read-only)
    lockstep_timeout: 1.0  # wall time to wait for that answer before carrying on with the last command [s]
    physics_priority: 0  # SCHED_FIFO priority 1-99 of the physics thread (needs CAP_SYS_NICE or an rtprio limit); 0 = normal scheduling (read-only)
    batch_ticks: true  # tick once per publication, the periods since the last in one call; false: a tick per physics period
    # Sensor models and faults (docs/sensors.md); every sensor model is off by default:
    encoder_counts_per_rev: 0  # encoder counts per revolution of the published position; velocity from the quantised positions; 0 = ideal (read-only)
    velocity_noise_std: 0.0  # std of the Gaussian noise on the published velocity (read-only) [rad/s]
    pressure_noise_std: 0.0  # std of the Gaussian noise on the published pressures, their variance squared (read-only) [Pa]
    pressure_sensor_bandwidth: 0.0  # first-order lag of the pressure sensors; 0 = ideal (read-only) [Hz]
    sensor_delay: 0.0  # age of every published measurement, stamped with the time it describes, at most 0.5 (read-only) [s]
    command_delay: 0.0  # dead time before a valve command acts, at most 0.5 (read-only) [s]
    noise_seed: 0  # seed of the sensor noise generator (read-only)
    fault_time_constant: 0.5  # supply_loss fault: time constant of the supply pressure falling to the exhaust pressure [s]
    fault_leak_conductance: 2.0e-09  # leak fault: conductance of the leak of chamber A to the exhaust [kg/(s Pa)]
