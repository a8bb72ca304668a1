"""A discrete PID controller with a fixed sample time (no ROS).

The control law, per sample k of length h, error e = r - y:

    u_k = sat(F_k + P_k + I_k + D_k),   sat(v) = min(max(v, -u_max), u_max)
    P_k = kp e_k
    I_k = I_{k-1} + ki h e_k                       (backward rectangle)
    D_k = -kd d_k,  d_k = (T_f d_{k-1} + y_k - y_{k-1}) / (T_f + h)
    F_k                                            (feedforward, given by the caller)

The derivative acts on the measurement only, so a setpoint step does not kick the
output, and goes through the first-order filter 1 / (T_f s + 1), discretised with the
backward difference (stable for every T_f >= 0; T_f = 0 is the plain difference).

Anti-windup is conditional integration (clamping): the integral is not updated in a
sample where the output is saturated and the new error would drive it further into
saturation. The integral then never grows beyond what the unsaturated output needs,
and the controller leaves saturation as soon as the error changes sign.

Changing gains is bumpless: the integral absorbs the change of the proportional and
derivative terms, so the output with the new gains at the last inputs equals the last
output. After :meth:`PID.reset` or :meth:`PID.hold` the derivative restarts from the
next measurement, so neither gives a derivative kick.

The structure (derivative filter, conditional integration, bumpless parameter change)
is the textbook one of Astrom and Hagglund, *Advanced PID Control* (ISA, 2006); the
motor's paper has no controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

from airmotor_sim.config_schema import ConfigTable, ParamSpec, specs_table

#: Specification of every PID setting, by name.
PID_SPECS: dict[str, ParamSpec] = specs_table(
    ParamSpec('kp', float, 'm/(rad/s)', 'proportional gain: valve opening per speed error',
              low=0.0),
    ParamSpec('ki', float, 'm/rad', 'integral gain: valve opening per integrated speed error',
              low=0.0),
    ParamSpec('kd', float, 'm s^2/rad', 'derivative gain on the filtered measured acceleration',
              low=0.0),
    ParamSpec('derivative_filter_time', float, 's',
              'time constant T_f of the first-order filter of the derivative term', low=0.0),
    ParamSpec('output_limit', float, 'm',
              'largest |u|: the output saturates at +-output_limit', low=0.0, low_open=True),
    ParamSpec('sample_time', float, 's', 'fixed sample time h of the controller',
              low=0.0, low_open=True),
    ParamSpec('anti_windup', bool, '',
              'conditional integration on (true) or off (false, for comparison)'),
)


@dataclass(frozen=True)
class PIDGains(ConfigTable):
    """Gains, limits and sample time of a :class:`PID`.

    The defaults are the tuned speed-controller settings for the air motor (valve
    opening u in m from a speed error in rad/s, 200 Hz); ``config/speed_controller.yaml``
    holds the same values. See :data:`PID_SPECS` for units and rules.

    Attributes
    ----------
    kp, ki, kd : float
        Proportional, integral and derivative gains (>= 0).
    derivative_filter_time : float
        Time constant of the derivative filter in s (>= 0).
    output_limit : float
        Output saturation level (> 0), in the unit of u.
    sample_time : float
        Sample time h in s (> 0).
    anti_windup : bool
        Conditional integration on (True, the default) or off (for comparison).
    """

    SPECS: ClassVar[Mapping[str, ParamSpec]] = PID_SPECS

    kp: float = 3.0e-6
    ki: float = 6.0e-4
    kd: float = 5.0e-8
    derivative_filter_time: float = 0.001
    output_limit: float = 0.005
    sample_time: float = 0.005
    anti_windup: bool = True


class PID:
    """Discrete PID with derivative filter, saturation and anti-windup.

    Call :meth:`update` once per sample time with the setpoint and the measurement.

    Parameters
    ----------
    gains : PIDGains
        Gains, limits and sample time.
    """

    def __init__(self, gains: PIDGains = PIDGains()) -> None:
        self._gains = gains
        self._integral = 0.0
        self._derivative = 0.0      # filtered dy/dt, d_k
        self._last_measurement: float | None = None
        self._last_error = 0.0
        self._output = 0.0

    @property
    def gains(self) -> PIDGains:
        """The current gains."""
        return self._gains

    @property
    def integral(self) -> float:
        """The integral term I_k (in the unit of the output)."""
        return self._integral

    @property
    def output(self) -> float:
        """The last output u_k (0 before the first update)."""
        return self._output

    def set_gains(self, gains: PIDGains) -> None:
        """Change gains, limits or sample time without a bump in the output.

        The integral takes up the change of the proportional and derivative terms at
        the last error and derivative, so the unsaturated output at the last inputs is
        unchanged.

        Parameters
        ----------
        gains : PIDGains
            The new settings.
        """
        old = self._gains
        if self._last_measurement is not None:
            old_pd = old.kp * self._last_error - old.kd * self._derivative
            new_pd = gains.kp * self._last_error - gains.kd * self._derivative
            self._integral += old_pd - new_pd
        self._gains = gains

    def reset(self, integral: float = 0.0) -> None:
        """Clear the controller: integral set, derivative restarted, output 0.

        Parameters
        ----------
        integral : float
            Value of the integral term after the reset (the output the controller
            starts from when the error is zero), finite.

        Raises
        ------
        ValueError
            If ``integral`` is not finite.
        """
        if not math.isfinite(integral):
            raise ValueError(f'integral = {integral!r}: must be a finite number')
        self._integral = integral
        self.hold()
        self._output = 0.0

    def hold(self) -> None:
        """Mark a gap in the measurements: keep the integral, restart the derivative.

        Use when feedback was lost: the next :meth:`update` does not differentiate
        across the gap.
        """
        self._derivative = 0.0
        self._last_measurement = None
        self._last_error = 0.0

    def update(self, setpoint: float, measurement: float, feedforward: float = 0.0,
               integral_range: tuple[float, float] = (-math.inf, math.inf)) -> float:
        """Advance one sample and return the new output.

        Parameters
        ----------
        setpoint : float
            Reference r_k.
        measurement : float
            Measured value y_k.
        feedforward : float
            F_k, added to the output before the saturation (anti-windup sees the sum).
        integral_range : tuple of float
            (low, high): the integral is clipped into this range in this sample
            (``low <= 0 <= high``; the default leaves it free).

        Returns
        -------
        float
            u_k, within +-output_limit.

        Raises
        ------
        ValueError
            If the setpoint or the measurement is not finite; the state is unchanged.
        """
        if not math.isfinite(setpoint):
            raise ValueError(f'setpoint = {setpoint!r}: must be a finite number')
        if not math.isfinite(measurement):
            raise ValueError(f'measurement = {measurement!r}: must be a finite number')
        g = self._gains
        h = g.sample_time
        error = setpoint - measurement
        if self._last_measurement is not None:
            self._derivative = ((g.derivative_filter_time * self._derivative
                                 + measurement - self._last_measurement)
                                / (g.derivative_filter_time + h))
        pd = g.kp * error - g.kd * self._derivative
        if feedforward:
            pd += feedforward
        integral = self._integral + g.ki * h * error
        limit = g.output_limit
        winding_up = abs(pd + integral) > limit and error * (pd + integral) > 0.0
        if not (g.anti_windup and winding_up):
            self._integral = integral
        low, high = integral_range
        self._integral = min(max(self._integral, low), high)
        self._output = min(max(pd + self._integral, -limit), limit)
        self._last_measurement = measurement
        self._last_error = error
        return self._output
