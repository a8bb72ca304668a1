# A motor calibrated to the datasheet config/datasheets/medium_0.5kW.yaml (medium vane motor, 0.5 kW at 3000 rpm) by
# python -m airmotor_sim calibrate, from the base config/motor_realistic.yaml.
# The model's figures at 6.3 bar gauge, valves at full opening (docs/characteristics.md):
#   figure                                       datasheet      model  residual
#   free_speed                                    6000 rpm   5953 rpm    -0.79%
#   max_power                                       0.5 kW  0.4991 kW    -0.17%
#   speed_at_max_power                            3000 rpm   3019 rpm    +0.65%
#   air_consumption_at_max_power                    12 l/s     12 l/s    -0.03%
#   max_power at 4 bar gauge (catalogue x0.51)    0.255 kW  0.2758 kW    +8.14%
#   free_speed at 4 bar gauge (catalogue x0.85)   5100 rpm   5353 rpm    +4.96%
# Changed from the base:
#   body_radius                 0.0365 -> 0.0182       m
#   eccentricity                 0.004 -> 0.001994     m
#   rotor_radius                0.0325 -> 0.0162       m
#   vane_length                 0.0445 -> 0.07191      m
#   inertia                   0.000877 -> 8.752e-05    kg m^2
#   stiction_torque                0.5 -> 0.469        N m
#   viscous_friction              0.01 -> 0.0004316    N m s/rad
#   sonic_conductance_a       2.75e-08 -> 4.069e-08    m^3/(s Pa)
#   sonic_conductance_b       2.75e-08 -> 4.069e-08    m^3/(s Pa)
#   internal_leakage           1.2e-09 -> 2.784e-09    kg/(s Pa)
#   external_leakage             1e-10 -> 2.32e-10     kg/(s Pa)
#   dead_volume_a                7e-06 -> 2.811e-06    m^3
#   dead_volume_b                7e-06 -> 2.811e-06    m^3
#   vane_friction                8e-06 -> 1.821e-07    N m s^2
#   stribeck_velocity              2.7 -> 5.416        rad/s
#   heat_transfer                  0.3 -> 0.2417       W/K
# What catalogue motors obey (docs/characteristics.md, "Plausible or refused"):
#   ok  L/D 1.98 (0.4 to 2)
#   ok  e/B 0.11 (0.05 to 0.15)
#   ok  M_f x free speed / stall torque 0.0989 (0 to 0.15)
#   ok  valve capacity / air at free speed 1.51 (1 to 4)
#   ok  dry friction / stall torque 0.172 (0 to 0.25)
#   ok  vane friction / its estimate 0.334 (0.333 to 3)
#   ok  internal leakage / its estimate 0.757 (0.296 to 4.63)
#   ok  max_power factor at 4 bar gauge - catalogue 0.0415 (-0.1 to 0.1)
#   ok  free_speed factor at 4 bar gauge - catalogue 0.0421 (-0.1 to 0.1)
# Use: ros2 run airmotor_sim motor_node --ros-args --params-file THIS_FILE
#      python -m airmotor_sim characteristics --params THIS_FILE --output DIR
/**:
  ros__parameters:
    vanes: 8  # number of vanes N
    body_radius: 0.018195308011164323  # radius B of the motor body (stator bore) [m]
    eccentricity: 0.0019940063573878715  # eccentricity e between rotor and body centres [m]
    rotor_radius: 0.01620130165377645  # rotor radius r [m]
    vane_length: 0.07191356313243961  # active vane length L along the axis [m]
    sealing_angle: 0.5235987755982988  # sealing angle alpha of the isolating region [rad]
    inertia: 8.75218681338663e-05  # rotor and load inertia J [kg m^2]
    stiction_torque: 0.4690281597604586  # stiction torque M_c (breakaway level) [N m]
    coulomb_ratio: 0.8  # sliding (Coulomb) friction as a fraction of M_c, the paper's partial_c
    viscous_friction: 0.0004315974470847273  # viscous friction coefficient M_f [N m s/rad]
    supply_pressure: 731325.0  # absolute supply pressure P_s [Pa]
    exhaust_pressure: 101325.0  # absolute exhaust pressure P_e [Pa]
    supply_temperature: 293.0  # supply temperature T_s [K]
    heat_capacity_ratio: 1.4  # ratio of specific heats k
    gas_constant: 287.0  # specific gas constant R (hydrogen: 4124) [J/(kg K)]
    discharge_coefficient: 0.8  # valve discharge coefficient C_d
    flow_constant: 0.0404  # orifice flow constant C_0 [s K^0.5/m]
    critical_pressure_ratio: 0.3  # critical pressure ratio C_r
    port_width_a: 0.003  # effective port width A_a of valve A [m]
    port_width_b: 0.003  # effective port width A_b of valve B [m]
    max_spool_displacement: 0.005  # largest |X| of a valve spool; commands beyond it are clamped [m]
    vane_transition: "conservative"  # pressures at a vane passage: 'paper' keeps both continuous (the paper), 'conservative' moves the passing cell's gas and conserves mass and energy
    volume_model: "exact"  # chamber volumes: 'exact' is the piecewise (3.5)-(3.11) with vane passages, 'fourier' the continuous series (5.1)-(5.4) of Section V, 'cells' every cell between two vanes its own control volume (docs/model.md)
    fourier_harmonics: 10  # number of harmonics kept in the series when volume_model is 'fourier'
    initial_angle: 0.0  # rotor angle phi at start and after reset [rad]
    initial_velocity: 0.0  # rotor speed at start and after reset [rad/s]
    initial_pressure_a: 0.0  # absolute chamber A pressure at start and after reset; 0 = exhaust_pressure [Pa]
    initial_pressure_b: 0.0  # absolute chamber B pressure at start and after reset; 0 = exhaust_pressure [Pa]
    flow_model: "iso6358"  # valve flow law: 'paper' is (3.13)/(3.14) with port widths, 'iso6358' the sonic conductance and critical pressure ratio of ISO 6358
    sonic_conductance_a: 4.068778503531782e-08  # ISO 6358 sonic conductance C of valve A at full opening (flow_model 'iso6358') [m^3/(s Pa)]
    sonic_conductance_b: 4.068778503531782e-08  # ISO 6358 sonic conductance C of valve B at full opening (flow_model 'iso6358') [m^3/(s Pa)]
    laminar_pressure_ratio: 0.999  # pressure ratio above which the flow falls linearly to zero at 1 (both flow laws)
    valve_bandwidth: 80.0  # spool dynamics: the spool follows the command with this -3 dB bandwidth (first order) or natural frequency (second order); 0: ideal valves [Hz]
    valve_damping: 0.7  # damping ratio of the spool (0: first-order lag; > 0: second order)
    valve_dead_band: 0.0001  # spool overlap d: no flow while |X| <= d, opening |X| - d beyond it [m]
    internal_leakage: 2.783747579343068e-09  # laminar leakage conductance from chamber A to B past vane tips and side plates [kg/(s Pa)]
    external_leakage: 2.3197896494525566e-10  # laminar leakage conductance from each chamber to the exhaust [kg/(s Pa)]
    dead_volume_a: 2.8111364803996944e-06  # volume between valve A and chamber A (port drillings, hose), added to V_a [m^3]
    dead_volume_b: 2.8111364803996944e-06  # volume between valve B and chamber B (port drillings, hose), added to V_b [m^3]
    vane_friction: 1.8211512638463715e-07  # vane-tip friction c_v omega^2 from the centrifugal force of the vanes [N m s^2]
    stribeck_velocity: 5.416231477891523  # speed over which dry friction falls from stiction_torque to the Coulomb level (0: no Stribeck effect) [rad/s]
    thermal_model: "energy"  # chamber gas temperature: 'paper' keeps T_s in the pressure equations (3.16)/(3.17); 'energy' has each chamber's temperature from its mass and energy balance, with the enthalpy of every flow and wall heat transfer
    heat_transfer: 0.24167882371095273  # heat transfer coefficient times area, chamber gas to wall, each chamber (thermal_model 'energy'; 0: adiabatic) [W/K]
    wall_temperature: 0.0  # temperature of the chamber walls (0: the supply temperature) [K]
    # motor_node's own parameters (the offline simulator ignores them):
    physics_rate: 1000.0  # rate of the physics periods: inputs act from the period they arrive in, and the loop integrates the time elapsed on the node clock [Hz]
    publish_rate: 100.0  # rate of joint_states and chamber pressures (at most physics_rate) [Hz]
    max_step: 0.001  # largest RK4 integration step [s]
    command_timeout: 0.5  # both valves close when no valve command came for this long (0 disables) [s]
    joint_name: "rotor_joint"  # name of the rotor joint in joint_states
    publish_clock: false  # run on a simulated clock: publish it on /clock at every physics tick and stamp every message with it
    real_time_factor: 1.0  # simulated seconds per wall-clock second (0: as fast as possible); other than 1 only with publish_clock
    lockstep: false  # advance one publish period only after a command on both valve topics answered the last joint_states (needs publish_clock)
    lockstep_timeout: 1.0  # wall time to wait for the answer in lockstep before carrying on with the last command [s]
    physics_priority: 0  # SCHED_FIFO priority of the physics thread, 1-99 (0: normal scheduling)
    batch_ticks: true  # tick once per publication, integrating the physics periods since the last in one call (false: a tick per physics period)
    encoder_counts_per_rev: 0  # encoder counts per revolution of the published position, velocity from the quantised positions (0: ideal)
    velocity_noise_std: 0.0  # standard deviation of the Gaussian noise on the published velocity [rad/s]
    pressure_noise_std: 0.0  # standard deviation of the Gaussian noise on the published pressures (their variance) [Pa]
    pressure_sensor_bandwidth: 0.0  # first-order lag of the pressure sensors (0: ideal) [Hz]
    sensor_delay: 0.0  # age of every published measurement, stamped with the time it describes [s]
    command_delay: 0.0  # dead time before a valve command acts [s]
    noise_seed: 0  # seed of the sensor noise generator
    fault_time_constant: 0.5  # time constant of the supply pressure falling to the exhaust pressure (supply_loss fault) [s]
    fault_leak_conductance: 2.0e-09  # conductance of the leak of chamber A to the exhaust (leak fault) [kg/(s Pa)]
