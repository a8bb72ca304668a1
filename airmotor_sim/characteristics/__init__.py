"""A motor's catalogue characteristics: measured on the model as on a test stand, the
model calibrated to a datasheet, and both reported as tables, files and a figure.

One module per role: :mod:`.measure` runs the model to steady operating points and
takes the datasheet figures; :mod:`.steady` says when a run has settled and repeats the
runs that have not; :mod:`.units` converts between SI and the units of catalogues (rpm,
gauge bar, normal litres); :mod:`.datasheet` reads a datasheet file; :mod:`.calibrate`
fits the model to it; :mod:`.report` formats and writes what the two found;
:mod:`.identify` fits the model to a recording of the motor and :mod:`.recording_report`
writes what it found. The method is in docs/characteristics.md.

May import: :mod:`airmotor_sim.physics`, :mod:`airmotor_sim.offline` (the batch runner),
:mod:`airmotor_sim.driver` (the node's settings, for the params files the calibration
writes; the command stage, through which a recording's inputs are replayed),
:mod:`airmotor_sim.recording` (a recorded run), matplotlib (the figures only). Never
rclpy or rosbags.
"""
