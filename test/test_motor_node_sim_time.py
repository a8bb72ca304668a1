"""motor_node on its simulated clock over DDS: /clock, real_time_factor, lockstep, recording."""

from __future__ import annotations

import math
import re
import signal
import threading
import time

import numpy as np
import pytest
from node_harness import Probe, diagnostic_values, spin_until
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from recording_helpers import read_bag
from rosgraph_msgs.msg import Clock

from airmotor_sim.driver.warmup import KERNELS_COMPILED, KERNELS_PLAIN
from airmotor_sim.evaluation.metrics import step_figures
from airmotor_sim.evaluation.scenario import TARGETS
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.harness.dds_loop import recorder_matched, run_lockstep

NS = 1_000_000_000
SETPOINT = 40.0
# Best effort as the motor's writer, but deep: DDS keeps every /clock message (5 kHz at
# factor 5) until this Python test takes it, also when a loaded machine slows the test.
CLOCK_READER_QOS = QoSProfile(depth=20_000, reliability=ReliabilityPolicy.BEST_EFFORT)


def _stamp_ns(message) -> int:
    # Also for messages that rosbags read back (not rclpy's, so no Time.from_msg).
    return message.header.stamp.sec * NS + message.header.stamp.nanosec


def _start_motor(*ros_args: str) -> NodeProcess:
    return NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                      '-p', 'publish_clock:=true', *ros_args])


def _stop_cleanly(process: NodeProcess) -> str:
    code, output = process.stop(signal.SIGINT)
    assert code == 0, output
    assert 'Traceback' not in output, output
    return output


def test_publish_clock_runs_faster_than_real_time_and_stamps_with_simulated_time(
        ros_context, executor) -> None:
    motor = _start_motor('-p', 'real_time_factor:=5.0')
    try:
        probe = Probe(ros_context, executor)
        clocks: list[int] = []
        probe.node.create_subscription(
            Clock, '/clock', lambda m: clocks.append(Time.from_msg(m.clock).nanoseconds),
            CLOCK_READER_QOS)
        spin_until(executor, lambda: len(probe.joint_states) > 0, 30.0, 'joint_states')
        # Five times real time is the compiled node's pace: on a cold kernel cache (a
        # fresh clone) the node starts on the plain kernels, which a loaded machine
        # cannot run that fast (test_startup covers that phase).
        probe.latest_diagnostics(
            lambda s: diagnostic_values(s).get('kernels') in (KERNELS_COMPILED, KERNELS_PLAIN),
            300.0, 'the compiled kernels in force')
        wall_start, sim_start = time.monotonic(), _stamp_ns(probe.joint_states[-1])
        spin_until(executor, lambda: _stamp_ns(probe.joint_states[-1]) - sim_start >= 3 * NS,
                   20.0, '3 s of simulated time')
        wall = time.monotonic() - wall_start
        status = probe.latest_diagnostics(
            lambda s: diagnostic_values(s)['real time factor'] != 'n/a', 10.0,
            'a diagnostics report with the achieved factor')
    finally:
        _stop_cleanly(motor)
    # Paced: 3 s of simulated time took at least 3 s / 5 of wall time (how much faster
    # than real time on a loaded machine is bench/sim_time.py's figure).
    assert wall >= 0.95 * 3.0 / 5.0
    values = diagnostic_values(status)
    assert values['clock'] == 'simulated, on /clock'
    assert values['real time factor setting'] == '5'
    assert 0.0 < float(values['real time factor']) <= 5.0 * 1.05
    # /clock: one message per physics tick of 1 ms, never backwards. Best effort: a
    # loaded machine loses some, so the test asks for many consecutive ticks, not all.
    steps = np.diff(clocks)
    assert np.all(steps > 0) and np.all(steps % 1_000_000 == 0)
    assert np.count_nonzero(steps == 1_000_000) > 200
    # Every stamp is simulated time: joint_states on the 10 ms publish grid of the
    # simulated clock, the pressures with the same stamps, diagnostics on the 1 ms
    # tick grid of the simulated clock (the wall clock would be about 1.8e9 s). At five
    # times real time on a loaded machine the probe may miss states (a fifth of them in a
    # fresh-clone CI run): on the grid, and most consecutive.
    stamps = np.array([_stamp_ns(m) for m in probe.joint_states])
    steps = np.diff(stamps)
    assert np.all(steps > 0) and np.all(steps % 10_000_000 == 0) and stamps[0] % 10_000_000 == 0
    assert np.count_nonzero(steps == 10_000_000) >= 0.5 * len(steps) and len(steps) > 100
    # The pressures carry the stamps of the joint_states published with them: on the
    # same grid, and (either subscription may miss one) nearly all in both.
    pressure_stamps = np.array([_stamp_ns(m) for m in probe.pressure_a])
    assert np.all(pressure_stamps % 10_000_000 == 0)
    overlap = pressure_stamps[(pressure_stamps >= stamps[0]) & (pressure_stamps <= stamps[-1])]
    common = np.intersect1d(overlap, stamps)
    assert len(common) > 100 and len(common) >= 0.95 * len(overlap)
    diagnostics_stamp = _stamp_ns(probe.diagnostics[-1])
    assert 0 < diagnostics_stamp < 3600 * NS and diagnostics_stamp % 1_000_000 == 0


