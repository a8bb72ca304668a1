"""The motor behind ros2_control's topic-based hardware interface, without ros2_control.

The installed motor_node and speed_controller run as processes with the shipped params
files; ``ros2_control_standin.py`` (a process too) behaves like controller_manager with
JointStateTopicSystem and forward command controllers at 100 Hz. The test sends the
controllers' commands (std_msgs/Float64MultiArray, as a user does) and records what the
motor publishes and what the plugin sends.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.evaluation.metrics import step_figures
from airmotor_sim.evaluation.runners import ClosedLoopResult
from airmotor_sim.evaluation.scenario import TARGETS
from airmotor_sim.harness.processes import shipped_config, start_loop, stop_process_group
from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.ros.launch_config import robot_description

STANDIN = Path(__file__).resolve().parent / 'ros2_control_standin.py'
#: The command interfaces of the shipped description, in its order.
SHIPPED_INTERFACES = tuple(
    c.get('name') for c in ET.fromstring(robot_description(
        shipped_config('motor.yaml').parent, str(shipped_config('motor.yaml')), ''))
    .findall('ros2_control/joint/command_interface'))
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
CONTROLLER = ControllerConfig()
JOINT = CONTROLLER.joint_name
#: How long a settled speed must hold, s (step_figures' steady-state window).
SETTLE_HOLD = 0.3


def _stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


class Rig:
    """The two nodes, the stand-in and a probe node in the test's process."""

    def __init__(self, context, executor, interfaces: list[str], standin_args: list[str],
                 controller_args: list[str]) -> None:
        self.executor = executor
        self._outputs: dict[str, tuple[int, str]] | None = None
        self.node = Node('probe', context=context)
        executor.add_node(self.node)
        self.states: list[JointState] = []
        self.commands: list[JointState] = []
        self.node.create_subscription(JointState, 'joint_states', self.states.append, DEEP)
        self.node.create_subscription(JointState, 'joint_commands', self.commands.append, DEEP)
        self._controllers = {
            interface: self.node.create_publisher(
                Float64MultiArray, f'{interface}_controller/commands', 10)
            for interface in interfaces}
        self.load = self.node.create_publisher(Float64, 'load_torque', 10)
        self.motor, self.controller = start_loop(controller_args=controller_args)
        self.standin = subprocess.Popen(
            [sys.executable, '-P', str(STANDIN), '--ros-args',
             '-p', f'command_interfaces:={interfaces!r}', *standin_args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        node = self.node
        try:
            # Everyone in everyone's graph: joint_states read by the probe, the
            # controller and the stand-in; joint_commands by the probe and the controller;
            # the probe's commands and load by their readers (a volatile message sent
            # before discovery is lost).
            self.spin_until(lambda: len(self.states) > 10 and len(self.commands) > 10
                            and node.count_subscribers('/joint_states') >= 3
                            and node.count_subscribers('/joint_commands') >= 2
                            and node.count_publishers('/valve_a/command') >= 1
                            and all(p.get_subscription_count() > 0
                                    for p in (*self._controllers.values(), self.load)),
                            30.0,
                            'the motor, the controller and the stand-in')
        except TimeoutError as exc:
            raise RuntimeError(f'{exc}: {self.stop()}') from None

    def spin_until(self, condition, timeout: float, what: str) -> None:
        spin_until(self.executor, condition, timeout, what)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        self.spin_until(lambda: time.monotonic() > deadline, seconds + 5.0, f'{seconds} s')

    def command(self, interface: str, value: float) -> float:
        """Send a controller command; return the stamp of the first joint command with it."""
        mark = len(self.commands)
        self._controllers[interface].publish(Float64MultiArray(data=[value]))
        found: list[float] = []

        def arrived() -> bool:
            for message in self.commands[mark:]:
                values = getattr(message, interface)
                if values and values[0] == value:
                    found.append(_stamp(message))
                    return True
            return False
        self.spin_until(arrived, 10.0, f'the plugin to send {interface} {value}')
        return found[0]

    def settle(self, t0: float, previous: float, target: float) -> None:
        """Wait until the speed, stepped from ``previous`` to ``target`` at ``t0``, has
        been within the speed loop's band and steady-state error for its hold time."""
        checked = [0.0]

        def settled() -> bool:
            # The figures of a growing record: at most ten times a second.
            if time.monotonic() - checked[0] < 0.1:
                return False
            checked[0] = time.monotonic()
            t1 = _stamp(self.states[-1])
            if t1 - t0 < 2 * SETTLE_HOLD:
                return False
            figures = step_figures(self.result(), t0, t1, previous, target,
                                   hold=SETTLE_HOLD)
            return (figures.settling_time <= (t1 - t0) - SETTLE_HOLD
                    and abs(figures.steady_state_error) <= TARGETS['steady_state_error'])
        self.spin_until(settled, 10.0, f'the speed to settle at {target:g} rad/s')

    def wait_for_states_until(self, stamp: float) -> None:
        self.spin_until(lambda: _stamp(self.states[-1]) >= stamp, 30.0,
                        f'joint_states up to {stamp:.3f}')

    def result(self) -> ClosedLoopResult:
        t = np.array([_stamp(m) for m in self.states])
        phi = np.array([m.position[0] for m in self.states])
        omega = np.array([m.velocity[0] for m in self.states])
        zeros = np.zeros_like(t)
        return ClosedLoopResult(t, zeros, zeros, phi, omega, zeros, vanes=8)

    def stop(self) -> dict[str, tuple[int, str]]:
        """Stop the processes (once; again returns the same) and the probe."""
        if self._outputs is None:
            self._outputs = {'standin': stop_process_group(self.standin)[:2]}
            for process in (self.motor, self.controller):
                self._outputs[process.name] = process.stop()
            self.executor.remove_node(self.node)
            self.node.destroy_node()
        return self._outputs


def _rig(ros_context, executor, request, interfaces=SHIPPED_INTERFACES,
         standin_args=(), controller_args=()):
    rig = Rig(ros_context, executor, list(interfaces), list(standin_args),
              list(controller_args))
    request.addfinalizer(rig.stop)
    return rig


def test_velocity_commands_reach_and_hold_within_the_speed_controllers_targets(
        ros_context, executor, request) -> None:
    # The shipped configuration: velocity and position declared, a velocity controller.
    assert SHIPPED_INTERFACES == ('velocity', 'position')
    threshold = CONTROLLER.trigger_joint_command_threshold
    rig = _rig(ros_context, executor, request,
               standin_args=['-p', f'trigger_joint_command_threshold:={threshold}'])
    rig.spin_for(0.5)
    previous = 0.0
    for value in (30.0, -20.0):
        t0 = rig.command('velocity', value)
        # Reached and held: within +-2 % and the speed loop's steady-state error for its
        # hold time. How fast is the offline tests' (test_evaluation_runners.py) and the bench's:
        # over DDS on a shared machine it follows the machine's load (README, "Tuning and
        # figures"), so the test waits for the condition.
        rig.settle(t0, previous, value)
        figures = step_figures(rig.result(), t0, _stamp(rig.states[-1]), previous, value)
        print(f'{previous:g} -> {value:g} rad/s through the plugin: {figures}')
        previous = value
    stop = rig.command('velocity', 0.0)
    rig.wait_for_states_until(stop + 1.0)
    result = rig.result()
    late = result.t >= stop + 0.7
    assert np.ptp(result.phi[late]) < 0.05                            # at rest again
    # The position interface is declared but unclaimed (NaN): the plugin sends in every
    # cycle, at rest too.
    recent = [_stamp(m) for m in rig.commands if _stamp(m) >= stop + 0.5]
    assert len(recent) >= 30 and all(math.isnan(m.position[0]) for m in rig.commands)
    outputs = rig.stop()
    assert all(code == 0 for code, _ in outputs.values()), outputs
    assert 'following the velocity command' in outputs['speed_controller'][1]


def test_position_commands_settle_through_the_cascaded_position_loop(
        ros_context, executor, request) -> None:
    rig = _rig(ros_context, executor, request, ['position'])
    tolerance = CONTROLLER.position_tolerance + 1e-3
    for target in (6.0, 5.0):
        t0 = rig.command('position', target)

        def settled() -> bool:
            recent = [m for m in rig.states[-30:] if _stamp(m) > t0]
            return (len(recent) == 30 and all(m.velocity[0] == 0.0 for m in recent)
                    and abs(recent[-1].position[0] - target) <= tolerance)
        # At rest (stuck) within the tolerance for 0.3 s: offline that takes 1.1-1.2 s
        # and 0.3 s; over DDS on a loaded machine the last creep near the target can
        # take longer.
        rig.spin_until(settled, 10.0, f'the rotor to come to rest at {target} rad')
        result = rig.result()
        window = result.t >= t0
        error = result.phi[window] - target
        # Overshoot at most 10 % of the step, the speed loop's target (none offline; a
        # loaded machine delays the feedback).
        direction = math.copysign(1.0, error[0]) * -1.0
        assert np.max(error * direction) <= 0.1 * abs(error[0])
        outside = np.nonzero(np.abs(error) > 0.02)[0]
        # Offline it is within 2 cm after about 1 s; the bound leaves room for a loaded
        # machine's late feedback.
        assert result.t[window][outside[-1] + 1] - t0 <= 6.0


def test_a_held_command_with_a_silent_plugin_holds_and_a_push_wakes_the_plugin(
        ros_context, executor, request) -> None:
    # Position only, threshold above the position loop's tolerance: once the rotor is
    # within it, |state - command| <= threshold and the plugin stops sending.
    # joint_command_timeout 1 s: a stand-in starved for 0.2 s on a loaded machine
    # would otherwise count as dead, which is not what this test is about.
    threshold, timeout = 0.05, 1.0
    rig = _rig(ros_context, executor, request, ['position'],
               ['-p', f'trigger_joint_command_threshold:={threshold}'],
               ['-p', f'trigger_joint_command_threshold:={threshold}',
                '-p', f'joint_command_timeout:={timeout}'])
    t0 = rig.command('position', 3.0)
    rig.spin_until(lambda: len(rig.commands) > 0 and _stamp(rig.states[-1])
                   > _stamp(rig.commands[-1]) + 2.0, 20.0, 'the plugin to fall silent')
    silent_from = _stamp(rig.commands[-1])
    assert silent_from > t0
    # Silent for far longer than joint_command_timeout: the command holds.
    rig.wait_for_states_until(silent_from + 5 * timeout)
    held = rig.result()
    quiet = held.t > silent_from
    assert np.all(np.abs(held.phi[quiet] - 3.0) <= threshold)
    assert np.max(np.abs(held.omega[quiet][-50:])) == 0.0                   # stuck
    # A load beyond stiction pushes the rotor off: the plugin sends again, and the held
    # command brings the rotor back against the load.
    mark, pushed_from = len(rig.commands), len(rig.states)
    rig.load.publish(Float64(data=-2.0))
    # The plugin was silent for seconds: any command now is the push's. How many it
    # sends depends on how long the rotor stays beyond the threshold.
    try:
        rig.spin_until(lambda: len(rig.commands) > mark, 10.0, 'the plugin to send again')
    except TimeoutError as exc:
        phi = [m.position[0] for m in rig.states[pushed_from:]]
        raise AssertionError(f'{exc}: the rotor went from {phi[0]:.4f} down to {min(phi):.4f} '
                             f'rad and ended at {phi[-1]:.4f} rad; {rig.stop()}') from None
    rig.spin_for(2.0)
    pushed = rig.result()
    assert np.min(pushed.phi) < 3.0 - threshold                              # it moved
    assert abs(pushed.phi[-1] - 3.0) <= threshold
    rig.load.publish(Float64(data=0.0))
    outputs = rig.stop()
    assert 'lost' not in outputs['speed_controller'][1]


def test_a_killed_controller_manager_makes_the_motor_stop(ros_context, executor,
                                                          request) -> None:
    rig = _rig(ros_context, executor, request)
    rig.command('velocity', 30.0)
    rig.spin_until(lambda: rig.states[-1].velocity[0] > 25.0, 10.0, 'the motor to run')
    killed = time.time()
    rig.standin.send_signal(signal.SIGKILL)
    rig.standin.wait()
    rig.wait_for_states_until(killed + 2.5)
    result = rig.result()
    # Stopped: less than 0.05 rad travelled in the second from 1.5 s after the kill
    # (the speed loop holds speed 0; a breakaway blip of the stuck rotor moves it by
    # a hundredth of that).
    after = result.t >= killed + 1.5
    assert np.ptp(result.phi[after]) < 0.05
    assert result.t[after][-1] - result.t[after][0] > 0.9
    outputs = rig.stop()
    log = outputs['speed_controller'][1]
    assert log.count("joint_commands for 'rotor_joint' lost") == 1, log
