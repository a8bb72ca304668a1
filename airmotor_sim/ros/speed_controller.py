"""``speed_controller``: a PID speed controller for the air motor as a ROS 2 node.

A thin shell around :class:`airmotor_sim.control.speed_loop.SpeedLoop`. Interface (relative
names, so namespaces and remapping work):

- subscribes ``joint_states`` (sensor_msgs/JointState; the velocity of ``joint_name``,
  messages without that joint are ignored), ``speed_setpoint`` (std_msgs/Float64,
  rad/s) and ``joint_commands`` (sensor_msgs/JointState from ros2_control's
  JointStateTopicSystem, reliable, depth 1: a velocity or position command for
  ``joint_name``, :mod:`airmotor_sim.control.joint_command`); the last of the two
  setpoint sources to send wins;
- publishes ``valve_a/command`` and ``valve_b/command`` (std_msgs/Float64, m) at
  ``control_rate``: valve_a = u, valve_b = -u; and ``~/setpoint_in_force``
  (std_msgs/Float64, rad/s; reliable, transient local, depth 1), the speed setpoint the
  loop follows, whichever source set it, published at start-up and on every change;
- serves ``~/reset`` (std_srvs/Trigger): clears the integral.

The timer runs on the node clock, so with ``use_sim_time: true`` it follows ``/clock``
(motor_node's simulated clock with ``publish_clock``). With ``lockstep: true`` there is
no timer: each joint_states with a new stamp is answered at once with one control
sample, its stamp as the time; a stamp already answered (motor_node publishing a state
again while it waits for its first answer) is not answered again, so that the motor
never takes a second answer for the next state; see ``docs/sim_time.md``.

Parameters (:data:`airmotor_sim.control.speed_loop.CONTROLLER_SPECS`) are declared with
descriptors and validated before they are set; gains change at run time without a bump
of the output. A parameter is configuration, not state: ``initial_setpoint`` is the
read-only setpoint at start-up, and keeps that value whatever the sources set later (a
joint command, a speed_setpoint, the command watchdog's 0); what is in force is state,
on ``~/setpoint_in_force``. A speed_setpoint that ``initial_setpoint``'s rule refuses
(NaN, out of range) is ignored with a warning.

Run it with ``ros2 run airmotor_sim speed_controller --ros-args --params-file
speed_controller.yaml``.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.control.joint_command import (
    EFFORT_REFUSED,
    POSITION,
    JointCommandFollower,
    joint_entry,
)
from airmotor_sim.control.speed_loop import (
    CONTROLLER_SPECS,
    NO_FEEDBACK,
    ControllerConfig,
    SpeedLoop,
)
from airmotor_sim.interfaces import (
    JOINT_COMMANDS,
    JOINT_STATES,
    RESET_SERVICE,
    SETPOINT_IN_FORCE,
    SPEED_SETPOINT,
    VALVE_A_COMMAND,
    VALVE_B_COMMAND,
)
from airmotor_sim.ros.qos import LATCHED_QOS, TOPIC_QOS
from airmotor_sim.ros.support import accept_exponent_doubles, declare_from_spec, run_node

NODE_NAME = 'speed_controller'

#: joint_commands as JointStateTopicSystem publishes them (rclcpp::QoS(1)): reliable,
#: keep last 1 (only the newest command matters).
JOINT_COMMANDS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)

#: A timer call that comes this many periods late or more (the node was busy, or on
#: simulated time the clock jumped) runs at most this many extra control samples with
#: the latest measurement, so that the integral keeps pace with the clock.
MAX_MISSED_PERIODS = 10

#: Seconds between repeats of a warning about bad input.
WARNING_THROTTLE = 2.0


class SpeedController(Node):
    """PID speed controller: joint_states and setpoint in, valve commands out.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
        ``parameter_overrides``, ...).

    Raises
    ------
    ParameterError
        If a parameter value at start-up breaks a rule (the node is destroyed first).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        defaults = ControllerConfig().as_dict()
        try:
            values = {name: declare_from_spec(self, spec, defaults[name])
                      for name, spec in CONTROLLER_SPECS.items()}
            config = ControllerConfig.from_mapping(values)
        except ParameterError:
            self.destroy_node()
            raise
        self._loop = SpeedLoop(config)
        self._joint = JointCommandFollower(config)
        accept_exponent_doubles(self, CONTROLLER_SPECS)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._accept_parameters)

        self._valve_a = self.create_publisher(Float64, VALVE_A_COMMAND, TOPIC_QOS)
        self._valve_b = self.create_publisher(Float64, VALVE_B_COMMAND, TOPIC_QOS)
        self._in_force = self.create_publisher(Float64, SETPOINT_IN_FORCE, LATCHED_QOS)
        self._published_setpoint: float | None = None
        self._publish_setpoint_in_force()
        self.create_subscription(JointState, JOINT_STATES, self._on_joint_states, TOPIC_QOS)
        self.create_subscription(Float64, SPEED_SETPOINT, self._on_setpoint, TOPIC_QOS)
        self.create_subscription(JointState, JOINT_COMMANDS, self._on_joint_commands,
                                 JOINT_COMMANDS_QOS)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        self._timer = (None if config.lockstep
                       else self.create_timer(1.0 / config.control_rate, self._on_tick))
        # Lockstep: the stamp (ns) of the last joint_states answered.
        self._answered_stamp: int | None = None
        self._last_tick: float | None = None
        self._status = NO_FEEDBACK
        self._had_feedback = False
        self.get_logger().info(
            f'speed controller ready: kp = {config.kp:g} m/(rad/s), ki = {config.ki:g} m/rad, '
            f'kd = {config.kd:g} m s^2/rad, T_f = {config.derivative_filter_time:g} s, '
            f'|u| <= {config.output_limit:g} m at {config.control_rate:g} Hz, setpoint '
            f'{config.initial_setpoint:g} rad/s' + ('; lockstep: one command per joint_states'
                                            if config.lockstep else '')
            + f'; waiting for joint_states of {config.joint_name!r}')

    @property
    def loop(self) -> SpeedLoop:
        """The speed loop (for inspection)."""
        return self._loop

    # Parameters ----------------------------------------------------------------------

    def _candidate(self, parameters: Sequence[Parameter]) -> ControllerConfig:
        values = self._loop.config.as_dict()
        values.update({p.name: p.value for p in parameters if p.name in CONTROLLER_SPECS})
        return ControllerConfig.from_mapping(values)

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            self._candidate(parameters)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _accept_parameters(self, parameters: list[Parameter]) -> None:
        old = self._loop.config
        config = self._candidate(parameters)
        self._loop.configure(config)
        self._joint.configure(config)
        if not config.lockstep and config.control_rate != old.control_rate:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / config.control_rate, self._on_tick)

    # Callbacks -----------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_joint_states(self, message: JointState) -> None:
        name = self._loop.config.joint_name
        state = joint_entry(message, name)
        if state is None:
            return
        if state.velocity is None:
            self.get_logger().warning(
                f'joint_states without a velocity for {name!r}: ignored',
                throttle_duration_sec=WARNING_THROTTLE)
            return
        lockstep = self._loop.config.lockstep
        if lockstep:
            stamp = self._new_stamp(message)
            if stamp is None:
                return
            t = stamp * 1e-9
        else:
            t = self._now()
        try:
            self._loop.measure(state.velocity, t)
        except ValueError as exc:
            self.get_logger().warning(f'joint_states ignored: {exc}',
                                      throttle_duration_sec=WARNING_THROTTLE)
        else:
            self._joint.measure(state, t)
        if lockstep:
            self._control(t)

    def _new_stamp(self, message: JointState) -> int | None:
        """Lockstep: the stamp in ns of a state not answered yet, None for an old one."""
        stamp = Time.from_msg(message.header.stamp).nanoseconds
        if self._answered_stamp is not None and stamp <= self._answered_stamp:
            return None
        period = 1.0 / self._loop.config.control_rate
        if (self._answered_stamp is not None
                and abs((stamp - self._answered_stamp) * 1e-9 - period) > 1e-3 * period):
            self.get_logger().warning(
                f'lockstep: joint_states {(stamp - self._answered_stamp) * 1e-9:g} s apart, '
                f'but control_rate is {self._loop.config.control_rate:g} Hz: set motor_node\'s '
                'publish_rate to control_rate', throttle_duration_sec=WARNING_THROTTLE)
        self._answered_stamp = stamp
        return stamp

    def _publish_setpoint_in_force(self) -> None:
        setpoint = self._loop.setpoint
        if setpoint != self._published_setpoint:
            self._published_setpoint = setpoint
            self._in_force.publish(Float64(data=setpoint))

    def _on_setpoint(self, message: Float64) -> None:
        spec = CONTROLLER_SPECS['initial_setpoint']
        try:
            speed = spec.check(message.data)
        except ParameterError:
            self.get_logger().warning(
                f'speed_setpoint {message.data!r} rad/s ignored: {spec.rule()}',
                throttle_duration_sec=WARNING_THROTTLE)
            return
        self._joint.release()         # the newest setpoint source wins
        self._loop.set_setpoint(speed)
        self._publish_setpoint_in_force()

    def _on_joint_commands(self, message: JointState) -> None:
        command = joint_entry(message, self._loop.config.joint_name)
        if command is None:
            return
        if command.effort is not None and math.isfinite(command.effort):
            self.get_logger().warning(f'joint_commands: {EFFORT_REFUSED}',
                                      throttle_duration_sec=WARNING_THROTTLE)
        self._joint.receive(command, self._command_time())
        self._log_joint_events()

    def _command_time(self) -> float:
        """Now on the clock of the control samples (lockstep: the last state's stamp)."""
        if self._loop.config.lockstep:
            return 0.0 if self._answered_stamp is None else self._answered_stamp * 1e-9
        return self._now()

    def _log_joint_events(self) -> None:
        # One call site per severity: rclpy's logger refuses to change the severity of
        # a call site.
        for level, text in self._joint.drain_events():
            if level == 'warn':
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)

    def _on_tick(self) -> None:
        now = self._now()
        due = self._due_time(now)
        periods = 1
        if self._last_tick is not None:
            elapsed = (due - self._last_tick) * self._loop.config.control_rate
            periods = min(MAX_MISSED_PERIODS + 1, max(1, round(elapsed)))
        self._last_tick = due
        self._control(now, periods)

    def _due_time(self, now: float) -> float:
        """The time this timer call was due, s: the last point of the timer's grid.

        The periods a call runs are counted between the times the calls were due, not
        the times they came: a call that the executor runs 2.6 ms late and the next one
        on time are 2.4 ms apart but one period, and counted on their arrival times they
        ran three samples in two periods (on a loaded machine 10-20 % more samples than
        the clock had: an integral and a reference ramp that ran ahead, and overshoot).
        """
        until = self._timer.time_until_next_call()
        if until is None:
            return now
        return now + until * 1e-9 - 1.0 / self._loop.config.control_rate

    def _control(self, t: float, periods: int = 1) -> None:
        setpoint = self._joint.speed_setpoint(t, punctual=periods == 1)
        if setpoint is not None:
            self._loop.set_setpoint(setpoint, position_loop=self._joint.mode == POSITION)
            self._publish_setpoint_in_force()
            self._log_joint_events()
        for _ in range(periods):
            out = self._loop.step(t)
        self._valve_a.publish(Float64(data=out.valve_a))
        self._valve_b.publish(Float64(data=out.valve_b))
        if out.status == self._status:
            return
        config = self._loop.config
        if out.status == NO_FEEDBACK:
            self.get_logger().warning(
                f'no joint_states of {config.joint_name!r} for {config.feedback_timeout:g} s: '
                'valves closed, integral held')
        elif not self._had_feedback:
            self._had_feedback = True
            self.get_logger().info(f'joint_states of {config.joint_name!r} received: controlling')
        elif self._status == NO_FEEDBACK:
            self.get_logger().info(f'joint_states of {config.joint_name!r} back: control resumed')
        self._status = out.status

    def _on_reset(self, _request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        self._loop.reset()
        response.success = True
        response.message = 'integral cleared'
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM.

    Parameters
    ----------
    args : sequence of str, optional
        Command line (default ``sys.argv``), with ROS arguments after ``--ros-args``.

    Returns
    -------
    int
        0 after a clean stop, 2 for an invalid parameter or params file (one error line).
    """
    return run_node(SpeedController, NODE_NAME, CONTROLLER_SPECS, args)


if __name__ == '__main__':
    sys.exit(main())