def test_as_fast_as_possible_reports_the_achieved_factor(ros_context, executor) -> None:
    motor = _start_motor('-p', 'real_time_factor:=0.0')
    try:
        probe = Probe(ros_context, executor)
        status = probe.latest_diagnostics(
            lambda s: diagnostic_values(s)['real time factor'] != 'n/a', 30.0,
            'a diagnostics report with the achieved factor')
    finally:
        _stop_cleanly(motor)
    values = diagnostic_values(status)
    assert values['real time factor setting'] == '0 (as fast as possible)'
    # The achieved factor, a figure (bench/sim_time.py has it on this machine; a loaded
    # one gives less): finite and positive.
    assert 0.0 < float(values['real time factor']) < math.inf
    assert status.level == b'\x00'           # no "slower than" warning without a target


def _lockstep_output_is_clean(run) -> None:
    for name, output in run.outputs.items():
        assert 'Traceback' not in output, output
        assert 'lockstep: no command' not in output, output     # no timeout


def test_lockstep_runs_at_factor_1_and_5_give_identical_joint_states_and_step_response(
        ros_context) -> None:
    # With sensor models on: the same noise_seed gives the same noise (docs/sensors.md).
    sensors = ('-p', 'encoder_counts_per_rev:=4096', '-p', 'velocity_noise_std:=0.05',
               '-p', 'pressure_noise_std:=500.0', '-p', 'noise_seed:=5')
    runs = {factor: run_lockstep(ros_context, duration=1.0, setpoint=SETPOINT,
                                 real_time_factor=factor, motor_args=sensors)
            for factor in (1.0, 5.0)}
    for run in runs.values():
        _lockstep_output_is_clean(run)
    first = runs[1.0]
    assert len(first.states) == 201               # 0 ... 1 s every 5 ms
    assert [s[0] for s in first.states] == [k * 5_000_000 for k in range(201)]
    # Lockstep makes the runs the same, bit for bit, whatever their pace.
    assert runs[5.0].states == first.states
    figures = step_figures(first.result(SETPOINT, vanes=8), 0.0, 1.0, 0.0, SETPOINT)
    assert figures.settling_time <= TARGETS['settling_time']
    assert figures.overshoot <= TARGETS['overshoot']
    assert abs(figures.steady_state_error) <= TARGETS['steady_state_error']
    # Paced: 1 s of simulated time took at least its wall time divided by the factor.
    # How much less than 1 s factor 5 takes depends on how fast the controller answers
    # on a loaded machine: bench/sim_time.py has the figures.
    for factor, run in runs.items():
        assert run.wall_time >= 0.95 / factor, (factor, run.wall_time)


def test_lockstep_without_an_answer_carries_on_then_resumes(ros_context, executor) -> None:
    motor = _start_motor('-p', 'lockstep:=true', '-p', 'lockstep_timeout:=0.3',
                         '-p', 'real_time_factor:=0.0')
    try:
        probe = Probe(ros_context, executor)      # valve writers, but silent at first
        spin_until(executor, lambda: probe.joint_states
                   and _stamp_ns(probe.joint_states[-1]) >= NS, 30.0,
                   'simulated time to run on without an answer')
        probe.hold(0.002, -0.002)                 # answers now, every 50 ms
        resumed_at = _stamp_ns(probe.joint_states[-1])
        spin_until(executor, lambda: any(m.velocity[0] > 1.0 for m in probe.joint_states),
                   20.0, 'the rotor to move on the commands')
        wall_start, sim_start = time.monotonic(), _stamp_ns(probe.joint_states[-1])
        probe.spin_for(1.0)
        sim_rate = (_stamp_ns(probe.joint_states[-1]) - sim_start) / NS / (
            time.monotonic() - wall_start)
    finally:
        output = _stop_cleanly(motor)
    assert ('lockstep: no command on /valve_a/command, /valve_b/command within 0.3 s '
            '(lockstep_timeout) answering the state at t = 0.000000 s; carrying on with the '
            'last command (valve_a = 0 m, valve_b = 0 m) until the controller answers') in output
    assert 'lockstep resumed: /valve_a/command answered' in output
    assert resumed_at >= NS
    # In step again: one 10 ms period per answer, and answers come every 50 ms.
    assert sim_rate < 0.5


