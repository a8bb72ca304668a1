"""The motor's physics: parameters, geometry, Fourier volumes, valve flow, friction, model,
integrators.

Plain functions over floats and tuples (compiled with numba where present, see
:mod:`~airmotor_sim.physics.jit`) and thin classes that build their constants. The paper
(Luo, Wang et al., WCE 2008) is implemented here and nowhere else: every other part of
the package calls these modules.

May import: numpy, scipy, numba, and :mod:`airmotor_sim.config_schema`. Never rclpy,
rosbags or matplotlib, nor any other sub-package of airmotor_sim.
"""
