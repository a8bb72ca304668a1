"""Benchmarks 3 and 4 of issues 7 and 15: motor_node in real time, alone and four at once.

Runs the installed ``motor_node`` as a process (config/motor.yaml, valves +2 mm / -2 mm
commanded at 50 Hz from this process) and measures, over a window of ``--seconds``:

- late ticks as a fraction of ticks, and the 99th-percentile tick interval, from the
  node's /diagnostics; a tick is late when it comes more than half a physics period
  (0.5 ms) after it was due: with batched ticks (the default, one per publication) its
  interval exceeds the publish period by that much, with a tick per period it exceeds
  1.5 periods. Baselines of the same window: bare sleep loops in processes of their
  own (:mod:`airmotor_sim.harness.bare_loop`), late by the same 0.5 ms, at 1 kHz (the
  loop of a tick per period) and at the node's loop rate (the publish rate), whose
  late fractions the node's is divided by (target: at most 2);
- drift of simulated time against the node clock: the change of the node-clock time of
  the last tick minus the change of the simulated time, both from /diagnostics;
- CPU share of one core (user + system time from /proc) and peak RSS (VmHWM) of the
  node process, beside the bare loop's CPU (what a 1 kHz pacing alone costs) and the
  CPU the physics alone costs (the node's integrator advancing one publish period per
  call, as the batched ticks do, in this process); target: at most 10 % at the
  defaults;
- the joint_states rate seen by a subscriber in this process;
- the latency from a valve command to the first joint_states that reflects it: after
  ``~/reset`` (rotor at rest, both chambers at exhaust pressure, drive torque exactly 0)
  valve A is opened and the first joint_states with a non-zero effort ends the trial,
  timed to its reception here (the time DDS in this process received it, from its
  message info: what a subscriber gets), to its taking by this process's intake thread
  (every 0.5 ms, kept serialized: a light subscriber, not an executor deserializing
  each of 1000 messages a second on the two cores the node runs on), and to its stamp
  (the node-clock time of the tick that computed it, before the outbound delivery).
  Target: p99 to the reception at most one publish period + 2 ms.
  Baseline of the same moments: before each trial, the round trip of a Float64
  through a relay node (:mod:`airmotor_sim.harness.relay`, spun as motor_node is),
  which is what DDS and the relay's callback cost, timed the same two ways;
- the share of the machine's CPU time stolen by the host (a virtual machine's
  hypervisor) in the window and in the latency trials: lateness no process here can
  see or avoid.

Rows: the defaults (N = 8), publish_rate 1000 Hz, N = 16, physics_priority 50
(SCHED_FIFO, where the machine allows it), four namespaced nodes at once (the worst
node; CPU summed), and the cell model (``volume_model: cells``, issue 30) at N = 8 and
N = 16 at the default rates. ``--only TEXT`` runs the rows whose label contains TEXT.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/realtime.py [--seconds 60] [--trials 100] [--output out/bench/realtime.csv]
        [--only TEXT]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.bare_loop import BareLoopProcess, LoopFigures
from airmotor_sim.harness.host import (
    load_average,
    machine,
    machine_cpu_times,
    process_cpu_seconds,
    stolen_share,
)
from airmotor_sim.harness.processes import (
    installed_executable,
    shipped_config,
    stop_process_group,
)
from airmotor_sim.harness.relay import RELAY_IN, RELAY_OUT
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.cells import motor_model, node_integrator
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams
from airmotor_sim.ros.qos import TOPIC_QOS
from airmotor_sim.ros.rclpy_fast_path import take_waiting

FORWARD = ValveCommand(0.002, -0.002)
#: SCHED_FIFO for the physics thread (where the machine allows it; else the node runs
#: on normal scheduling and says so).
PRIORITY = ['-p', 'physics_priority:=50']
#: Period in s of the intake thread's taking of joint_states (TOPIC_QOS keeps the last 10).
INTAKE_PERIOD = 0.0005
#: Time from the start of a node to its window: discovery, the kernel loaded, the
#: start-up transient of the motor.
SETTLE = 2.0


def start_motor(namespace: str, extra: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [str(installed_executable('motor_node')), '--ros-args', '--params-file',
         str(shipped_config('motor.yaml')), '-r', f'__ns:={namespace}', *extra],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def peak_rss_mib(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def physics_cpu_share(vanes: int, publish_rate: float, seconds: float = 2.0,
                      volume_model: str = 'exact') -> float:
    """CPU s per simulated s the physics alone costs advanced as the node's batched ticks
    advance it at the defaults, one publish period per call, back to back (a baseline)."""
    model = motor_model(MotorParams(vanes=vanes, volume_model=volume_model))
    integrator = node_integrator(model, NodeConfig().max_step)
    state = integrator.advance(model.initial_state(), FORWARD, 0.2)
    start = time.process_time()
    for _ in range(round(seconds * publish_rate)):
        state = integrator.advance(state, FORWARD, 1.0 / publish_rate)
    return (time.process_time() - start) / seconds


def percentiles(values: list[float]) -> tuple[float, float]:
    """Return the median and the 99th percentile of ``values``."""
    values = sorted(values)
    return values[len(values) // 2], values[min(len(values) - 1, int(0.99 * len(values)))]


@dataclass
class MotorLink:
    """This process's view of one motor node: command publishers and what it receives.

    joint_states is taken by :class:`Probe`'s intake thread as it was serialized, and
    decoded only where a trial looks at it (:meth:`message`): at 1 kHz, an executor
    that deserializes each one costs this process most of a core, which on two cores
    is taken from the node under test.
    """

    node: Node
    intake: Node
    namespace: str
    command: ValveCommand = ValveCommand()
    #: Monotonic time this process took each joint_states.
    joint_times: list[float] = field(default_factory=list)
    #: System time DDS in this process received it (its message info).
    joint_received: list[float] = field(default_factory=list)
    joint_messages: list[bytes] = field(default_factory=list)
    reports: list[tuple[int, dict[str, str]]] = field(default_factory=list)

    def __post_init__(self) -> None:
        ns = self.namespace.rstrip('/')
        self.valve_a = self.node.create_publisher(Float64, f'{ns}/valve_a/command', TOPIC_QOS)
        self.valve_b = self.node.create_publisher(Float64, f'{ns}/valve_b/command', TOPIC_QOS)
        self.joint_states = self.intake.create_subscription(
            JointState, f'{ns}/joint_states', lambda _: None, TOPIC_QOS, raw=True)
        self.reset = self.node.create_client(Trigger, f'{ns}/air_motor/reset')
        self.node.create_timer(0.02, self.send)

    def take_joint_states(self) -> None:
        messages = take_waiting(self.joint_states)
        taken = time.monotonic()
        for message, info in messages:
            self.joint_times.append(taken)
            self.joint_received.append(info['received_timestamp'] * 1e-9)
            self.joint_messages.append(message)

    def message(self, index: int) -> JointState:
        return deserialize_message(self.joint_messages[index], JointState)

    def send(self) -> None:
        self.valve_a.publish(Float64(data=self.command.valve_a))
        self.valve_b.publish(Float64(data=self.command.valve_b))


class Probe:
    """This process's side, linked to any number of motors: a node spun by an executor
    in a thread (command timers, reset clients, /diagnostics, the relay's input) and a
    node whose subscriptions (joint_states, the relay's reply) an intake thread takes
    every :data:`INTAKE_PERIOD`."""

    def __init__(self, namespaces: list[str]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('realtime_bench', context=self.context)
        # Its subscriptions are taken by the intake thread, not by an executor.
        self.intake = Node('realtime_bench_intake', context=self.context)
        self.links = {ns: MotorLink(self.node, self.intake, ns) for ns in namespaces}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.relay_in = self.node.create_publisher(Float64, RELAY_IN, TOPIC_QOS)
        # (value, monotonic time taken, system time DDS received it)
        self.relayed: list[tuple[float, float, float]] = []
        self.relay_out = self.intake.create_subscription(Float64, RELAY_OUT, lambda _: None,
                                                         TOPIC_QOS, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.stopping = threading.Event()
        self.intake_thread = threading.Thread(target=self._take, daemon=True)
        self.intake_thread.start()

    def _take(self) -> None:
        while not self.stopping.wait(INTAKE_PERIOD):
            for link in self.links.values():
                link.take_joint_states()
            messages = take_waiting(self.relay_out)
            taken = time.monotonic()
            self.relayed.extend((deserialize_message(message, Float64).data, taken,
                                 info['received_timestamp'] * 1e-9)
                                for message, info in messages)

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
                raise TimeoutError('no answer in time')
            time.sleep(0.001)

    def await_relay(self) -> None:
        """Wait until the relay node answers (both directions matched)."""
        deadline = time.monotonic() + 30.0
        while not self.relayed:
            if time.monotonic() > deadline:
                raise TimeoutError('the relay node did not answer')
            self.relay_in.publish(Float64(data=-1.0))
            time.sleep(0.1)

    def relay_round_trip(self, value: float) -> tuple[float, float]:
        """Return the round trip of ``value`` through the relay in ms, to its reception by
        DDS here and to its taking by the intake thread, as :func:`latency_figures`
        times the motor's."""
        count = len(self.relayed)
        sent, sent_clock = time.monotonic(), time.time()
        self.relay_in.publish(Float64(data=value))
        self.wait(lambda: any(r[0] == value for r in self.relayed[count:]), 5.0)
        _, taken, received = next(r for r in self.relayed[count:] if r[0] == value)
        return (received - sent_clock) * 1e3, (taken - sent) * 1e3

    def close(self) -> None:
        self.stopping.set()
        self.intake_thread.join()
        self.executor.shutdown()
        self.intake.destroy_node()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def window_figures(link: MotorLink, pid: int, seconds: float, publish_rate: float,
                   probe: Probe) -> dict[str, float]:
    """Measure one window of a motor that is already running forward."""
    link.reports.clear()
    probe.wait(lambda: link.reports, 5.0)
    cpu0, wall0, machine0 = process_cpu_seconds(pid), time.monotonic(), machine_cpu_times()
    first = link.reports[-1]
    received0 = len(link.joint_times)
    time.sleep(seconds)
    cpu = (process_cpu_seconds(pid) - cpu0) / (time.monotonic() - wall0)
    stolen = stolen_share(machine0)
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
        'cpu_share': cpu,
        'peak_rss_mib': peak_rss_mib(pid),
        'received_hz': (len(received) - 1) / (received[-1] - received[0]),
        'stolen_share': stolen,
    }


def latency_figures(link: MotorLink, trials: int, probe: Probe) -> dict[str, tuple[float, float]]:
    """Return (median, 99th percentile) command-to-joint_states latency in ms, by where
    the first joint_states that reflects the command is timed: ``received``, when DDS
    in this process received it (its message info); ``taken``, when this process's
    intake thread took it (adding up to its period); ``stamp``, its stamp (the
    node-clock time of the tick that computed it, before the outbound delivery). Before
    each trial, a round trip through the relay node (``relay received``, ``relay
    taken``): the baseline of the same moments."""
    times: dict[str, list[float]] = {key: [] for key in (
        'received', 'taken', 'stamp', 'relay received', 'relay taken')}
    probe.await_relay()
    for trial in range(trials):
        link.command = ValveCommand()
        future = link.reset.call_async(Trigger.Request())
        probe.wait(future.done, 5.0)
        relay_received, relay_taken = probe.relay_round_trip(float(trial))
        times['relay received'].append(relay_received)
        times['relay taken'].append(relay_taken)
        time.sleep(0.05)
        cursor = len(link.joint_times)
        sent, sent_clock = time.monotonic(), time.time()
        link.command = ValveCommand(0.002, 0.0)
        link.send()
        deadline = sent + 5.0
        while True:
            if cursor < len(link.joint_times):
                message = link.message(cursor)
                if message.effort[0] > 0.0:
                    break
                cursor += 1
            elif time.monotonic() > deadline:
                raise TimeoutError('no joint_states reflected the command in time')
            else:
                time.sleep(INTAKE_PERIOD)
        stamp = message.header.stamp
        times['received'].append((link.joint_received[cursor] - sent_clock) * 1e3)
        times['taken'].append((link.joint_times[cursor] - sent) * 1e3)
        times['stamp'].append((stamp.sec + stamp.nanosec * 1e-9 - sent_clock) * 1e3)
    return {key: percentiles(values) for key, values in times.items()}


@dataclass
class Row:
    """One line of the table."""

    run: str
    nodes: int
    node: dict[str, float]
    bare: LoopFigures
    bare_at_loop_rate: LoopFigures
    physics: float
    publish_rate: float
    #: By where the reply is timed (:func:`latency_figures`); empty: not measured.
    latency: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: Share of the machine's CPU time stolen by the host during the latency trials.
    trials_stolen_share: float = float('nan')

    def latency_at(self, where: str) -> tuple[float, float]:
        return self.latency.get(where, (float('nan'), float('nan')))


def run_window(probe: Probe, links_and_pids: list[tuple[MotorLink, int]], seconds: float,
               publish_rate: float) -> tuple[list[dict[str, float]], LoopFigures, LoopFigures]:
    """Measure every motor over one window, with the bare loops running alongside: at
    1 kHz and at the node's loop rate (the publish rate: batched ticks)."""
    for link, _ in links_and_pids:
        probe.wait(lambda link=link: link.reports, 30.0)
        link.command = FORWARD
    time.sleep(SETTLE)
    bare = BareLoopProcess(seconds)
    bare_at_loop_rate = (BareLoopProcess(seconds, publish_rate) if publish_rate != 1000.0
                         else None)
    results: list[dict[str, float]] = []
    threads = [threading.Thread(target=lambda link=link, pid=pid: results.append(
        window_figures(link, pid, seconds, publish_rate, probe)))
        for link, pid in links_and_pids]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    figures = bare.result(seconds + 30.0)
    return results, figures, (figures if bare_at_loop_rate is None
                              else bare_at_loop_rate.result(seconds + 30.0))


def single(label: str, extra: list[str], vanes: int, publish_rate: float, args,
           volume_model: str = 'exact') -> Row:
    motor = start_motor('/', extra)
    probe = Probe(['/'])
    try:
        link = probe.links['/']
        (figures,), bare, bare_at_loop_rate = run_window(probe, [(link, motor.pid)],
                                                          args.seconds, publish_rate)
        machine0 = machine_cpu_times()
        latency = latency_figures(link, args.trials, probe)
        stolen = stolen_share(machine0)
    finally:
        probe.close()
        stop_process_group(motor)
    return Row(label, 1, figures, bare, bare_at_loop_rate,
               physics_cpu_share(vanes, publish_rate, volume_model=volume_model), publish_rate,
               latency, stolen)


def four_nodes(label: str, extra: list[str], args) -> Row:
    namespaces = [f'/motor{i}' for i in range(1, 5)]
    motors = [start_motor(ns, extra) for ns in namespaces]
    probe = Probe(namespaces)
    try:
        results, bare, bare_at_loop_rate = run_window(probe, [(probe.links[ns], m.pid)
                                           for ns, m in zip(namespaces, motors)],
                                   args.seconds, 100.0)
    finally:
        probe.close()
        for motor in motors:
            stop_process_group(motor)
    worst = max(results, key=lambda r: r['late_fraction'])
    summed = {**worst, 'cpu_share': sum(r['cpu_share'] for r in results),
              'drift_ms': max(r['drift_ms'] for r in results),
              'peak_rss_mib': max(r['peak_rss_mib'] for r in results),
              'received_hz': min(r['received_hz'] for r in results)}
    return Row(label, 4, summed, bare, bare_at_loop_rate, 4 * physics_cpu_share(8, 100.0),
               100.0)


def start_relay() -> subprocess.Popen:
    """Start the relay node of the latency baseline."""
    return subprocess.Popen(
        [sys.executable, '-P', '-m', 'airmotor_sim.harness.relay'], start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--output', default='out/bench/realtime.csv')
    parser.add_argument('--only', default='', metavar='TEXT',
                        help='run only the rows whose label contains TEXT')
    args = parser.parse_args()
    print(f'{machine()}; window {args.seconds:g} s; {load_average()} at the start')
    cells = ['-p', 'volume_model:=cells']
    runs = {
        'defaults (N = 8)': lambda label: single(label, [], 8, 100.0, args),
        'publish_rate 1000 Hz': lambda label: single(label, ['-p', 'publish_rate:=1000.0'], 8,
                                                     1000.0, args),
        'N = 16': lambda label: single(label, ['-p', 'vanes:=16'], 16, 100.0, args),
        'physics_priority 50': lambda label: single(label, PRIORITY, 8, 100.0, args),
        '4 nodes (worst node, CPU summed)': lambda label: four_nodes(label, [], args),
        'cells, N = 8': lambda label: single(label, cells, 8, 100.0, args, 'cells'),
        'cells, N = 16': lambda label: single(label, [*cells, '-p', 'vanes:=16'], 16, 100.0,
                                              args, 'cells'),
    }
    relay = start_relay()
    try:
        rows = [run(label) for label, run in runs.items() if args.only in label]
    finally:
        stop_process_group(relay)
    print(f'{load_average()} at the end')
    header = ('run', 'nodes', 'late_tick_fraction', 'bare_loop_late_fraction',
              'late_ratio_to_bare_loop', 'bare_loop_at_loop_rate_late_fraction',
              'late_ratio_to_bare_loop_at_loop_rate', 'tick_interval_p99_ms', 'drift_ms',
              'node_cpu_share', 'bare_loop_cpu_share', 'physics_only_cpu_share',
              'peak_rss_MiB', 'received_joint_states_Hz', 'window_stolen_share',
              'publish_rate_Hz', 'latency_p50_ms', 'latency_p99_ms', 'taken_latency_p50_ms',
              'taken_latency_p99_ms', 'stamp_latency_p50_ms', 'stamp_latency_p99_ms',
              'latency_p99_target_ms', 'relay_round_trip_p50_ms', 'relay_round_trip_p99_ms',
              'relay_taken_round_trip_p50_ms', 'relay_taken_round_trip_p99_ms',
              'trials_stolen_share')

    def ratio(late_fraction: float, bare: LoopFigures) -> float:
        return late_fraction / bare.late_fraction if bare.late else float('inf')

    table = []
    for r in rows:
        n, b, at_rate = r.node, r.bare, r.bare_at_loop_rate
        table.append((r.run, r.nodes, n['late_fraction'], b.late_fraction,
                      ratio(n['late_fraction'], b), at_rate.late_fraction,
                      ratio(n['late_fraction'], at_rate), n['p99_interval_ms'],
                      n['drift_ms'], n['cpu_share'], b.cpu_share, r.physics,
                      n['peak_rss_mib'], n['received_hz'], n['stolen_share'], r.publish_rate,
                      *r.latency_at('received'), *r.latency_at('taken'),
                      *r.latency_at('stamp'), 1e3 / r.publish_rate + 2.0,
                      *r.latency_at('relay received'), *r.latency_at('relay taken'),
                      r.trials_stolen_share))
    print_table(['run', 'nodes', 'late', 'bare 1 kHz late', 'ratio', 'bare at loop rate late',
                 'ratio', 'p99 interval ms', 'drift ms', 'CPU', 'bare loop CPU',
                 'physics alone', 'RSS MiB', 'joint_states Hz', 'stolen'],
                [(t[0], str(t[1]), f'{t[2]:.3%}', f'{t[3]:.3%}', f'{t[4]:.2f}', f'{t[5]:.3%}',
                  f'{t[6]:.2f}', f'{t[7]:.2f}', f'{t[8]:.3f}', f'{t[9]:.1%}', f'{t[10]:.1%}',
                  f'{t[11]:.1%}', f'{t[12]:.0f}', f'{t[13]:.1f}', f'{t[14]:.2%}')
                 for t in table])
    print(f'latency ({args.trials} trials; baseline: a round trip through the relay node '
          'before each)')
    print_table(['run', 'p50 / p99 ms', 'target ms', 'taken p50 / p99 ms',
                 'to stamp p50 / p99 ms', 'relay p50 / p99 ms', 'relay taken p50 / p99 ms',
                 'stolen'],
                [(t[0], f'{t[16]:.2f} / {t[17]:.2f}', f'{t[22]:g}', f'{t[18]:.2f} / {t[19]:.2f}',
                  f'{t[20]:.2f} / {t[21]:.2f}', f'{t[23]:.2f} / {t[24]:.2f}',
                  f'{t[25]:.2f} / {t[26]:.2f}', f'{t[27]:.2%}')
                 for t in table if t[1] == 1])
    print(f'wrote {write_table_csv(args.output, header, table)}')


if __name__ == '__main__':
    main()