def test_recording_a_sim_time_run_stamps_messages_with_simulated_time(
        ros_context, executor, tmp_path) -> None:
    motor = _start_motor('-p', 'real_time_factor:=2.0')
    bag = tmp_path / 'bag'
    try:
        recorder = NodeProcess('record', args=['-o', str(bag), '--use-sim-time', '--topics',
                                               '/joint_states'])
        try:
            probe = Probe(ros_context, executor)
            # The recorder is a process of its own: a new participant may learn of the
            # motor's only from its next announcement, seconds later (docs/performance.md,
            # discovery), so the 3 s count from the recorder's own word that its
            # subscription is matched, not from its appearance in the graph.
            spin_until(executor, lambda: probe.joint_states and recorder_matched(
                recorder.output_so_far(), ['joint_states']), 30.0,
                "the recorder's subscription to /joint_states matched")
            start = _stamp_ns(probe.joint_states[-1])
            spin_until(executor, lambda: _stamp_ns(probe.joint_states[-1]) >= start + 3 * NS,
                       30.0, '3 s of simulated time')
        finally:
            code, output = recorder.stop(signal.SIGINT, timeout=20.0)
    finally:
        _stop_cleanly(motor)
    assert code == 0, output
    entry = read_bag(tmp_path / 'bag')['/joint_states']
    received = np.array(entry['stamps'])
    stamped = np.array([_stamp_ns(m) for m in entry['messages']])
    assert len(received) > 100
    assert np.all(np.diff(received) >= 0)
    # Receive times on the simulated clock (which the recorder learns from /clock a
    # little after each state), not the system clock's ~1.8e18 ns.
    after_clock = received > 0                     # 0 until the first /clock arrived
    assert after_clock.mean() > 0.9
    offset = (received - stamped)[after_clock]
    # Typically a few ms; a stall of the recorder process on a loaded machine (its
    # executor takes /clock and the states in turn) delays a few receive times by tenths
    # of a second of simulated time, still nothing like the system clock's offset.
    assert np.median(np.abs(offset)) < 0.02 * NS, offset
    assert np.all(np.abs(offset) < 2 * NS), offset


def test_a_controller_on_a_stopped_simulated_clock_still_stops_on_sigint(
        ros_context, executor) -> None:
    controller = NodeProcess('speed_controller', ['-p', 'use_sim_time:=true'])
    node = Node('watcher', context=ros_context)
    executor.add_node(node)
    try:
        spin_until(executor, lambda: node.count_publishers('valve_a/command') > 0
                   or node.count_subscribers('joint_states') > 0, 30.0, 'the controller')
    finally:
        code, output = controller.stop(signal.SIGINT, timeout=5.0)
    assert code == 0, output


class ExternalClock:
    """A simulator's /clock from the test: from ``start`` s, ``period`` s per message.

    Sent about every ``period`` s of wall time; a late message (a loaded machine) makes
    the clock run slow, never jump, as a simulator's clock does.
    """

    def __init__(self, context, start: float, period: float = 0.002) -> None:
        self.node = Node('simulator', context=context)
        self._publisher = self.node.create_publisher(Clock, '/clock', 10)
        self._start, self._period = start, period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        now = round(self._start * NS)
        while not self._stop.wait(self._period):
            now += round(self._period * NS)
            self._publisher.publish(Clock(clock=Time(nanoseconds=now).to_msg()))

    def __enter__(self) -> ExternalClock:
        self._thread.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self._stop.set()
        self._thread.join()


