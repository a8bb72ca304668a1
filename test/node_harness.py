"""Test-side ROS helpers: a probe node that talks to motor_node, and condition waits.

:func:`spin_until` is the package's (:mod:`airmotor_sim.harness.dds_loop`), re-exported.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64

from airmotor_sim.driver.loop_clock import MAX_CATCH_UP
from airmotor_sim.harness.dds_loop import motor_status_beside, spin_until

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Deep queues on the probe's side, so a slow test loop does not drop 1 kHz samples.
DEEP_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def stamp_seconds(message) -> float:
    """Return a message's header stamp in s."""
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


class Probe:
    """A node that records the motor's outputs and publishes its inputs.

    Parameters
    ----------
    context : rclpy.context.Context
        The test's context.
    executor : Executor
        The executor the probe is added to (and that the test spins).
    """

    def __init__(self, context, executor: Executor) -> None:
        self.node = Node('probe', context=context)
        self.executor = executor
        self.joint_states: list[JointState] = []
        self.pressure_a: list[FluidPressure] = []
        self.pressure_b: list[FluidPressure] = []
        self.diagnostics: list[DiagnosticArray] = []
        node = self.node
        node.create_subscription(JointState, 'joint_states', self.joint_states.append, DEEP_QOS)
        node.create_subscription(FluidPressure, 'chamber_a/pressure', self.pressure_a.append,
                                 DEEP_QOS)
        node.create_subscription(FluidPressure, 'chamber_b/pressure', self.pressure_b.append,
                                 DEEP_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, QOS)
        self._valve_a = node.create_publisher(Float64, 'valve_a/command', QOS)
        self._valve_b = node.create_publisher(Float64, 'valve_b/command', QOS)
        self._load = node.create_publisher(Float64, 'load_torque', QOS)
        self._hold: tuple[float, float] | None = None
        self._hold_timer = node.create_timer(0.05, self._repeat)
        executor.add_node(node)

    def hold(self, valve_a: float | None, valve_b: float | None = None) -> None:
        """Publish the valve commands now and every 50 ms (None: stop publishing)."""
        self._hold = None if valve_a is None else (valve_a, valve_b)
        self._repeat()

    def publish(self, valve_a: float, valve_b: float) -> None:
        """Publish one command on each valve topic."""
        self._valve_a.publish(Float64(data=float(valve_a)))
        self._valve_b.publish(Float64(data=float(valve_b)))

    def _repeat(self) -> None:
        if self._hold is not None:
            self.publish(*self._hold)

    def load_torque(self, value: float, timeout: float = 10.0) -> None:
        """Publish a load torque once the motor subscribes it (it holds until the next)."""
        spin_until(self.executor, lambda: self._load.get_subscription_count() > 0, timeout,
                   'the motor to subscribe load_torque')
        self._load.publish(Float64(data=value))

    def wait_for_subscribers(self, timeout: float = 10.0) -> None:
        """Wait until the motor subscribes the valve and load topics (discovery done)."""
        spin_until(self.executor, lambda: all(
            p.get_subscription_count() > 0 for p in (self._valve_a, self._valve_b, self._load)),
            timeout, 'motor_node to subscribe the valve and load topics')

    def spin_for(self, seconds: float) -> None:
        """Spin the executor for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def wait_for_silence(self, messages: list, seconds: float, timeout: float,
                         what: str) -> None:
        """Spin until ``messages`` has not grown for ``seconds``.

        Messages already in flight when a publisher stops may arrive late on a
        loaded machine; this waits them out instead of guessing a delay.

        Raises
        ------
        AssertionError
            If no window of ``seconds`` without a message came within ``timeout``.
        """
        deadline = time.monotonic() + timeout
        while True:
            count = len(messages)
            self.spin_for(seconds)
            if len(messages) == count:
                return
            assert time.monotonic() < deadline, f'timed out waiting for {what}'

    def now(self) -> float:
        """Return the probe's clock in s (the system clock, as the motor's)."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def wait_for_samples(self, seconds: float, timeout: float = 30.0) -> list[JointState]:
        """Return the joint_states stamped within the next ``seconds`` from now.

        Selected by stamp, not by arrival, so a backlog of older messages in the
        probe's queue does not shift the window.
        """
        start = self.now()
        end = start + seconds
        spin_until(self.executor, lambda: bool(self.joint_states)
                   and stamp_seconds(self.joint_states[-1]) >= end, timeout,
                   f'{seconds:g} s of joint_states')
        return [m for m in self.joint_states if start <= stamp_seconds(m) <= end]

    def mean_speed(self, seconds: float) -> float:
        """Return the mean rotor speed in rad/s over the next ``seconds`` of stamps.

        Intervals between samples longer than the motor's catch-up bound are left
        out: a test process stalled by a loaded machine makes the motor drop that
        time (by design), which is not what a speed comparison is about.
        """
        samples = self.wait_for_samples(seconds)
        stamps = np.array([stamp_seconds(m) for m in samples])
        positions = np.array([m.position[0] for m in samples])
        kept = np.diff(stamps) < 0.8 * MAX_CATCH_UP
        return float(np.diff(positions)[kept].sum() / np.diff(stamps)[kept].sum())

    def latest_diagnostics(self, condition: Callable, timeout: float, what: str):
        """Spin until a /diagnostics status of the motor satisfies ``condition``; return
        the newest that does (of those received so far)."""
        found = []
        name = motor_status_beside(self.node)

        def check() -> bool:
            for array in reversed(self.diagnostics):
                for status in array.status:
                    if status.name == name and condition(status):
                        found.append(status)
                        return True
            self.diagnostics.clear()
            return False
        spin_until(self.executor, check, timeout, what)
        return found[0]


def diagnostic_values(status) -> dict[str, str]:
    """Return a DiagnosticStatus's key/value pairs as a dict."""
    return {kv.key: kv.value for kv in status.values}


def periods_per_revolution(angles: Sequence[float], values: Sequence[float],
                           points_per_revolution: int = 256) -> float:
    """Return the strongest periodicity of ``values`` over the rotor angle, per revolution.

    Analysed over the angle rather than the stamps: a chamber's pressure ripple is a
    function of the rotor angle, so gaps in the stamps (time the motor dropped on a
    loaded machine) and small speed changes do not move the peak. A linear trend is
    removed first, so a slow drift does not win over the ripple.
    """
    grid = np.arange(angles[0], angles[-1], 2.0 * np.pi / points_per_revolution)
    signal_ = np.interp(grid, angles, values)
    signal_ = signal_ - np.polyval(np.polyfit(grid, signal_, 1), grid)
    spectrum = np.abs(np.fft.rfft(signal_ * np.hanning(len(grid))))
    spectrum[0] = 0.0
    return float(np.fft.rfftfreq(len(grid), 1.0 / points_per_revolution)[np.argmax(spectrum)])


