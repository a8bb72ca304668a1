"""Benchmarks 3 and 4 of issue 7: motor_node in real time, alone and four at once.

Runs the installed ``motor_node`` as a process (config/motor.yaml, valves +2 mm / -2 mm
commanded at 50 Hz from this process) and measures, over a window of ``--seconds``:

- late ticks (interval > 1.5 periods) as a fraction of ticks, and the 99th-percentile
  tick interval, from the node's /diagnostics;
- drift of simulated time against the node clock: the change of the node-clock time of
  the last tick minus the change of the simulated time, both from /diagnostics;
- CPU share of one core (user + system time from /proc) and peak RSS (VmHWM) of the
  node process, beside the baseline of the same run: the CPU the physics alone costs
  (the offline integrator advancing 1 ms ticks, in this process);
- the joint_states rate seen by a subscriber in this process;
- the latency from a valve command to the first joint_states that reflects it: after
  ``~/reset`` (rotor at rest, both chambers at exhaust pressure, drive torque exactly 0)
  valve A is opened and the first joint_states with a non-zero effort ends the trial.
  At the default 100 Hz publishing, this includes the wait for the next publication
  slot (up to 10 ms); the 1000 Hz row shows the latency of the loop itself.

Rows: the defaults (N = 8), N = 16, publish_rate 1000 Hz, physics_priority 50
(SCHED_FIFO), and four namespaced nodes at once (scaling on this 2-core machine), at
the defaults and with physics_priority 50. Targets: drift <= 1 ms over 60 s, CPU <= 25 % of
a core, received rate within 1 % of publish_rate, command latency p99 <= 5 ms, four
nodes with under 1 % late ticks.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/realtime.py [--seconds 60] [--trials 50] [--output out/bench/realtime.csv]
"""

from __future__ import annotations

import argparse
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from airmotor_sim.harness.processes import stop_process_group
from airmotor_sim.offline.benchmarking import (
    machine,
    print_table,
    process_cpu_seconds,
    write_csv,
)
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

FORWARD = ValveCommand(0.002, -0.002)
#: SCHED_FIFO for the physics thread (where the machine allows it; else the node runs
#: on normal scheduling and says so).
PRIORITY = ['-p', 'physics_priority:=50']


def start_motor(namespace: str, extra: list[str]) -> subprocess.Popen:
    executable = Path(get_package_prefix('airmotor_sim')) / 'lib/airmotor_sim/motor_node'
    params = Path(get_package_share_directory('airmotor_sim')) / 'config/motor.yaml'
    return subprocess.Popen(
        [str(executable), '--ros-args', '--params-file', str(params), '-r',
         f'__ns:={namespace}', *extra], start_new_session=True, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)


