"""The position loop of the air motor, cascaded on the speed loop (no ROS).

A position setpoint (a ``position`` entry of ``joint_commands``) is turned into a speed
setpoint for :class:`~airmotor_sim.control.speed_loop.SpeedLoop` once per control
sample, the usual cascade of a drive (a P position loop over a PI speed loop):

    e = phi_ref - phi
    omega_ref = 0                                      if |e| <= position_tolerance
    omega_ref = sat(position_gain e, max_position_speed)  otherwise

Why the tolerance: the rotor sticks (breakaway torque ``stiction_torque``) and the
speed loop can only break it away with a jump, so a loop that keeps asking for a tiny
speed near the target hunts around it in stick-slip cycles. Within the tolerance the
loop asks for speed 0, the speed loop brakes and stiction holds the rotor. Why a P
loop without an integral: the speed loop already has one, so the cascade has no
steady-state position error beyond the tolerance under a constant load.

The defaults (``position_gain`` 5 1/s, ``max_position_speed`` 20 rad/s,
``position_tolerance`` 0.01 rad; ``config/speed_controller.yaml``) were tuned offline
on the N = 4, 8 and 16 motors with the speed loop's tuned gains and 0 to 20 ms of
feedback delay: a 6 rad step settles to +-0.02 rad in 0.6-0.95 s without overshoot
and the rotor then stays at rest; a gain of 6 1/s already hunts on some of them, 4 1/s
creeps for over a second (``test/test_position_loop.py`` runs the cascade on the
model).
"""

from __future__ import annotations

import math

from airmotor_sim.control.speed_loop import ControllerConfig


def position_speed_setpoint(target: float, position: float, config: ControllerConfig) -> float:
    """Return the speed setpoint of the position loop.

    Parameters
    ----------
    target : float
        Position setpoint phi_ref in rad (the motor's unwrapped angle).
    position : float
        Measured rotor angle phi in rad.
    config : ControllerConfig
        ``position_gain``, ``max_position_speed`` and ``position_tolerance``.

    Returns
    -------
    float
        Speed setpoint in rad/s, within +-max_position_speed; 0 within the tolerance.

    Raises
    ------
    ValueError
        If the target or the position is not finite.
    """
    if not (math.isfinite(target) and math.isfinite(position)):
        raise ValueError(f'position setpoint {target!r} rad and position {position!r} rad '
                         'must be finite')
    error = target - position
    if abs(error) <= config.position_tolerance:
        return 0.0
    limit = config.max_position_speed
    return min(max(config.position_gain * error, -limit), limit)
