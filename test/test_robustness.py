"""Faults between the nodes: the installed motor_node and speed_controller killed and restarted.

Each node runs as ``ros2 run`` would run it, in its own process group
(:class:`~airmotor_sim.harness.processes.NodeProcess`); :class:`ScenarioDriver` publishes the
setpoint from the test and records joint_states, valve_a/command and /diagnostics.
"""

from __future__ import annotations

import os
import signal
import time
from typing import Iterator

import numpy as np
import pytest
from node_harness import Probe, diagnostic_values, stamp_seconds
from recording_helpers import read_bag, start_recorder, stop_process

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.processes import NodeProcess, shipped_config, start_loop
from airmotor_sim.harness.dds_loop import ScenarioDriver
from airmotor_sim.recording.bag import recover
from airmotor_sim.ros.recorder_node import FLUSH_PERIOD

SETPOINT = 30.0         # rad/s
TOLERANCE = 0.02        # of the setpoint, on the mean speed over 0.5 s
#: Slack on top of a timeout for a loaded 2-core machine (scheduling, discovery, 1 Hz
#: diagnostics).
MARGIN = 2.0            # s
AT_REST = 0.05          # rad/s
#: Commands per valve topic in the flood test: 3 s of what this process publishes on a
#: fast machine. How fast a flood goes, and what it costs the physics loop (late ticks,
#: dropped time, against bare loops), is bench/flood.py's to measure.
FLOOD_COMMANDS = 6000


@pytest.fixture
def loop(ros_context) -> Iterator[tuple[dict[str, NodeProcess], ScenarioDriver]]:
    """Both nodes running and connected, the setpoint reached; every process stopped after."""
    motor, controller = start_loop()
    processes = {'motor': motor, 'controller': controller}
    recorder = ScenarioDriver(ros_context)
    try:
        recorder.wait_for_loop()
        reach_setpoint(recorder)
        yield processes, recorder
    finally:
        recorder.destroy()
        for process in processes.values():
            process.stop(signal.SIGINT)


def reach_setpoint(recorder: ScenarioDriver, timeout: float = 20.0) -> None:
    """Publish :data:`SETPOINT` and wait until the mean speed over 0.5 s is within tolerance."""
    recorder.set_inputs(setpoint=SETPOINT)
    since = recorder.now()
    recorder.spin_until(
        lambda: (recorder.samples[-1][0] - since >= 0.5
                 and abs(recorder.mean_speed(0.5) - SETPOINT) <= TOLERANCE * SETPOINT),
        timeout, f'the mean speed to reach {SETPOINT:g} rad/s')


def test_controller_killed_the_watchdog_stops_the_rotor_and_a_restart_resumes_control(
        loop) -> None:
    processes, recorder = loop
    command_timeout = NodeConfig().command_timeout
    processes['controller'].stop(signal.SIGKILL)
    killed = recorder.now()
    recorder.diagnostics = {}
    recorder.spin_until(lambda: recorder.diagnostics.get('watchdog') == 'tripped: valves closed',
                        command_timeout + MARGIN, 'the watchdog to close the valves')
    assert recorder.diagnostics['valve_a [m]'] == '0'
    assert recorder.diagnostics['valve_b [m]'] == '0'
    assert recorder.now() - killed < command_timeout + MARGIN
    recorder.spin_until(lambda: abs(recorder.samples[-1][2]) < AT_REST, 10.0,
                        'the rotor to come to rest')
    # Restarted, the controller takes the republished setpoint and drives the rotor again.
    processes['controller'] = NodeProcess(
        'speed_controller', ['--params-file', str(shipped_config('speed_controller.yaml'))])
    reach_setpoint(recorder)
    recorder.diagnostics = {}
    recorder.spin_until(lambda: recorder.diagnostics.get('watchdog') == 'ok', 5.0,
                        'the watchdog to be ok again')
    _, output = processes['motor'].stop(signal.SIGINT)
    assert 'no valve command for 0.5 s (command_timeout)' in output
    assert 'Traceback' not in output


