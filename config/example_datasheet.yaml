# Datasheet of a motor for `python -m airmotor_sim calibrate` (docs/characteristics.md).
# An illustrative 8-vane motor of the size class of the paper's (Luo, Wang et al.,
# WCE 2008: 73 mm bore, 44.5 mm rotor), with figures as a catalogue gives them at its
# rated supply pressure; not a real product. Every figure is a number and a unit;
# volume flows are normal (ANR: 20 C, 1.01325 bar), pressures say gauge or absolute.
name: example 8-vane motor, 0.4 kW
supply_pressure: 6.3 bar gauge
free_speed: 1800 rpm
max_power: 0.40 kW
speed_at_max_power: 900 rpm             # or stall_torque (both may be given)
air_consumption_at_max_power: 9.5 l/s
air_consumption_at_free_speed: 15 l/s   # optional
vanes: 8                                # optional
# dimensions:                           # optional, known dimensions (then kept as given)
#   vane_length: 44.5 mm                # body_radius, rotor_radius, eccentricity too
