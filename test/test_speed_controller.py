"""airmotor_sim.ros.speed_controller over DDS: topics, feedback watchdog, bad input,
parameters, reset.

The test plays the motor: it publishes joint_states itself and records the valve
commands. Real rclpy, one context and domain per test.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header
from std_srvs.srv import Trigger

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.harness.processes import installed_executable, shipped_config
from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.ros.qos import LATCHED_QOS
from airmotor_sim.ros.speed_controller import SpeedController

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class FakeMotor:
    """Publishes joint_states at 100 Hz (while ``speed`` is not None), records commands."""

    def __init__(self, context, executor, joint: str = 'rotor_joint') -> None:
        self.node = Node('fake_motor', context=context)
        self.joint = joint
        self.speed: float | None = None
        self.valve_a: list[float] = []
        self.valve_b: list[float] = []
        self.node.create_subscription(Float64, 'valve_a/command',
                                      lambda m: self.valve_a.append(m.data), QOS)
        self.node.create_subscription(Float64, 'valve_b/command',
                                      lambda m: self.valve_b.append(m.data), QOS)
        self._states = self.node.create_publisher(JointState, 'joint_states', QOS)
        self.setpoint = self.node.create_publisher(Float64, 'speed_setpoint', QOS)
        self.node.create_timer(0.01, self._publish)
        executor.add_node(self.node)

    def _publish(self) -> None:
        if self.speed is not None:
            self._states.publish(JointState(name=['other_joint', self.joint],
                                            position=[0.0, 0.0], velocity=[99.0, self.speed],
                                            effort=[0.0, 0.0]))

    def commands_after(self, count: int) -> list[tuple[float, float]]:
        return list(zip(self.valve_a[count:], self.valve_b[count:]))


@pytest.fixture
def rig(ros_context):
    executor = SingleThreadedExecutor(context=ros_context)
    controller = SpeedController(
        context=ros_context,
        parameter_overrides=[Parameter('initial_setpoint', value=30.0),
                             Parameter('feedback_timeout', value=0.2)])
    executor.add_node(controller)
    motor = FakeMotor(ros_context, executor)
    spin_until(executor, lambda: motor.setpoint.get_subscription_count() > 0
               and len(motor.valve_a) > 0, 10.0, 'discovery of the controller')
    yield executor, controller, motor
    executor.shutdown()
    motor.node.destroy_node()
    controller.destroy_node()


def test_valves_open_in_opposition_with_feedback_and_close_when_it_stops(rig, capfd) -> None:
    executor, controller, motor = rig
    # Before any joint_states: closed.
    assert all(c == (0.0, 0.0) for c in motor.commands_after(0))
    motor.speed = 10.0
    mark = len(motor.valve_a)
    spin_until(executor, lambda: len(motor.valve_a) > mark + 20, 10.0, '20 commands')
    controlling = motor.commands_after(mark + 5)
    assert all(a > 0.0 and b == -a for a, b in controlling[-10:])
    # The controller publishes on its own timer at control_rate, not per joint_states
    # (the commands go on without feedback below). The rate on the wall clock: bench/.
    assert controller._timer.timer_period_ns == round(1e9 / ControllerConfig().control_rate)
    # Feedback stops: within the timeout (plus scheduling slack) both valves close.
    motor.speed = None
    stopped = len(motor.valve_a)
    spin_until(executor, lambda: motor.commands_after(stopped)[-1:] == [(0.0, 0.0)],
               10.0, 'closed valves after the feedback stopped')
    held = controller.loop.pid.integral
    assert held > 0.0
    mark = len(motor.valve_a)
    spin_until(executor, lambda: len(motor.valve_a) > mark + 20, 10.0, '20 more commands')
    assert all(c == (0.0, 0.0) for c in motor.commands_after(mark))
    assert controller.loop.pid.integral == held
    # Feedback resumes: control resumes from the held integral.
    motor.speed = 10.0
    spin_until(executor, lambda: motor.valve_a[-1] > 0.0, 10.0, 'control to resume')
    assert controller.loop.pid.integral >= held
    # One warning when the feedback went, one info when it came back.
    log = capfd.readouterr().err
    assert log.count("no joint_states of 'rotor_joint' for 0.2 s: valves closed, "
                     'integral held') == 1
    assert log.count("joint_states of 'rotor_joint' back: control resumed") == 1


def test_joint_states_without_the_joint_are_ignored(ros_context) -> None:
    executor = SingleThreadedExecutor(context=ros_context)
    controller = SpeedController(context=ros_context,
                                 parameter_overrides=[Parameter('initial_setpoint', value=30.0)])
    executor.add_node(controller)
    motor = FakeMotor(ros_context, executor, joint='wheel_joint')
    motor.speed = 0.0
    spin_until(executor, lambda: len(motor.valve_a) > 50, 10.0, '50 commands')
    assert all(c == (0.0, 0.0) for c in motor.commands_after(0))
    executor.shutdown()
    motor.node.destroy_node()
    controller.destroy_node()


def test_non_finite_setpoint_and_feedback_are_ignored(rig) -> None:
    executor, controller, motor = rig
    motor.speed = 5.0
    spin_until(executor, lambda: motor.valve_a[-1] > 0.0, 10.0, 'control')
    motor.setpoint.publish(Float64(data=math.nan))
    motor.setpoint.publish(Float64(data=-math.inf))
    motor.setpoint.publish(Float64(data=12.0))
    spin_until(executor, lambda: controller.loop.setpoint == 12.0, 10.0, 'setpoint 12')
    motor.speed = math.nan
    mark = len(motor.valve_a)
    spin_until(executor, lambda: motor.commands_after(mark)[-1:] == [(0.0, 0.0)],
               10.0, 'NaN feedback to count as no feedback')
    assert all(math.isfinite(a) and math.isfinite(b) for a, b in motor.commands_after(0))
    assert controller.loop.setpoint == 12.0


def _set(executor, node: Node, **values) -> list:
    client = node.create_client(SetParameters, '/speed_controller/set_parameters')
    spin_until(executor, client.service_is_ready, 10.0, 'the parameter service')
    request = SetParameters.Request(parameters=[
        Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
    future = client.call_async(request)
    spin_until(executor, future.done, 10.0, 'set_parameters')
    node.destroy_client(client)
    return future.result().results


def test_parameters_are_validated_and_gains_change_at_run_time(rig) -> None:
    executor, controller, motor = rig
    node = motor.node
    result, = _set(executor, node, kp=4e-5)
    assert result.successful and controller.loop.config.kp == 4e-5
    # Out of a descriptor's range: rclpy's reason; strict bounds and strings: the spec's.
    for name, value, words in [('kp', -1.0, 'kp out of range'),
                               ('output_limit', 0.0, "'output_limit' = 0.0: must be"),
                               ('control_rate', 0.5, 'control_rate out of range'),
                               ('feedback_timeout', math.nan, 'feedback_timeout out of range'),
                               ('initial_setpoint', -7.5, 'read-only'),
                               ('joint_name', '', "'joint_name' = '': must be")]:
        result, = _set(executor, node, **{name: value})
        assert not result.successful
        assert words in result.reason
    assert controller.loop.config == ControllerConfig(
        kp=4e-5, initial_setpoint=30.0, feedback_timeout=0.2)
    (result,) = _set(executor, node, control_rate=100.0)
    assert result.successful and controller.loop.config.control_rate == 100.0
    # The timer is made anew at the new rate, and it runs: commands keep coming.
    assert controller._timer.timer_period_ns == 10_000_000
    mark = len(motor.valve_a)
    spin_until(executor, lambda: len(motor.valve_a) > mark + 5, 10.0, 'commands at 100 Hz')


def test_a_double_in_exponent_notation_sent_as_a_string_is_taken_as_that_double(rig) -> None:
    # As `ros2 param set /speed_controller kd 1e-07` and `ros2 param load` send it.
    executor, controller, motor = rig
    accepted, refused = _set(executor, motor.node, kd='1e-07', ki='5e-4x')
    assert accepted.successful, accepted.reason
    assert controller.get_parameter('kd').type_ == Parameter.Type.DOUBLE
    assert controller.loop.config.kd == 1e-07
    assert not refused.successful and 'type' in refused.reason
    assert controller.loop.config.ki == ControllerConfig().ki


class InForce:
    """A late joiner of ``/speed_controller/setpoint_in_force`` with the node's QoS."""

    def __init__(self, node: Node) -> None:
        self.values: list[float] = []
        node.create_subscription(Float64, '/speed_controller/setpoint_in_force',
                                 lambda m: self.values.append(m.data), LATCHED_QOS)