def test_an_external_clock_from_5000_s_and_a_use_sim_time_switch_are_jumps_not_lateness(
        ros_context, executor) -> None:
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                       '-p', 'use_sim_time:=true'])
    try:
        probe = Probe(ros_context, executor)
        # Before any /clock the node clock reads 0: the motor has ticked at 0 (and
        # published its initial state there, before the probe was matched).
        probe.latest_diagnostics(
            lambda s: diagnostic_values(s)['clock time of the state [s]'] == '0.000000',
            30.0, 'a report of the motor at clock time 0')
        with ExternalClock(ros_context, start=5000.0):
            spin_until(executor, lambda: probe.joint_states
                       and _stamp_ns(probe.joint_states[-1]) > 5001 * NS,
                       20.0, '1 s of joint_states on the external clock')
            on_sim = diagnostic_values(probe.latest_diagnostics(
                lambda s: float(diagnostic_values(s)['clock time of the state [s]']) > 5001.0,
                10.0, 'a report on the external clock'))
            # Back to the system clock at run time, as `ros2 param set` would.
            client = AsyncParameterClient(probe.node, 'air_motor')
            assert client.wait_for_services(timeout_sec=10.0)
            future = client.set_parameters([Parameter('use_sim_time', value=False)])
            spin_until(executor, future.done, 10.0, 'use_sim_time false')
            assert future.result().results[0].successful
        system_now = time.time()
        spin_until(executor, lambda: _stamp_ns(probe.joint_states[-1]) > system_now * NS,
                   20.0, 'joint_states on the system clock')
        on_system = diagnostic_values(probe.latest_diagnostics(
            lambda s: float(diagnostic_values(s)['clock time of the state [s]']) > 1e9,
            10.0, 'a report on the system clock'))
    finally:
        output = _stop_cleanly(motor)
    # Counters as on any clock, not 5000 s or 1.8e9 s: the lateness is less than the time
    # integrated, and nothing was dropped.
    for values in (on_sim, on_system):
        assert float(values['lateness [s]']) < float(values['simulated time [s]']), values
        assert float(values['dropped time [s]']) < 0.25, values
    # One line per jump, with its cause; log lines stamped with the system clock.
    jumps = [line for line in output.splitlines() if 'node clock jumped' in line]
    assert len(jumps) == 2, output
    assert re.search(r'jumped forward by 500\d\.\d+ s \(/clock jumped\)', jumps[0])
    assert re.search(r'jumped forward by 1\d{9}\.\d+ s \(use_sim_time off: the node clock '
                     r'is the system clock\)', jumps[1])
    stamp = float(re.search(r'\[WARN\] \[([0-9.]+)\]', jumps[0]).group(1))
    assert abs(stamp - system_now) < 120.0
    # Published on throughout: the states stamped on the external clock come every 10 ms.
    sim = [_stamp_ns(m) for m in probe.joint_states if 5000 * NS <= _stamp_ns(m) < 1e9 * NS]
    assert len(sim) > 50 and max(np.diff(sim)) < 0.25 * NS


WARN = b'\x01'


@pytest.mark.parametrize('clock_rate', [100.0, 1000.0])
def test_ticks_on_an_external_clock_are_judged_from_the_update_that_made_them_due(
        ros_context, executor, clock_rate: float) -> None:
    # A simulator's /clock at 100 Hz moves the node clock 10 ms at a time: no tick can
    # come before it moves, so a tick is late only when it comes well after the update.
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                       '-p', 'use_sim_time:=true'])
    try:
        probe = Probe(ros_context, executor)
        waiting = probe.latest_diagnostics(lambda s: s.level == WARN, 30.0,
                                           'a warning before the first /clock')
        with ExternalClock(ros_context, start=100.0, period=1.0 / clock_rate):
            spin_until(executor, lambda: probe.joint_states
                       and _stamp_ns(probe.joint_states[-1]) > 104 * NS,
                       30.0, '4 s of joint_states on the external clock')
            running = probe.latest_diagnostics(
                lambda s: float(diagnostic_values(s)['clock time of the state [s]']) > 104.0,
                10.0, 'a report after 4 s on the external clock')
        frozen = probe.latest_diagnostics(lambda s: s.level == WARN, 10.0,
                                          'a warning after /clock stopped')
    finally:
        _stop_cleanly(motor)
    assert waiting.message == 'use_sim_time: no /clock received yet, the node clock stands at 0'
    values = diagnostic_values(running)
    assert running.level == b'\x00', running.message
    assert values['clock'] == 'external /clock (use_sim_time)'
    # A tick per update (per physics period at 1 kHz). Judged by their intervals, every
    # tick on the 100 Hz clock was late, by 9 ms: 0.9 s of lateness per second. Judged
    # from the update that made them due, only those the scheduler held back are late,
    # by as long as it held them: how many depends on the machine's load (a few per
    # cent here at a load of 4 on 2 cores, a third at 9), not on the clock's steps.
    assert int(values['ticks']) >= 3 * clock_rate
    if clock_rate == 100.0:
        assert float(values['lateness [s]']) < 0.5 * float(values['simulated time [s]']), values
    assert re.fullmatch(r'use_sim_time: no /clock for \d+\.\d s, the node clock stands still',
                        frozen.message), frozen.message
    assert diagnostic_values(frozen)['clock'] == 'external /clock (use_sim_time)'
