"""The closed loop over DDS: motor_node and speed_controller driven by a scenario.

The two installed executables run as the user would run them (``ros2 run``), each in
its own process group; :class:`ScenarioDriver` is a node in the caller's process that
publishes ``speed_setpoint`` and ``load_torque`` and records ``joint_states`` and
``valve_a/command`` (and the motor's latest ``/diagnostics``). :func:`run_scenario` plays a
:class:`~airmotor_sim.evaluation.scenario.Scenario` in real time and returns the recording as
a :class:`~airmotor_sim.evaluation.runners.ClosedLoopResult`, so the offline figures
(:func:`~airmotor_sim.evaluation.metrics.measure_standard`) apply to it unchanged.
:func:`run_lockstep` runs the two nodes in lockstep on the motor's simulated clock.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from airmotor_sim.evaluation.runners import ClosedLoopResult
from airmotor_sim.evaluation.scenario import Scenario
from airmotor_sim.harness.processes import (
    NodeProcess,
    shipped_config,
    start_loop,
    stopped_afterwards,
)
from airmotor_sim.interfaces import (
    DIAGNOSTICS,
    JOINT_STATES,
    LOAD_TORQUE,
    MOTOR_NODE,
    SPEED_SETPOINT,
    VALVE_A_COMMAND,
    VALVE_B_COMMAND,
    fully_qualified_name,
    motor_status_name,
)

#: Deep, reliable queues on the driver's side so that no sample is dropped.
DRIVER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Setpoint and load are published again this often (s), as a user's script would.
REPUBLISH_PERIOD = 0.2
#: Longest idle wait of :func:`spin_until` before it checks its condition again, s.
SPIN_POLL_PERIOD = 0.005


def spin_until(executor: Executor, condition: Callable[[], bool], timeout: float,
               what: str) -> None:
    """Spin ``executor`` until ``condition()`` holds.

    Parameters
    ----------
    executor : Executor
        The executor to spin (one callback, or :data:`SPIN_POLL_PERIOD` s idle, at a time).
    condition : callable
        Checked before every spin.
    timeout : float
        Wall time allowed, s.
    what : str
        What is awaited, for the message.

    Raises
    ------
    TimeoutError
        If ``condition()`` does not hold within ``timeout`` s, naming ``what``.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:g} s waiting for {what}')
        executor.spin_once(timeout_sec=SPIN_POLL_PERIOD)


def motor_status_beside(node: Node) -> str:
    """Return the diagnostic status name of the motor_node in the namespace of ``node``.

    The harness's nodes and the motor they talk to share a namespace (all their topic
    names are relative); the motor's status is named after its fully qualified name.
    """
    return motor_status_name(fully_qualified_name(node.get_namespace(), MOTOR_NODE))


