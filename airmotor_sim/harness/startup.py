"""How long motor_node takes to go live, and whether it then publishes without a gap.

:func:`measure_start` starts the installed executable as ``ros2 run`` would, with a
subscriber of ``joint_states`` and ``/diagnostics`` already in the graph, and takes the
time from the start of the process to the first joint_states received, then the largest
interval between consecutive joint_states stamps over the next seconds. On a cold cache
a node goes live on the plain-Python kernels and switches to the compiled ones once a
background process has compiled them (:mod:`airmotor_sim.driver.warmup`): the watch goes
on until its diagnostics say ``kernels: compiled``, and the interval of the stamps across
the switch is taken apart. Used by ``bench/startup.py`` and ``test/test_startup.py`` (a cold start
has an empty kernel cache: ``NUMBA_CACHE_DIR`` set to an empty directory).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from airmotor_sim.driver.warmup import KERNELS_COMPILED, KERNELS_COMPILING, KERNELS_LOADING
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.harness.dds_loop import DRIVER_QOS, spin_until
from airmotor_sim.interfaces import DIAGNOSTICS, JOINT_STATES

#: The node's log line as it goes live, with its time (rcutils' default format).
READY = re.compile(r'\[(\d+\.\d+)\] \[[^\]]*\]: air motor ready')
#: The node's log line at the switch to the compiled kernels, with the time of the tick
#: before it (the clock of the stamps).
SWITCHED = re.compile(r'kernels: compiled from now on \(loaded in ([0-9.]+) s, switched '
                      r'between two ticks, after the tick at ([0-9]+) ns\)')


@dataclass(frozen=True)
class StartTimes:
    """One start of motor_node.

    Attributes
    ----------
    live : float or None
        Wall time in s from the start of the process to the node's line ``air motor
        ready``, as it goes live (None: no such line in the log's default format). The
        first joint_states can come up to 3 s later, when the node's new participant
        learns of the subscriber's only from that one's next periodic announcement (Fast
        DDS's default period 3 s; docs/performance.md).
    first_state : float
        Wall time in s from the start of the process to the first joint_states received.
    largest_gap : float
        Largest interval in s between consecutive joint_states stamps in the watched
        window after the first.
    states : int
        joint_states received in that window.
    compiled : float or None
        Wall time in s from the start of the process to the first diagnostics that said
        ``kernels: compiled`` (None: none in the window).
    switch_gap : float or None
        The interval in s between the joint_states stamps before and after the switch to
        the compiled kernels (None: no switch logged in the window).
    kernels : tuple of str
        The diagnostics' ``kernels`` in the order they came, each once.
    load_gap : float or None
        The largest interval in s between joint_states stamps while the node loaded the
        compiled kernels (beside its running loop, just before the switch; None: no
        switch logged).
    stamps : tuple of int
        The joint_states stamps in ns of the window, in the order they came.
    switch_stamp : int or None
        The time in ns of the node's last tick before the switch, on the clock of the
        stamps (None: no switch logged).
    output : str
        What the node printed.
    """

    live: float | None
    first_state: float
    largest_gap: float
    states: int
    compiled: float | None
    switch_gap: float | None
    kernels: tuple[str, ...]
    load_gap: float | None
    stamps: tuple[int, ...]
    switch_stamp: int | None
    output: str


def measure_start(context: Context, ros_args: Sequence[str] = (),
                  env: Mapping[str, str] | None = None, watch: float = 2.0,
                  timeout: float = 120.0) -> StartTimes:
    """Start motor_node (config/motor.yaml), time its first joint_states, watch for gaps.

    Parameters
    ----------
    context : Context
        An initialised rclpy context on the node's domain.
    ros_args : sequence of str
        Further ROS arguments of the node.
    env : mapping, optional
        Environment variables for the node (``NUMBA_CACHE_DIR``).
    watch : float
        Wall time in s to watch the stamps after the first joint_states, and after the
        diagnostics said ``kernels: compiled`` (where the node compiles).
    timeout : float
        Longest wall time in s to wait for the first joint_states, and then for the
        compiled kernels.

    Returns
    -------
    StartTimes
        The figures and the node's output (it is stopped with SIGINT, exit code 0).

    Raises
    ------
    RuntimeError
        If the node does not stop cleanly, no joint_states come within ``timeout``, or
        the kernels are neither compiled nor plain Python for good within ``timeout``.
    """
    node = Node('start_watcher', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    arrivals: list[tuple[float, int]] = []          # (monotonic s, stamp ns)
    kernels: list[tuple[float, str]] = []           # (monotonic s, diagnostics' kernels)
    node.create_subscription(JointState, JOINT_STATES, lambda m: arrivals.append(
        (time.monotonic(), Time.from_msg(m.header.stamp).nanoseconds)), DRIVER_QOS)
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, lambda m: kernels.extend(
        (time.monotonic(), value.value) for status in m.status for value in status.values
        if value.key == 'kernels'), 10)

    def settled() -> bool:
        """The kernels are compiled, or plain Python for good (numba absent, no cache)."""
        return bool(kernels) and kernels[-1][1] not in (KERNELS_LOADING, KERNELS_COMPILING)
    try:
        start, start_wall = time.monotonic(), time.time()
        motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                           *ros_args], env=env)
        try:
            spin_until(executor, lambda: bool(arrivals), timeout, 'the first joint_states')
            first = arrivals[0][0]
            spin_until(executor, settled, timeout, 'the compiled kernels')
            end = max(first, kernels[-1][0]) + watch
            spin_until(executor, lambda: time.monotonic() > end, end - time.monotonic() + 5.0,
                       f'{watch:g} s of joint_states')
        except TimeoutError as exc:
            raise RuntimeError(f'{exc}\n{motor.stop()[1]}') from None
        finally:
            code, output = motor.stop()
        if code != 0:
            raise RuntimeError(f'motor_node stopped with exit code {code}:\n{output}')
    finally:
        executor.shutdown()
        node.destroy_node()
    stamps = [stamp for arrival, stamp in arrivals if arrival <= end]
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])]
    compiled = next((at - start for at, value in kernels if value == KERNELS_COMPILED), None)
    switched = SWITCHED.search(output)
    switch_gap = switch_stamp = load_gap = None
    if switched and stamps:
        switch_stamp = int(switched.group(2))
        switch_gap = next(((b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])
                           if b > switch_stamp), None)
        loading = switch_stamp - round(float(switched.group(1)) * 1e9)
        load_gap = max(((b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])
                        if b >= loading and a <= switch_stamp), default=None)
    ready = READY.search(output)
    live = float(ready.group(1)) - start_wall if ready else None
    return StartTimes(live, first - start, max(gaps, default=float('inf')), len(stamps), compiled,
                      switch_gap, tuple(dict.fromkeys(value for _, value in kernels)),
                      load_gap, tuple(stamps), switch_stamp, output)
