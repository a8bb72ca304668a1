"""A node that floods motor_node with valve commands and keeps its diagnostics reports.

The load of the command-flood and sim-time benchmarks (bench/flood.py, bench/sim_time.py):
valve commands at a chosen rate per topic from a thread of its own, and the figures the
motor reports over that window on /diagnostics.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64

from airmotor_sim.harness.dds_loop import motor_status_beside
from airmotor_sim.interfaces import DIAGNOSTICS, VALVE_A_COMMAND, VALVE_B_COMMAND

#: Valve openings held during the quiet window and the flood, m.
OPEN = (0.002, -0.002)


class Flooder:
    """Publishes valve commands and keeps the motor's diagnostics reports."""

    def __init__(self, context: Context) -> None:
        self.node = Node('flood_bench', context=context)
        self.reports: list[dict[str, str]] = []
        self._motor_status = motor_status_beside(self.node)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_report, 10)
        self.valves = [self.node.create_publisher(Float64, topic, 10)
                       for topic in (VALVE_A_COMMAND, VALVE_B_COMMAND)]
        self.messages = [Float64(data=value) for value in OPEN]
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def _on_report(self, message: DiagnosticArray) -> None:
        self.reports.extend({kv.key: kv.value for kv in s.values} for s in message.status
                            if s.name == self._motor_status)

    def publish(self) -> None:
        for valve, message in zip(self.valves, self.messages):
            valve.publish(message)

    def run(self, seconds: float, rate: float) -> tuple[int, float, int, float, float]:
        """Publish at ``rate`` per topic for ``seconds``.

        Returns
        -------
        tuple
            Ticks run, ticks due, late ticks, dropped simulated time (s), and the
            commands per second actually sent on each topic.
        """
        stop = threading.Event()
        sent = [0]

        def loop() -> None:
            period, due = 1.0 / rate, time.monotonic()
            while not stop.is_set():
                self.publish()
                sent[0] += 1
                due += period
                delay = due - time.monotonic()
                if delay > 1e-3:
                    time.sleep(delay)
        wait_for_report(self.reports)
        first = self.reports[-1]
        start = time.monotonic()
        thread = threading.Thread(target=loop, daemon=True)
        thread.start()
        time.sleep(seconds)
        wait_for_report(self.reports)
        last = self.reports[-1]
        stop.set()
        thread.join()
        ticks = int(last['ticks']) - int(first['ticks'])
        due = ((float(last['clock time of the state [s]'])
                - float(first['clock time of the state [s]']))
               * float(last['loop rate setting [Hz]']))
        late = int(last['late ticks']) - int(first['late ticks'])
        dropped = float(last['dropped time [s]']) - float(first['dropped time [s]'])
        return ticks, due, late, dropped, sent[0] / (time.monotonic() - start)

    def destroy(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.spinner.join(timeout=5.0)


def wait_for_report(reports: list, timeout: float = 30.0) -> None:
    """Wait for the next diagnostics report."""
    count, deadline = len(reports), time.monotonic() + timeout
    while len(reports) == count:
        if time.monotonic() > deadline:
            raise TimeoutError('no /diagnostics from motor_node')
        time.sleep(0.01)
