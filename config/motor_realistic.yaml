# A realistic motor: the paper's 8-vane geometry (Section IV of Luo, Wang et al., WCE 2008)
# with what a real vane motor and its valves add to the paper's ideal model: ISO 6358
# valves of a catalogue class, spool overlap, leakage past vanes and side plates, port and
# hose volumes, vane-tip and Stribeck friction, and the chamber gas temperature from its
# energy balance with wall heat transfer. Each value says where it comes from; see
# docs/model.md ("Beyond the paper") for the laws.
# Use: ros2 run airmotor_sim motor_node --ros-args --params-file THIS_FILE
#      python -m airmotor_sim simulate --params THIS_FILE ...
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
    # The paper's 0.09 N m s/rad was identified on its rig, load included; at 150 rad/s it
    # would be 13 N m, several times the stall torque, and make the free speed
    # proportional to the supply pressure. A motor's own bearing and seal drag is an order
    # smaller; with 0.01 the free speed is set by the air flow through the valves, as in
    # motor catalogues (it then depends only weakly on the supply pressure).
    viscous_friction: 0.01  # viscous friction coefficient M_f [N m s/rad]
    supply_pressure: 600000.0  # absolute supply pressure P_s [Pa]
    exhaust_pressure: 101325.0  # absolute exhaust pressure P_e [Pa]
    supply_temperature: 293.0  # supply temperature T_s [K]
    heat_capacity_ratio: 1.4  # ratio of specific heats k
    gas_constant: 287.0  # specific gas constant R [J/(kg K)]
    discharge_coefficient: 0.8  # valve discharge coefficient C_d
    flow_constant: 0.0404  # orifice flow constant C_0 [s K^0.5/m]
    port_width_a: 0.003  # effective port width A_a of valve A [m]
    port_width_b: 0.003  # effective port width A_b of valve B [m]
    max_spool_displacement: 0.005  # largest |X| of a valve spool; commands beyond it are clamped [m]
    vane_transition: "conservative"  # the passing cell's gas moves with it (mass and energy conserved; needed by the energy model)
    volume_model: "exact"  # chamber volumes: 'exact' is the piecewise (3.5)-(3.11) with vane passages, 'fourier' the continuous series (5.1)-(5.4) of Section V, 'cells' every cell between two vanes its own control volume (docs/model.md)
    fourier_harmonics: 10  # number of harmonics kept in the series when volume_model is 'fourier'
    initial_angle: 0.0  # rotor angle phi at start and after reset [rad]
    initial_velocity: 0.0  # rotor speed at start and after reset [rad/s]
    # --- beyond the paper -----------------------------------------------------------
    flow_model: "iso6358"  # valves described by sonic conductance C and critical ratio b
    # A G1/8 5/3-way proportional spool valve class (nominal flow about 700 l/min ANR at
    # 6 bar gauge and 1 bar drop): ISO 6358 with b = 0.3 gives
    # C = 700e-3/60 / (7e5 * sqrt(1 - ((6/7 - 0.3)/0.7)^2)) = 2.75e-8 m^3/(s Pa).
    sonic_conductance_a: 2.75e-8  # [m^3/(s Pa)]
    sonic_conductance_b: 2.75e-8  # [m^3/(s Pa)]
    critical_pressure_ratio: 0.3  # b of that valve class (spool valves: 0.2-0.4)
    laminar_pressure_ratio: 0.999  # linear laminar band near equal pressures
    valve_dead_band: 0.0001  # spool overlap, 2 % of the 5 mm stroke (a nearly zero-lap spool) [m]
    # Proportional spool valves of this size class have a small-signal -3 dB bandwidth of
    # 50-150 Hz with a position-controlled spool, tuned to a damping ratio near 0.7.
    valve_bandwidth: 80.0  # natural frequency of the spool [Hz]
    valve_damping: 0.7  # damping ratio of the spool (second order)
    # Laminar leakage through a vane-tip clearance h = 15 um, vane length w = 44.5 mm, tip
    # thickness l = 3 mm, air at about 4 bar (rho = 5 kg/m^3, mu = 1.8e-5 Pa s), two sealing
    # vanes in series counted as one path plus the side plates:
    # c = rho h^3 w / (12 mu l) = 1.2e-9 kg/(s Pa) (plane Poiseuille flow).
    internal_leakage: 1.2e-09  # A <-> B [kg/(s Pa)]
    external_leakage: 1.0e-10  # to the exhaust past shaft and end plates, an order less [kg/(s Pa)]
    # Port drilling (6 mm x 30 mm) and 0.5 m of 4 mm bore hose between valve and motor.
    dead_volume_a: 7.0e-06  # [m^3]
    dead_volume_b: 7.0e-06  # [m^3]
    # Vane-tip friction from the centrifugal force of 8 vanes of 5 g at the 36.5 mm bore,
    # friction coefficient 0.15 (carbon vanes on steel): 8 * 0.15 * 0.005 * 0.0365^2 = 8.0e-6.
    vane_friction: 8.0e-06  # c_v of c_v omega^2 [N m s^2]
    # Stribeck velocity of lubricated sliding contacts, about 0.1 m/s (Armstrong-Helouvry
    # et al., Automatica 30(7), 1994) at the vane tips' radius: 0.1 / 0.0365 = 2.7 rad/s.
    stribeck_velocity: 2.7  # [rad/s]
    thermal_model: "energy"  # chamber temperatures from mass and energy balances (read-only)
    # Convection inside a pneumatic chamber, h of 20-50 W/(m^2 K) (measured for cylinders,
    # e.g. Carneiro and de Almeida, Proc. IMechE I 220, 2006), times the wetted area of one
    # chamber, about half of 2 pi B L plus the side plates, 0.006 m^2: 50 * 0.006.
    heat_transfer: 0.3  # h A per chamber [W/K]
    wall_temperature: 0.0  # 0: the supply temperature [K]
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
