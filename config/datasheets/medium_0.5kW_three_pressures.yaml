# Datasheet with figures at three supply pressures for `python -m airmotor_sim calibrate`
# (docs/characteristics.md, "Figures at several pressures"): the medium motor of
# medium_0.5kW.yaml at its rated 6.3 bar gauge, and at 5 and 4 bar gauge the figures
# config/motor_medium.yaml has there (as `python -m airmotor_sim characteristics`
# measures them, rounded): an illustrative, self-consistent set, not a real product.
# Every figure at every pressure is fitted; the catalogue's factors are not added.
name: medium vane motor, 0.5 kW at 3000 rpm, at 4, 5 and 6.3 bar gauge
supply_pressure: 6.3 bar gauge
free_speed: 6000 rpm
max_power: 0.5 kW
speed_at_max_power: 3000 rpm
air_consumption_at_max_power: 12 l/s
other_pressures:
  - supply_pressure: 5 bar gauge
    free_speed: 5660 rpm
    max_power: 374 W
    air_consumption_at_max_power: 9.6 l/s
  - supply_pressure: 4 bar gauge
    free_speed: 5350 rpm
    max_power: 276 W
    air_consumption_at_max_power: 7.7 l/s