def peak_rss_mib(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def physics_cpu_share(vanes: int, seconds: float = 2.0) -> float:
    """CPU s per wall s the physics alone costs at 1 kHz ticks (the baseline)."""
    model = AirMotorModel(MotorParams(vanes=vanes).validated())
    integrator = FixedStepIntegrator(model, 1e-4)
    state = integrator.advance(model.initial_state(), FORWARD, 0.2)
    start = time.process_time()
    for _ in range(int(seconds * 1000)):
        state = integrator.advance(state, FORWARD, 1e-3)
    return (time.process_time() - start) / seconds


@dataclass
class MotorLink:
    """This process's view of one motor node: command publishers and what it receives."""

    node: Node
    namespace: str
    command: ValveCommand = ValveCommand()
    joint_times: list[float] = field(default_factory=list)
    joint_efforts: list[float] = field(default_factory=list)
    reports: list[tuple[int, dict[str, str]]] = field(default_factory=list)

    def __post_init__(self) -> None:
        ns = self.namespace.rstrip('/')
        self.valve_a = self.node.create_publisher(Float64, f'{ns}/valve_a/command', 10)
        self.valve_b = self.node.create_publisher(Float64, f'{ns}/valve_b/command', 10)
        self.node.create_subscription(JointState, f'{ns}/joint_states', self._on_joint, 10)
        self.reset = self.node.create_client(Trigger, f'{ns}/air_motor/reset')
        self.node.create_timer(0.02, self.send)

    def _on_joint(self, message: JointState) -> None:
        self.joint_times.append(time.monotonic())
        self.joint_efforts.append(message.effort[0])

    def send(self) -> None:
        self.valve_a.publish(Float64(data=self.command.valve_a))
        self.valve_b.publish(Float64(data=self.command.valve_b))


class Probe:
    """A node in this process, spun in a thread, linked to any number of motors."""

    def __init__(self, namespaces: list[str]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('realtime_bench', context=self.context)
        self.links = {ns: MotorLink(self.node, ns) for ns in namespaces}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        for status in message.status:
            namespace = status.hardware_id.removeprefix('airmotor_sim').rsplit('/', 1)[0] or '/'
            if namespace in self.links:
                self.links[namespace].reports.append(
                    (stamp, {kv.key: kv.value for kv in status.values}))

    def wait(self, condition, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError('the motor node did not answer')
            time.sleep(0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def window_figures(link: MotorLink, pid: int, seconds: float, publish_rate: float,
                   probe: Probe) -> dict[str, float]:
    """Drive forward, let it settle, then measure one window."""
    link.command = FORWARD
    time.sleep(2.0)
    link.reports.clear()
    probe.wait(lambda: link.reports, 5.0)
    cpu0, wall0 = process_cpu_seconds(pid), time.monotonic()
    first = link.reports[-1]
    received0 = len(link.joint_times)
    time.sleep(seconds)
    cpu = (process_cpu_seconds(pid) - cpu0) / (time.monotonic() - wall0)
    received = [t for t in link.joint_times[received0:] if t >= wall0]
    probe.wait(lambda: link.reports[-1][0] > first[0] + seconds * 0.9e9, 5.0)
    last = link.reports[-1]
    window_reports = [r for s, r in link.reports if first[0] < s <= last[0]]
    ticks = int(last[1]['ticks']) - int(first[1]['ticks'])
    late = int(last[1]['late ticks']) - int(first[1]['late ticks'])
    clock = (float(last[1]['clock time of the state [s]'])
             - float(first[1]['clock time of the state [s]']))
    simulated = float(last[1]['simulated time [s]']) - float(first[1]['simulated time [s]'])
    p99 = max(float(r['tick interval p99 [s]']) for r in window_reports)
    return {
        'late_fraction': late / ticks if ticks else float('nan'),
        'p99_interval_ms': p99 * 1e3,
        'drift_ms': (clock - simulated) * 1e3,
        'window_s': clock,
        'cpu_share': cpu,
        'peak_rss_mib': peak_rss_mib(pid),
        'received_hz': (len(received) - 1) / (received[-1] - received[0]),
        'publish_rate': publish_rate,
    }


def latency_figures(link: MotorLink, trials: int, probe: Probe) -> tuple[float, float]:
    """Return (median, 99th percentile) command-to-joint_states latency in ms."""
    latencies = []
    for _ in range(trials):
        link.command = ValveCommand()
        future = link.reset.call_async(Trigger.Request())
        probe.wait(future.done, 5.0)
        time.sleep(0.05)
        count = len(link.joint_times)
        sent = time.monotonic()
        link.command = ValveCommand(0.002, 0.0)
        link.send()
        probe.wait(lambda: any(e > 0.0 for e in link.joint_efforts[count:]), 5.0)
        index = next(i for i in range(count, len(link.joint_efforts))
                     if link.joint_efforts[i] > 0.0)
        latencies.append((link.joint_times[index] - sent) * 1e3)
    latencies.sort()
    return latencies[len(latencies) // 2], latencies[min(len(latencies) - 1,
                                                         int(0.99 * len(latencies)))]


def single(label: str, extra: list[str], vanes: int, publish_rate: float, args) -> tuple:
    motor = start_motor('/', extra)
    probe = Probe(['/'])
    try:
        link = probe.links['/']
        probe.wait(lambda: link.reports, 30.0)
        figures = window_figures(link, motor.pid, args.seconds, publish_rate, probe)
        median, p99 = latency_figures(link, args.trials, probe)
    finally:
        probe.close()
        stop_process_group(motor)
    return (label, 1, figures['late_fraction'], figures['p99_interval_ms'],
            figures['drift_ms'], figures['window_s'], figures['cpu_share'],
            physics_cpu_share(vanes), figures['peak_rss_mib'], figures['received_hz'],
            publish_rate, median, p99)


def four_nodes(label: str, extra: list[str], args) -> tuple:
    namespaces = [f'/motor{i}' for i in range(1, 5)]
    motors = [start_motor(ns, extra) for ns in namespaces]
    probe = Probe(namespaces)
    results = []
    try:
        for link in probe.links.values():
            probe.wait(lambda link=link: link.reports, 30.0)
        threads = []
        for link, motor in zip(probe.links.values(), motors):
            thread = threading.Thread(target=lambda link=link, motor=motor: results.append(
                window_figures(link, motor.pid, args.seconds / 2, 100.0, probe)))
            thread.start()
            threads.append(thread)
        for thread in threads:
            thread.join()
    finally:
        probe.close()
        for motor in motors:
            stop_process_group(motor)
    worst = max(results, key=lambda r: r['late_fraction'])
    return (label, 4, worst['late_fraction'], worst['p99_interval_ms'],
            max(r['drift_ms'] for r in results), worst['window_s'],
            sum(r['cpu_share'] for r in results), 4 * physics_cpu_share(8),
            max(r['peak_rss_mib'] for r in results), min(r['received_hz'] for r in results),
            100.0, float('nan'), float('nan'))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--trials', type=int, default=50)
    parser.add_argument('--output', default='out/bench/realtime.csv')
    args = parser.parse_args()
    print(f'{machine()}; window {args.seconds:g} s')
    rows = [
        single('defaults (N = 8)', [], 8, 100.0, args),
        single('N = 16', ['-p', 'vanes:=16'], 16, 100.0, args),
        single('publish 1000 Hz', ['-p', 'publish_rate:=1000.0'], 8, 1000.0, args),
        single('physics_priority 50', PRIORITY, 8, 100.0, args),
        four_nodes('4 nodes, worst', [], args),
        four_nodes('4 nodes, physics_priority 50, worst', PRIORITY, args),
    ]
    header = ('run', 'nodes', 'late_tick_fraction', 'tick_interval_p99_ms', 'drift_ms',
              'window_s', 'node_cpu_share', 'physics_only_cpu_share', 'peak_rss_MiB',
              'received_joint_states_Hz', 'publish_rate_Hz', 'latency_p50_ms',
              'latency_p99_ms')
    print_table(header, [(r[0], str(r[1]), f'{r[2]:.4%}', f'{r[3]:.3f}', f'{r[4]:.3f}',
                          f'{r[5]:.1f}', f'{r[6]:.1%}', f'{r[7]:.1%}', f'{r[8]:.0f}',
                          f'{r[9]:.2f}', f'{r[10]:g}', f'{r[11]:.2f}', f'{r[12]:.2f}')
                         for r in rows])
    write_csv(args.output, header, rows)


if __name__ == '__main__':
    main()
