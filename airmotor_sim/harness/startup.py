"""How long motor_node takes to go live, and whether it then publishes without a gap.

:func:`measure_start` starts the installed executable as ``ros2 run`` would, with a
subscriber of ``joint_states`` already in the graph, and takes the time from the start
of the process to the first joint_states received, then the largest interval between
consecutive joint_states stamps over the next seconds. Used by ``bench/startup.py`` and
``test/test_startup.py`` (a cold start has an empty kernel cache: ``NUMBA_CACHE_DIR``
set to an empty directory).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Mapping, Sequence

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.harness.dds_loop import DRIVER_QOS, spin_until
from airmotor_sim.interfaces import JOINT_STATES


@dataclass(frozen=True)
class StartTimes:
    """One start of motor_node.

    Attributes
    ----------
    first_state : float
        Wall time in s from the start of the process to the first joint_states received.
    largest_gap : float
        Largest interval in s between consecutive joint_states stamps in the watched
        window after the first.
    states : int
        joint_states received in that window.
    output : str
        What the node printed.
    """

    first_state: float
    largest_gap: float
    states: int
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
        Wall time in s to watch the stamps after the first joint_states.
    timeout : float
        Longest wall time in s to wait for the first joint_states.

    Returns
    -------
    StartTimes
        The figures and the node's output (it is stopped with SIGINT, exit code 0).

    Raises
    ------
    RuntimeError
        If the node does not stop cleanly, or no joint_states come within ``timeout``.
    """
    node = Node('start_watcher', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    arrivals: list[tuple[float, int]] = []          # (monotonic s, stamp ns)
    node.create_subscription(JointState, JOINT_STATES, lambda m: arrivals.append(
        (time.monotonic(), Time.from_msg(m.header.stamp).nanoseconds)), DRIVER_QOS)
    try:
        start = time.monotonic()
        motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                           *ros_args], env=env)
        try:
            spin_until(executor, lambda: bool(arrivals), timeout, 'the first joint_states')
            first = arrivals[0][0]
            spin_until(executor, lambda: time.monotonic() > first + watch, watch + 5.0,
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
    stamps = [stamp for arrival, stamp in arrivals if arrival <= first + watch]
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])]
    return StartTimes(first - start, max(gaps, default=float('inf')), len(stamps), output)
