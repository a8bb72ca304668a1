# Datasheet of a large vane motor for `python -m airmotor_sim calibrate`
# (docs/characteristics.md), built from the manufacturers' published rules, not a real
# product: maximum power at half the free speed (Atlas Copco, Chicago Pneumatic,
# Hydraulics & Pneumatics), stall torque twice the torque at maximum power (the same),
# 24 normal litres of air per second per kW at maximum power (the 20-28 Nl/s per kW of
# catalogue vane motors), rated at 6.3 bar gauge (Atlas Copco's rating).
# config/motor_large.yaml is calibrated from it.
name: large vane motor, 3.5 kW at 2100 rpm
supply_pressure: 6.3 bar gauge
free_speed: 4200 rpm
max_power: 3.5 kW
speed_at_max_power: 2100 rpm
air_consumption_at_max_power: 84 l/s
