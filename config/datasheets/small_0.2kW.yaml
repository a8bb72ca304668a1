# Datasheet of a small vane motor for `python -m airmotor_sim calibrate`
# (docs/characteristics.md), built from the manufacturers' published rules, not a real
# product: maximum power at half the free speed (Atlas Copco, Chicago Pneumatic,
# Hydraulics & Pneumatics), 24 normal litres of air per second per kW at maximum power
# (the 20-28 Nl/s per kW of catalogue vane motors), rated at 6.3 bar gauge (Atlas Copco's
# rating). config/motor_small.yaml is calibrated from it.
name: small vane motor, 0.2 kW at 4500 rpm
supply_pressure: 6.3 bar gauge
free_speed: 9000 rpm
max_power: 0.2 kW
speed_at_max_power: 4500 rpm
air_consumption_at_max_power: 4.8 l/s