def test_motor_killed_the_controller_closes_its_output_after_feedback_timeout(loop) -> None:
    processes, recorder = loop
    feedback_timeout = ControllerConfig().feedback_timeout
    assert recorder.commands[-1][1] != 0.0           # controlling
    processes['motor'].stop(signal.SIGKILL)
    killed = recorder.now()
    recorder.spin_until(lambda: recorder.commands[-1][0] > killed
                        and recorder.commands[-1][1] == 0.0,
                        feedback_timeout + MARGIN, 'the controller to publish 0.0')
    closed = next(t for t, value in recorder.commands if t > killed and value == 0.0)
    assert closed - killed < feedback_timeout + MARGIN
    # The output stays closed while no joint_states arrive.
    count = len(recorder.commands)
    recorder.spin_until(lambda: len(recorder.commands) >= count + 20, 5.0,
                        'more valve commands')
    assert all(value == 0.0 for _, value in recorder.commands[count:])
    code, output = processes['controller'].stop(signal.SIGINT)
    assert code == 0, output
    assert "no joint_states of 'rotor_joint' for 0.2 s: valves closed, integral held" in output
    assert 'Traceback' not in output


def test_a_command_flood_is_survived_and_the_last_command_wins(ros_context, executor) -> None:
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml'))])
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_subscribers(timeout=20.0)
        probe.wait_for_samples(0.1, timeout=20.0)
        # FLOOD_COMMANDS on each valve topic as fast as this process can publish,
        # alternating openings; then +2 mm / -2 mm at 20 Hz.
        flood_start = stamp_seconds(probe.joint_states[-1])
        for sent in range(FLOOD_COMMANDS):
            probe.publish((0.001, 0.003)[sent % 2], -0.002)
            if sent % 50 == 0:
                executor.spin_once(timeout_sec=0.0)
        flood_end = stamp_seconds(probe.joint_states[-1])
        probe.hold(0.002, -0.002)               # then a controller's pace again
        status = probe.latest_diagnostics(
            lambda s: diagnostic_values(s)['valve_a [m]'] == '0.002', 10.0,
            'the last command in /diagnostics')
        stamps = [stamp_seconds(m) for m in probe.joint_states]
        speed = probe.mean_speed(0.5)
    finally:
        code, output = motor.stop(signal.SIGINT)
    assert code == 0, output
    assert 'Traceback' not in output
    # The loop kept running and publishing through the flood, in order (on the node's
    # own stamps; how late its ticks were under the flood: bench/flood.py).
    assert any(flood_start < stamp <= flood_end for stamp in stamps), \
        'no joint_states while the flood ran'
    assert np.all(np.diff(stamps) > 0.0)
    values = diagnostic_values(status)
    assert values['valve_b [m]'] == '-0.002' and values['watchdog'] == 'ok'
    assert speed > 20.0


def test_a_recorder_killed_with_sigkill_leaves_what_it_flushed(
        ros_context, executor, tmp_path) -> None:
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml'))])
    recorder = start_recorder('-o', 'bag', '--topics', '/joint_states', cwd=tmp_path)
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_samples(0.1, timeout=20.0)

        def flushed() -> int:
            """The joint_states that a reader of the live bag finds in complete chunks."""
            try:
                return recover(tmp_path / 'bag', tmp_path / 'peek',
                               overwrite=True).get('/joint_states', 0)
            except ValueError:                  # no file yet, or not even its magic
                return 0
        # 3 s of joint_states flushed after the probe's first one (at most 1 s of them
        # older, still unflushed then): the probe's record then covers at least 2 s of
        # what the bag holds, however late discovery made it join.
        wanted = flushed() + 300
        deadline = time.monotonic() + 30.0
        while flushed() < wanted:
            assert time.monotonic() < deadline, 'timed out waiting for a flushed chunk'
            probe.spin_for(0.2)
        before = flushed()
        killed_at = probe.now()
        os.killpg(recorder.pid, signal.SIGKILL)
        recorder.wait(timeout=10.0)
        probe.spin_for(0.5)                     # the probe takes what it has been sent
    finally:
        stop_process(recorder)
        motor.stop(signal.SIGINT)
    assert not (tmp_path / 'bag' / 'metadata.yaml').exists()    # never closed
    counts = recover(tmp_path / 'bag', tmp_path / 'recovered')
    assert counts['/joint_states'] >= before
    stamps = np.array([stamp_seconds(m) for m in
                       read_bag(tmp_path / 'recovered')['/joint_states']['messages']])
    # What was recovered has no holes: every state the probe received in that time.
    received = np.array([stamp_seconds(m) for m in probe.joint_states])
    overlap = received[(received >= max(stamps[0], received[0])) & (received <= stamps[-1])]
    assert len(overlap) > 100
    assert np.array_equal(stamps[stamps >= overlap[0]], overlap)
    # And what was lost is the last unflushed second or so (at most two flush periods
    # and a margin for a loaded machine).
    assert killed_at - stamps[-1] < 2 * FLUSH_PERIOD + 1.0