def _remote_parameter(executor, node: Node, name: str) -> float:
    """The parameter as ``ros2 param get /speed_controller NAME`` reads it."""
    client = AsyncParameterClient(node, 'speed_controller')
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.get_parameters([name])
    spin_until(executor, future.done, 10.0, 'get_parameters')
    return future.result().values[0].double_value


def test_the_setpoint_in_force_is_published_and_the_parameter_is_the_initial_one(
        rig, capfd) -> None:
    executor, controller, motor = rig
    in_force = InForce(motor.node)               # joins after the start: transient local
    spin_until(executor, lambda: in_force.values == [30.0], 10.0, 'the initial setpoint')
    motor.setpoint.publish(Float64(data=-12.5))
    spin_until(executor, lambda: in_force.values[-1:] == [-12.5], 10.0, 'setpoint -12.5')
    for bad in (math.nan, 1e6):                  # against initial_setpoint's rule: ignored
        motor.setpoint.publish(Float64(data=bad))
    motor.setpoint.publish(Float64(data=-12.5))  # repeated: in force already, not again
    motor.setpoint.publish(Float64(data=7.0))
    spin_until(executor, lambda: in_force.values[-1:] == [7.0], 10.0, 'setpoint 7')
    assert in_force.values == [30.0, -12.5, 7.0] and controller.loop.setpoint == 7.0
    err = capfd.readouterr().err
    assert ('speed_setpoint nan rad/s ignored: must be a finite number >= -10000 and '
            '<= 10000') in err                  # once: the warning is throttled
    # The parameter is configuration: it keeps its value, and a running node refuses it.
    assert _remote_parameter(executor, motor.node, 'initial_setpoint') == 30.0
    assert not controller.has_parameter('setpoint')
    (result,) = _set(executor, motor.node, initial_setpoint=3.0)
    assert not result.successful and controller.loop.setpoint == 7.0