class ScenarioDriver:
    """A node that drives the loop's inputs and records its outputs.

    Parameters
    ----------
    context : Context
        An initialised rclpy context (its domain is the loop's).
    joint_name : str
        The joint to record from joint_states.
    use_sim_time : bool
        Take simulated time, for a motor with ``publish_clock``: :meth:`now` and the
        command receive times are then the stamp of the latest joint_states. This
        costs nothing, where following ``/clock`` would cost a callback per physics
        tick, CPU that the nodes under test need when they run faster than real time.
    """

    def __init__(self, context: Context, joint_name: str = 'rotor_joint',
                 use_sim_time: bool = False) -> None:
        self.node = Node('scenario_driver', context=context)
        self._use_sim_time = use_sim_time
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.joint_name = joint_name
        self.samples: list[tuple[float, float, float]] = []     # stamp, position, velocity
        self.commands: list[tuple[float, float]] = []           # receive time, valve_a
        self.diagnostics: dict[str, str] = {}                   # motor_node's latest
        self._motor_status = motor_status_beside(self.node)
        self._setpoint_pub = self.node.create_publisher(Float64, SPEED_SETPOINT, 10)
        self._load_pub = self.node.create_publisher(Float64, LOAD_TORQUE, 10)
        self.node.create_subscription(JointState, JOINT_STATES, self._on_joint_states,
                                      DRIVER_QOS)
        self.node.create_subscription(Float64, VALVE_A_COMMAND, self._on_command,
                                      DRIVER_QOS)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics,
                                      10)
        self.setpoint = 0.0
        self.load_torque = 0.0
        self.node.create_timer(REPUBLISH_PERIOD, self._publish)

    def now(self) -> float:
        """Return the node clock in s (simulated: the latest joint_states stamp, 0 before)."""
        if self._use_sim_time:
            return self.samples[-1][0] if self.samples else 0.0
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_joint_states(self, message: JointState) -> None:
        if self.joint_name in message.name:
            i = list(message.name).index(self.joint_name)
            stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
            self.samples.append((stamp, message.position[i], message.velocity[i]))

    def _on_command(self, message: Float64) -> None:
        self.commands.append((self.now(), message.data))

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name == self._motor_status:
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def _publish(self) -> None:
        self._setpoint_pub.publish(Float64(data=float(self.setpoint)))
        self._load_pub.publish(Float64(data=float(self.load_torque)))

    def set_inputs(self, setpoint: float | None = None, load_torque: float | None = None) -> None:
        """Change the setpoint (rad/s) and/or the load torque (N m) and publish them now."""
        if setpoint is not None:
            self.setpoint = setpoint
        if load_torque is not None:
            self.load_torque = load_torque
        self._publish()

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``condition()`` holds; raise TimeoutError naming ``what``."""
        spin_until(self.executor, condition, timeout, what)

    def wait_for_loop(self, timeout: float = 30.0, recorders: int = 0) -> None:
        """Wait until both nodes are up and connected to each other and to the driver.

        The graph must show the controller subscribed to joint_states and the motor to
        the valve commands (besides the driver's own subscriptions), the controller
        and the motor must take setpoints and loads, and joint_states and valve commands
        must arrive. ``recorders`` more subscribers of joint_states and both valve
        topics (bag recorders started beside the loop) must be there too, so that a
        recording holds the whole scenario.
        """
        node = self.node
        self.spin_until(lambda: self._setpoint_pub.get_subscription_count() > 0
                        and self._load_pub.get_subscription_count() > 0
                        and node.count_subscribers(JOINT_STATES) >= 2 + recorders
                        and node.count_subscribers(VALVE_A_COMMAND) >= 2 + recorders
                        and node.count_subscribers(VALVE_B_COMMAND) >= 1 + recorders
                        and len(self.samples) > 5 and len(self.commands) > 5,
                        timeout, 'motor_node and speed_controller'
                        + (' and the recorder' if recorders else ''))

    def mean_speed(self, seconds: float) -> float:
        """Return the mean speed (rad/s) over the last ``seconds`` of recorded stamps."""
        stamps = np.array([s[0] for s in self.samples])
        first = int(np.searchsorted(stamps, stamps[-1] - seconds))
        (t0, phi0, _), (t1, phi1, _) = self.samples[first], self.samples[-1]
        return (phi1 - phi0) / (t1 - t0) if t1 > t0 else self.samples[-1][2]

    def result(self, start: float, vanes: int, scenario: Scenario) -> ClosedLoopResult:
        """Return the recording from ``start`` (node clock, s) as a closed-loop result.

        Setpoint and load columns follow the scenario; ``u`` is the last valve_a
        command received before each joint_states stamp.
        """
        data = np.array([s for s in self.samples if s[0] >= start])
        t = data[:, 0] - start
        setpoint, load = np.zeros_like(t), np.zeros_like(t)
        for event in scenario.events:
            after = t >= event.time
            if event.setpoint is not None:
                setpoint[after] = event.setpoint
            if event.load_torque is not None:
                load[after] = event.load_torque
        times = np.array([c[0] for c in self.commands])
        values = np.array([c[1] for c in self.commands])
        index = np.clip(np.searchsorted(times, data[:, 0], side='right') - 1, 0, len(values) - 1)
        return ClosedLoopResult(t, setpoint, load, data[:, 1], data[:, 2], values[index], vanes)

    def destroy(self) -> None:
        """Stop spinning and destroy the node."""
        self.executor.shutdown()
        self.node.destroy_node()


def run_scenario(context: Context, scenario: Scenario, vanes: int = 8,
                 motor_args: Sequence[str] = (), controller_args: Sequence[str] = (),
                 use_sim_time: bool = False,
                 recorders: int = 0) -> tuple[ClosedLoopResult, dict[str, str]]:
    """Run a scenario on the two real nodes and return the recording.

    Parameters
    ----------
    context : Context
        An initialised rclpy context on the domain to use (the processes inherit
        ROS_DOMAIN_ID from the environment: they must agree).
    scenario : Scenario
        Setpoint and load changes, from rest.
    vanes : int
        N of the motor (overrides the params file).
    motor_args, controller_args : sequence of str
        Further ROS arguments of each node (``-p name:=value``).
    use_sim_time : bool
        Time the scenario on ``/clock`` (give the motor ``publish_clock`` and the
        controller ``use_sim_time`` through the arguments); else on the system clock.
    recorders : int
        Bag recorders running beside the loop: the scenario starts once they have
        subscribed too (see :meth:`ScenarioDriver.wait_for_loop`).

    Returns
    -------
    tuple
        The recording (joint_states from the first event on, times from it) and the
        motor's last /diagnostics values (empty if none arrived).

    Raises
    ------
    RuntimeError
        If the loop does not come up or a node does not stop with exit code 0 (with
        the nodes' output).
    """
    processes = start_loop(motor_args=['-p', f'vanes:={vanes}', *motor_args],
                           controller_args=controller_args)
    driver = ScenarioDriver(context, use_sim_time=use_sim_time)
    with stopped_afterwards(list(processes)):
        try:
            driver.wait_for_loop(recorders=recorders)
            result = play_scenario(driver, scenario, vanes), driver.diagnostics
        finally:
            driver.destroy()
    return result


def play_scenario(driver: ScenarioDriver, scenario: Scenario, vanes: int) -> ClosedLoopResult:
    """Play ``scenario`` through ``driver`` on a loop that is up; return the recording.

    Parameters
    ----------
    driver : ScenarioDriver
        Connected to the loop (:meth:`ScenarioDriver.wait_for_loop` has returned).
    scenario : Scenario
        Setpoint and load changes, timed from now on the driver's clock.
    vanes : int
        N of the motor, for the result.

    Returns
    -------
    ClosedLoopResult
        joint_states from the first event on, times from it; ``driver.commands`` keeps
        every valve_a command with its receive time.
    """
    start = driver.now()
    for event in scenario.events:
        driver.spin_until(lambda: driver.now() - start >= event.time,
                          event.time + 10.0, f'the event at {event.time:g} s')
        driver.set_inputs(event.setpoint, event.load_torque)
    driver.spin_until(lambda: driver.samples[-1][0] - start >= scenario.duration,
                      scenario.duration + 10.0, 'the end of the scenario')
    return driver.result(start, vanes, scenario)


@dataclass(frozen=True)
class LockstepRun:
    """A lockstep closed loop as recorded from joint_states.

    Attributes
    ----------
    states : list of tuple
        (stamp ns, position rad, velocity rad/s, effort N m) of each published state,
        in order, a state published again (while the motor waited for its first
        answer) kept once.
    wall_time : float
        Wall time in s from the first state to the last.
    outputs : dict of str to str
        What each node printed.
    """

    states: list[tuple[int, float, float, float]]
    wall_time: float
    outputs: dict[str, str]

    def result(self, setpoint: float, vanes: int) -> ClosedLoopResult:
        """Return the run as a closed-loop result (valve output not recorded: zeros)."""
        data = np.array(self.states, dtype=float)
        t = data[:, 0] * 1e-9
        return ClosedLoopResult(t, np.full_like(t, setpoint), np.zeros_like(t), data[:, 1],
                                data[:, 2], np.zeros_like(t), vanes)


def run_lockstep(context: Context, duration: float, setpoint: float,
                 real_time_factor: float = 0.0, rate: float = 200.0,
                 timeout: float = 60.0, motor_args: Sequence[str] = ()) -> LockstepRun:
    """Run motor_node and speed_controller in lockstep from rest and record joint_states.

    The motor starts first and waits for a controller; once the driver here
    receives from it, the controller starts, with ``setpoint`` as its initial
    setpoint, so that the inputs are the same in every run and the driver misses
    no state. The motor publishes at ``rate`` and the controller controls at
    ``rate`` (lockstep needs both equal).

    Parameters
    ----------
    context : Context
        An initialised rclpy context on the domain to use.
    duration : float
        Simulated time to record, s.
    setpoint : float
        Speed setpoint, rad/s.
    real_time_factor : float
        The motor's pace (0: as fast as the controller answers).
    rate : float
        publish_rate of the motor and control_rate of the controller, Hz.
    timeout : float
        Wall time allowed for the run, s.
    motor_args : sequence of str
        Further ROS arguments of the motor (``-p name:=value``: sensor models ...).

    Returns
    -------
    LockstepRun
        The states and the nodes' output.

    Raises
    ------
    RuntimeError
        If the run does not complete in time or a node does not exit with code 0.
    """
    node = Node('lockstep_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    states: list[tuple[int, float, float, float]] = []
    arrivals: list[float] = []

    def on_state(message: JointState) -> None:
        stamp = Time.from_msg(message.header.stamp).nanoseconds
        if not states or stamp > states[-1][0]:
            states.append((stamp, message.position[0], message.velocity[0], message.effort[0]))
            arrivals.append(time.monotonic())
    subscription = node.create_subscription(JointState, JOINT_STATES, on_state, DRIVER_QOS)
    motor = NodeProcess('motor_node', [
        '--params-file', str(shipped_config('motor.yaml')), '-p', 'publish_clock:=true',
        '-p', 'lockstep:=true', '-p', f'real_time_factor:={real_time_factor!r}',
        '-p', f'publish_rate:={rate!r}', *motor_args])
    processes = [motor]
    end = round(duration * 1e9)
    deadline = time.monotonic() + timeout
    with stopped_afterwards(processes) as outputs:
        try:
            spin_until(executor, lambda: subscription.get_publisher_count() > 0, timeout,
                       'motor_node')
            processes.append(NodeProcess('speed_controller', [
                '--params-file', str(shipped_config('speed_controller.yaml')),
                '-p', 'lockstep:=true', '-p', f'initial_setpoint:={setpoint!r}',
                '-p', f'control_rate:={rate!r}']))
            spin_until(executor, lambda: bool(states) and states[-1][0] >= end,
                       deadline - time.monotonic(), f'{duration:g} s of lockstep joint_states')
        finally:
            executor.shutdown()
            node.destroy_node()
    kept = [s for s in states if s[0] <= end]
    return LockstepRun(kept, arrivals[len(kept) - 1] - arrivals[0], outputs)
