"""The speed loop of the air motor: PID, valve mapping, feedback watchdog.

This is the core of the ``speed_controller`` node and of the offline closed loop
(:mod:`airmotor_sim.evaluation.runners`); it has no ROS dependency. Per control sample:

- no measurement for longer than ``feedback_timeout``: both valves closed, the
  integral held (:meth:`PID.hold`), until a measurement arrives;
- otherwise the PID output u (m) drives the valves in opposition, valve_a = u and
  valve_b = -u: u > 0 supplies A and exhausts B (forward torque), u < 0 the reverse
  (backward torque, and braking of forward motion).

The PID follows a reference r that moves towards the setpoint at most
``setpoint_rate_limit`` (rad/s^2), from the measured speed at the first controlled
sample, and its output includes a static feedforward of r,

    F = feedforward_gain r + dead_band_compensation clip(r / v_c, -1, 1),
    v_c = dead_band_compensation_speed,

the valve opening the motor needs to run at r without load (the spool overlap to cross
and the breakaway, then the flow): the feedback only has to correct what the
feedforward misses, and can stay gentle enough for the latency and the vane ripple of
real measurements. Below v_c the compensation falls linearly to 0 (a step to rest
does not end with the valve held open). A position loop's setpoints get no dead-band
compensation at all (``set_setpoint(..., position_loop=True)``): near its target the
position loop asks for small speeds of either sign, and a jump of the valve across the
overlap at each of them makes a motor without overlap hunt around the target in
stick-slip cycles (the integral crosses the overlap instead). docs/sensors.md has the
figures behind it.

A stop (the setpoint set to 0 while the rotor runs faster than ``stop_rest_speed``;
a position loop's 0 within its tolerance too) changes the integral's rules until the
rotor is measured at rest:

- while it brakes, the integral may hold or lose its drive in the direction of the
  motion but never drive against it: the braking comes from the proportional and
  derivative terms. Through measurement and command latency the speed error stays
  large until after the rotor has passed zero, and an integral free to wind up during
  the braking is left pushing the rotor the other way (on a valve without overlap the
  paper's motor reversed by 4-7 rad/s);
- once the measured speed in the direction of the motion has fallen to
  ``stop_rest_speed`` (or reversed), the integral is cleared: what it held during the
  run (a load's torque, the compensation's error on this valve) is not what rest
  needs (a setpoint 0 given with the rotor at rest clears it at once). From then on
  the loop is the usual PID, which holds the rotor at 0 against a load too.

At reference 0 the integral is also held while the measured |speed| is at most
``stop_rest_speed``: on a valve without overlap any opening, however small, fills the
chambers of a rotor at rest towards the stall torque, and an integral creeping on the
residual errors of a stop opened the valve by a micrometre and broke the rotor away
again after a second or so (a stick-slip cycle). Held, it keeps what it needs against a
load (learnt while the load moved the rotor) and nothing more. Without both, a
position loop's rotor at rest within the tolerance broke away the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar, Mapping

from airmotor_sim.config_schema import ConfigTable, ParamSpec, specs_table
from airmotor_sim.control.pid import PID, PID_SPECS, PIDGains

#: Upper bounds of the PID settings for this motor (u in m, speed in rad/s): the generic
#: PID's specs with a finite range, as every floating-point ROS parameter has, far above
#: the tuned values (kp 3e-6, ki 6e-4, kd 5e-8, T_f 0.001 s).
_GAIN_LIMITS = {'kp': 1e-3, 'ki': 0.1, 'kd': 1e-4, 'derivative_filter_time': 1.0}

#: Largest |speed setpoint| in rad/s, of the initial one and of one on speed_setpoint.
SETPOINT_LIMIT = 1e4

#: Specification of every speed-controller parameter, by name (the ROS parameters).
CONTROLLER_SPECS: dict[str, ParamSpec] = specs_table(
    *(replace(PID_SPECS[name], high=high) for name, high in _GAIN_LIMITS.items()),
    ParamSpec('output_limit', float, 'm',
              'largest valve opening |u| the controller commands (+-output_limit)',
              low=0.0, high=0.05, low_open=True),
    ParamSpec('feedforward_gain', float, 'm/(rad/s)',
              'valve opening per rad/s of setpoint added to the PID output (0: none)',
              low=0.0, high=1e-3),
    ParamSpec('dead_band_compensation', float, 'm',
              "valve opening in the setpoint's direction added to the PID output at a "
              'non-zero setpoint (the spool overlap to cross; 0: none)', low=0.0, high=0.005),
    ParamSpec('dead_band_compensation_speed', float, 'rad/s',
              'below this |setpoint| the dead-band compensation falls linearly to 0',
              low=0.0, high=1e4, low_open=True),
    ParamSpec('setpoint_rate_limit', float, 'rad/s^2',
              'the reference follows a setpoint change at most this fast (0: at once)',
              low=0.0, high=1e6),
    ParamSpec('stop_rest_speed', float, 'rad/s',
              'stop rules: after a setpoint 0 the integral may not drive against the motion '
              'until the measured speed falls to this (then it is cleared); at reference 0 '
              'it is held while |speed| <= this',
              low=0.0, high=1e4, low_open=True),
    ParamSpec('control_rate', float, 'Hz', 'rate of the control loop and of the valve commands',
              low=1.0, high=2000.0),
    ParamSpec('initial_setpoint', float, 'rad/s',
              'read-only: the speed setpoint at start-up, in force until a speed_setpoint or '
              'joint_commands arrives (the setpoint in force is published on '
              '~/setpoint_in_force)', low=-SETPOINT_LIMIT, high=SETPOINT_LIMIT, read_only=True),
    ParamSpec('feedback_timeout', float, 's',
              'with no joint_states for this long the valves close and the integral is held',
              low=0.0, high=60.0, low_open=True),
    ParamSpec('joint_name', str, '', 'name of the joint whose velocity is controlled'),
    ParamSpec('lockstep', bool, '',
              "compute one command per new joint_states stamp, at once, instead of on the "
              "timer: the answer to motor_node's lockstep (its publish_rate must equal "
              "control_rate)", read_only=True),
    # The position loop cascaded on the speed loop (control/position_loop.py):
    ParamSpec('position_gain', float, '1/s',
              'position loop: speed setpoint per position error of a joint_commands position',
              low=0.0, high=1000.0, low_open=True),
    ParamSpec('max_position_speed', float, 'rad/s',
              'position loop: largest |speed setpoint| it commands', low=0.0, high=1e4,
              low_open=True),
    ParamSpec('position_tolerance', float, 'rad',
              'position loop: within this of the position setpoint it commands speed 0 '
              '(stiction then holds the rotor)', low=0.0, high=10.0),
    # joint_commands from ros2_control's JointStateTopicSystem (control/joint_command.py):
    ParamSpec('joint_command_timeout', float, 's',
              'a held joint command counts as lost (the motor is stopped) when no '
              'joint_commands came for this long while the joint was off the command by '
              'more than trigger_joint_command_threshold (0 disables)', low=0.0, high=60.0),
    ParamSpec('trigger_joint_command_threshold', float, '',
              "the plugin's trigger_joint_command_threshold (URDF): below it the plugin "
              'sends no command, so the controller expects none (-1: the plugin always sends)',
              low=-1.0, high=1e4),
)

_TUNED = PIDGains()


@dataclass(frozen=True)
class ControllerConfig(ConfigTable):
    """Settings of the speed loop: the ``speed_controller`` node's parameters.

    The gain defaults are those of :class:`PIDGains` (the tuned values, also in
    ``config/speed_controller.yaml``). See :data:`CONTROLLER_SPECS` for units and rules.
    """

    SPECS: ClassVar[Mapping[str, ParamSpec]] = CONTROLLER_SPECS

    kp: float = _TUNED.kp
    ki: float = _TUNED.ki
    kd: float = _TUNED.kd
    derivative_filter_time: float = _TUNED.derivative_filter_time
    output_limit: float = _TUNED.output_limit
    feedforward_gain: float = 1.7e-5
    dead_band_compensation: float = 1.25e-4
    dead_band_compensation_speed: float = 0.1
    setpoint_rate_limit: float = 300.0
    stop_rest_speed: float = 0.5
    control_rate: float = 1.0 / _TUNED.sample_time
    initial_setpoint: float = 0.0
    feedback_timeout: float = 0.2
    joint_name: str = 'rotor_joint'
    lockstep: bool = False
    position_gain: float = 5.0
    max_position_speed: float = 20.0
    position_tolerance: float = 0.01
    joint_command_timeout: float = 0.2
    trigger_joint_command_threshold: float = 0.001

    def gains(self) -> PIDGains:
        """Return the PID settings, with sample time 1 / control_rate."""
        return PIDGains(kp=self.kp, ki=self.ki, kd=self.kd,
                        derivative_filter_time=self.derivative_filter_time,
                        output_limit=self.output_limit,
                        sample_time=1.0 / self.control_rate)


def valve_commands(u: float) -> tuple[float, float]:
    """Map the controller output to the two valves.

    Parameters
    ----------
    u : float
        Controller output in m.

    Returns
    -------
    tuple of float
        (valve_a, valve_b) = (u, -u) spool displacements in m.
    """
    return u, -u


CONTROLLING = 'controlling'
NO_FEEDBACK = 'no_feedback'


@dataclass(frozen=True)
class LoopOutput:
    """Result of one control sample.

    Attributes
    ----------
    valve_a, valve_b : float
        Spool displacements to command, m.
    u : float
        Controller output, m (0 when the watchdog has closed the valves).
    status : str
        CONTROLLING or NO_FEEDBACK.
    """

    valve_a: float
    valve_b: float
    u: float
    status: str


class SpeedLoop:
    """Speed loop: setpoint and measurement in, valve commands out, one sample at a time.

    Parameters
    ----------
    config : ControllerConfig
        Settings; validated here. ``config.initial_setpoint`` is the initial setpoint.
    """

    def __init__(self, config: ControllerConfig = ControllerConfig()) -> None:
        self._config = config.validated()
        self._pid = PID(self._config.gains())
        self._setpoint = self._config.initial_setpoint
        self._position_loop = False
        self._reference: float | None = None    # set at the first controlled sample
        self._stopping = 0.0        # +-1: direction of the motion a stop is braking; 0: none
        self._speed: float | None = None
        self._speed_time = -math.inf
        self._status = NO_FEEDBACK

    @property
    def config(self) -> ControllerConfig:
        """The current settings."""
        return self._config

    @property
    def setpoint(self) -> float:
        """The current speed setpoint in rad/s."""
        return self._setpoint

    @property
    def pid(self) -> PID:
        """The PID (read its integral and output; change it through this class)."""
        return self._pid

    def configure(self, config: ControllerConfig) -> None:
        """Apply new settings at run time; gains change bumplessly.

        ``config.initial_setpoint`` is the initial setpoint only and does not change the
        current one.

        Parameters
        ----------
        config : ControllerConfig
            New settings; validated here.

        Raises
        ------
        ParameterError
            If a value breaks its rule (nothing changes).
        """
        config = config.validated()
        self._pid.set_gains(config.gains())
        self._config = config

    def set_setpoint(self, speed: float, position_loop: bool = False) -> None:
        """Set the speed setpoint.

        Parameters
        ----------
        speed : float
            Setpoint in rad/s.
        position_loop : bool
            True for the setpoint of a position loop: it gets no dead-band compensation
            (see the module docstring).

        Raises
        ------
        ValueError
            If it is not finite (the setpoint is unchanged).
        """
        if not math.isfinite(speed):
            raise ValueError(f'setpoint = {speed!r} rad/s: must be a finite number')
        speed = float(speed)
        if speed != 0.0:
            self._stopping = 0.0
        elif self._setpoint != 0.0 and self._speed is not None:
            if abs(self._speed) > self._config.stop_rest_speed:
                self._stopping = math.copysign(1.0, self._speed)
            else:
                self._pid.reset()            # at rest already: nothing to brake
        self._setpoint = speed
        self._position_loop = position_loop

    def measure(self, speed: float, t: float) -> None:
        """Record a speed measurement.

        Parameters
        ----------
        speed : float
            Measured rotor speed in rad/s.
        t : float
            Time of arrival in s, on the clock :meth:`step` is given.

        Raises
        ------
        ValueError
            If the speed is not finite (the measurement is ignored).
        """
        if not math.isfinite(speed):
            raise ValueError(f'measured speed = {speed!r} rad/s: must be a finite number')
        self._speed = float(speed)
        self._speed_time = t

    @property
    def reference(self) -> float:
        """The reference the PID follows, rad/s: the setpoint, rate-limited (the
        setpoint until the first controlled sample)."""
        return self._setpoint if self._reference is None else self._reference

    def _ramp(self) -> float:
        limit = self._config.setpoint_rate_limit
        if limit <= 0.0:
            self._reference = self._setpoint
            return self._reference
        if self._reference is None:
            # The first sample starts the ramp at the measured speed: a controller
            # started with a setpoint (or restarted beside a running motor) ramps from
            # where the rotor is, as it does after a setpoint change.
            self._reference = self._speed
        most = limit / self._config.control_rate
        self._reference += min(max(self._setpoint - self._reference, -most), most)
        return self._reference

    def feedforward(self, setpoint: float) -> float:
        """Return the feedforward of ``setpoint`` (rad/s) in m (see the module docstring);
        without the dead-band compensation if the current setpoint is a position loop's."""
        config = self._config
        feedforward = config.feedforward_gain * setpoint
        if self._position_loop:
            return feedforward
        fraction = min(max(setpoint / config.dead_band_compensation_speed, -1.0), 1.0)
        return feedforward + config.dead_band_compensation * fraction

    def reset(self) -> None:
        """Clear the integral and restart the derivative."""
        self._pid.reset()

    def step(self, t: float) -> LoopOutput:
        """Run one control sample at time ``t``.

        Parameters
        ----------
        t : float
            Current time in s, on the clock given to :meth:`measure`.

        Returns
        -------
        LoopOutput
            The valve commands and what the loop is doing.
        """
        config = self._config
        if self._speed is None or t - self._speed_time > config.feedback_timeout:
            if self._status != NO_FEEDBACK:
                self._pid.hold()
            return self._closed(NO_FEEDBACK)
        self._status = CONTROLLING
        reference = self._ramp()
        u = self._pid.update(reference, self._speed, self.feedforward(reference),
                             self._apply_stop_rules())
        return LoopOutput(*valve_commands(u), u, CONTROLLING)

    @property
    def stopping(self) -> bool:
        """True while a stop brakes the rotor (see the module docstring)."""
        return self._stopping != 0.0

    def _apply_stop_rules(self) -> tuple[float, float]:
        """End a stop whose rotor is at rest; return the integral's range this sample."""
        rest_speed = self._config.stop_rest_speed
        direction = self._stopping
        if direction and self._speed * direction <= rest_speed:
            self._stopping = direction = 0.0
            self._pid.reset()
        if direction:
            return (0.0, math.inf) if direction > 0.0 else (-math.inf, 0.0)
        if self._reference == 0.0 and abs(self._speed) <= rest_speed:
            held = self._pid.integral
            return held, held
        return -math.inf, math.inf

    def _closed(self, status: str) -> LoopOutput:
        self._status = status
        return LoopOutput(0.0, 0.0, 0.0, status)