def test_the_setpoint_in_force_follows_joint_commands_and_their_timeout(rig, capfd) -> None:
    # `ros2 param get` read 15 while the motor followed 25 rad/s from joint_commands.
    executor, controller, motor = rig
    in_force = InForce(motor.node)
    commands = motor.node.create_publisher(
        JointState, 'joint_commands',
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    spin_until(executor, lambda: commands.get_subscription_count() > 0
               and in_force.values == [30.0], 10.0, 'discovery')
    motor.speed = 25.0                           # on the command: the plugin falls silent
    commands.publish(_joint_command('rotor_joint', velocity=25.0))
    spin_until(executor, lambda: in_force.values[-1:] == [25.0], 10.0, 'in force: 25')
    motor.speed = 5.0                            # off the command, and no command comes
    spin_until(executor, lambda: in_force.values[-1:] == [0.0], 10.0,
               'the joint-command timeout to stop the motor')
    assert in_force.values == [30.0, 25.0, 0.0]
    assert "joint_commands for 'rotor_joint' lost" in capfd.readouterr().err
    assert _remote_parameter(executor, motor.node, 'initial_setpoint') == 30.0


def test_reset_service_clears_the_integral(rig) -> None:
    executor, controller, motor = rig
    motor.speed = 10.0
    spin_until(executor, lambda: controller.loop.pid.integral > 1e-4, 10.0, 'integral action')
    motor.speed = None          # hold the integral, so nothing adds to it after the reset
    spin_until(executor, lambda: motor.valve_a[-1:] == [0.0], 10.0, 'the hold')
    client = motor.node.create_client(Trigger, '/speed_controller/reset')
    spin_until(executor, client.service_is_ready, 10.0, 'the reset service')
    future = client.call_async(Trigger.Request())
    spin_until(executor, future.done, 10.0, 'reset')
    assert future.result().success
    assert controller.loop.pid.integral == 0.0


def test_executable_is_where_ros2_run_finds_it_and_stops_cleanly(ros_domain_id, ros_context) -> None:
    executable = installed_executable('speed_controller')
    assert os.access(executable, os.X_OK)
    config = shipped_config('speed_controller.yaml')
    assert config.is_file()
    executor = SingleThreadedExecutor(context=ros_context)
    motor = FakeMotor(ros_context, executor)
    for sig in (signal.SIGINT, signal.SIGTERM):
        process = subprocess.Popen([sys.executable, str(executable), '--ros-args',
                                    '--params-file', str(config)],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   start_new_session=True)
        try:
            mark = len(motor.valve_a)
            spin_until(executor, lambda: len(motor.valve_a) > mark + 10, 20.0,
                       'commands from the subprocess')
            process.send_signal(sig)
            out, err = process.communicate(timeout=10.0)
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        assert process.returncode == 0, err
        assert 'Traceback' not in out + err
        assert 'speed controller ready' in out + err
    executor.shutdown()
    motor.node.destroy_node()


@pytest.mark.parametrize('arguments, yaml_text, message', [
    (['-p', 'kp:=-0.001'], None, "parameter 'kp' = -0.001: must be a finite number >= 0"),
    (['-p', 'control_rate:=5000.0'], None, "parameter 'control_rate' = 5000.0: must be"),
    (['-p', 'joint_name:=""'], None, "parameter 'joint_name' = '': must be a non-empty"),
    ([], 'kd: [1', 'is not valid YAML'),
    ([], None, 'cannot be read: No such file or directory'),
])
def test_invalid_start_up_gives_one_error_line_and_exit_code_2(
        ros_domain_id, tmp_path: Path, arguments, yaml_text, message) -> None:
    path = tmp_path / 'speed_controller.yaml'
    if yaml_text is not None:
        path.write_text(f'/**:\n  ros__parameters:\n    {yaml_text}\n')
    if not arguments:
        arguments = ['--params-file', str(path)]
    result = subprocess.run([sys.executable, str(installed_executable('speed_controller')), '--ros-args', *arguments],
                            capture_output=True, text=True, timeout=30.0,
                            start_new_session=True)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and '[ERROR]' in lines[0] and message in lines[0], result.stderr


def test_misspelt_parameter_in_the_params_file_is_pointed_out(ros_domain_id,
                                                               tmp_path: Path) -> None:
    path = tmp_path / 'speed_controller.yaml'
    path.write_text('/**:\n  ros__parameters:\n    kpp: 1.0e-5\n    inertia: 1.0e-3\n')
    process = subprocess.Popen([sys.executable, str(installed_executable('speed_controller')), '--ros-args',
                                '--params-file', str(path)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        lines = []
        while time.monotonic() < deadline and not any('ready' in line for line in lines):
            lines.append(process.stderr.readline())
    finally:
        os.killpg(process.pid, signal.SIGINT)
        _, rest = process.communicate(timeout=10.0)
    log = ''.join(lines) + rest
    assert f"{path}: unknown parameter 'kpp' ignored (did you mean 'kp'?)" in log
    assert 'inertia' not in log            # another node's parameter: not ours to judge
    assert process.returncode == 0


def test_parameters_are_declared_with_unit_rule_and_range(rig) -> None:
    _, controller, _ = rig
    kp, rate, joint = controller.describe_parameters(['kp', 'control_rate', 'joint_name'])
    assert kp.description.endswith('[m/(rad/s)]')
    assert kp.additional_constraints == 'must be a finite number >= 0 and <= 0.001'
    assert (kp.floating_point_range[0].from_value, kp.floating_point_range[0].to_value) == \
        (0.0, 1e-3)
    assert (rate.floating_point_range[0].from_value,
            rate.floating_point_range[0].to_value) == (1.0, 2000.0)
    assert joint.type == Parameter.Type.STRING.value and not joint.floating_point_range
    assert all(controller.has_parameter(name) for name in ControllerConfig().as_dict())


def test_lockstep_answers_each_new_stamp_once_and_an_answered_one_never_again(
        ros_context, capfd) -> None:
    executor = SingleThreadedExecutor(context=ros_context)
    controller = SpeedController(context=ros_context, parameter_overrides=[
        Parameter('initial_setpoint', value=30.0), Parameter('lockstep', value=True)])
    executor.add_node(controller)
    motor = FakeMotor(ros_context, executor)          # publishes only what the test sends
    try:
        spin_until(executor, lambda: motor._states.get_subscription_count() > 0
                   and motor.node.count_publishers('valve_b/command') > 0
                   and controller._valve_b.get_subscription_count() > 0, 10.0, 'discovery')

        def state(stamp_ns: int) -> None:
            motor._states.publish(JointState(
                header=Header(stamp=Time(nanoseconds=stamp_ns).to_msg()),
                name=['rotor_joint'], position=[0.0], velocity=[10.0], effort=[0.0]))

        def answered(count: int) -> tuple[float, float]:
            spin_until(executor, lambda: len(motor.valve_b) >= count, 10.0, f'answer {count}')
            return motor.commands_after(count - 1)[0]

        state(0)
        first = answered(1)
        integral = controller.loop.pid.integral
        assert first[0] > 0.0 and first[1] == -first[0]
        state(0)                                       # the motor publishing it again
        state(5_000_000)                               # the next period: a new sample
        second = answered(2)
        assert second[0] > first[0]
        assert controller.loop.pid.integral > integral
        state(20_000_000)                              # 15 ms after the last one
        answered(3)
        deadline = time.monotonic() + 0.2              # 40 timer periods: no timer runs
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert len(motor.valve_a) == len(motor.valve_b) == 3     # one answer per new stamp
    finally:
        executor.shutdown()
        motor.node.destroy_node()
        controller.destroy_node()
    log = capfd.readouterr().err
    assert ("lockstep: joint_states 0.015 s apart, but control_rate is 200 Hz: set "
            "motor_node's publish_rate to control_rate") in log


def test_on_simulated_time_a_clock_jump_over_periods_runs_the_missed_samples(
        ros_context) -> None:
    executor = SingleThreadedExecutor(context=ros_context)
    controller = SpeedController(context=ros_context, parameter_overrides=[
        Parameter('initial_setpoint', value=30.0), Parameter('use_sim_time', value=True),
        Parameter('setpoint_rate_limit', value=0.0)])       # a constant error per sample
    executor.add_node(controller)
    motor = FakeMotor(ros_context, executor)
    clock = motor.node.create_publisher(Clock, '/clock', QOS)
    now = [1_000_000_000]

    def publish_clock(step_ns: int) -> None:
        now[0] += step_ns
        clock.publish(Clock(clock=Time(nanoseconds=now[0]).to_msg()))
    try:
        spin_until(executor, lambda: clock.get_subscription_count() > 0
                   and motor._states.get_subscription_count() > 0, 10.0, 'discovery')
        motor.speed = 10.0                          # error 20 rad/s

        def tick(step_ns: int) -> None:
            """Advance the clock and wait for the one timer call that it makes due."""
            count = len(motor.valve_a)
            publish_clock(step_ns)
            spin_until(executor, lambda: len(motor.valve_a) > count, 10.0, 'a timer call')
        tick(0)
        deadline = time.monotonic() + 10.0
        while controller.loop.pid.integral == 0.0 and time.monotonic() < deadline:
            tick(5_000_000)                         # one period at a time until feedback
        integral, count = controller.loop.pid.integral, len(motor.valve_a)
        assert integral > 0.0
        per_sample = ControllerConfig().ki * 0.005 * 20.0
        tick(20_000_000)                            # four periods at once: one timer call
        assert len(motor.valve_a) == count + 1
        assert controller.loop.pid.integral == pytest.approx(integral + 4 * per_sample,
                                                             rel=1e-9)
        # A call 2.6 ms late and the next on time: two periods, two samples (counted on
        # the calls' times they were 7.6 and 2.4 ms apart: three samples).
        tick(7_600_000)
        tick(2_400_000)
        assert controller.loop.pid.integral == pytest.approx(integral + 6 * per_sample,
                                                             rel=1e-9)
    finally:
        executor.shutdown()
        motor.node.destroy_node()
        controller.destroy_node()


def _joint_command(name: str, **arrays) -> JointState:
    return JointState(name=[name], **{key: [value] for key, value in arrays.items()})


def test_joint_commands_set_the_setpoint_and_effort_is_refused_once(rig, capfd) -> None:
    executor, controller, motor = rig
    commands = motor.node.create_publisher(
        JointState, 'joint_commands',
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    spin_until(executor, lambda: commands.get_subscription_count() > 0, 10.0,
               'the controller to subscribe joint_commands')
    motor.speed = 0.0
    # Effort only: refused, the setpoint stays; one warning however many come.
    for _ in range(20):
        commands.publish(_joint_command('rotor_joint', effort=0.3))
        pause_end = time.monotonic() + 0.02
        spin_until(executor, lambda: time.monotonic() > pause_end, 5.0, '20 ms')
    assert controller.loop.setpoint == 30.0
    # Another joint's command is not this controller's.
    commands.publish(_joint_command('wheel_joint', velocity=-3.0))
    commands.publish(_joint_command('rotor_joint', velocity=12.5))
    spin_until(executor, lambda: controller.loop.setpoint == 12.5, 10.0, 'velocity 12.5')
    # A position: the position loop's speed setpoint (the fake motor stands at 0 rad).
    commands.publish(_joint_command('rotor_joint', position=1.0, velocity=math.nan))
    expected = ControllerConfig().position_gain * 1.0
    spin_until(executor, lambda: controller.loop.setpoint == expected, 10.0,
               f'the position loop to ask for {expected} rad/s')
    # speed_setpoint takes over from the joint command.
    motor.setpoint.publish(Float64(data=-4.0))
    spin_until(executor, lambda: controller.loop.setpoint == -4.0, 10.0, 'setpoint -4')
    mark = time.monotonic() + 0.2
    spin_until(executor, lambda: time.monotonic() > mark, 5.0, '0.2 s')
    assert controller.loop.setpoint == -4.0
    log = capfd.readouterr().err
    assert log.count('effort commands are refused') == 1, log
    assert 'there is no pressure loop to follow a torque' in log
    assert "following the velocity command of 'rotor_joint'" in log
    assert "following the position command of 'rotor_joint'" in log
