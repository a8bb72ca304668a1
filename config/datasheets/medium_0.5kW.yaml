# Datasheet of a medium vane motor for `python -m airmotor_sim calibrate`
# (docs/characteristics.md), built from the manufacturers' published rules, not a real
# product: maximum power at half the free speed (Atlas Copco, Chicago Pneumatic,
# Hydraulics & Pneumatics), 24 normal litres of air per second per kW at maximum power
# (the 20-28 Nl/s per kW of catalogue vane motors), rated at 6.3 bar gauge (Atlas Copco's
# rating). config/motor_medium.yaml is calibrated from it.
name: medium vane motor, 0.5 kW at 3000 rpm
supply_pressure: 6.3 bar gauge
free_speed: 6000 rpm
max_power: 0.5 kW
speed_at_max_power: 3000 rpm
air_consumption_at_max_power: 12 l/s
