"""The two real nodes over DDS: motor_node and speed_controller as installed executables."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import numpy as np
import pytest

from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.evaluation.runners import run_closed_loop
from airmotor_sim.harness.demo import DURATION, SETPOINT_STEPS, demo_scenario, phase_table
from airmotor_sim.harness.processes import start_loop
from airmotor_sim.harness.dds_loop import ScenarioDriver, recorder_matched
from airmotor_sim.physics.params import MotorParams

TOLERANCE = 0.02        # of the setpoint, on the mean speed over 0.5 s


def test_setpoints_published_by_the_test_are_reached_and_held(ros_context) -> None:
    processes = start_loop()
    recorder = ScenarioDriver(ros_context)
    try:
        recorder.wait_for_loop()
        assert all(abs(s[2]) < 1e-9 for s in recorder.samples)        # at rest, setpoint 0
        for setpoint in (30.0, -20.0):
            recorder.set_inputs(setpoint=setpoint)
            since = recorder.now()

            def reached() -> bool:
                return (recorder.samples[-1][0] - since >= 0.5 and
                        abs(recorder.mean_speed(0.5) - setpoint) <= TOLERANCE * abs(setpoint))
            recorder.spin_until(reached, 20.0, f'the mean speed to reach {setpoint:g} rad/s')
            held_from = recorder.samples[-1][0]
            recorder.spin_until(lambda: recorder.samples[-1][0] - held_from >= 1.0, 20.0,
                                'one more second of joint_states')
            assert recorder.mean_speed(1.0) == pytest.approx(setpoint, rel=TOLERANCE)
        # The valve commands are the controller's: finite, within the output limit.
        commands = np.array([c[1] for c in recorder.commands])
        assert np.all(np.isfinite(commands))
        assert np.all(np.abs(commands) <= ControllerConfig().output_limit)
    finally:
        recorder.destroy()
        results = [process.stop(signal.SIGINT) for process in processes]
    for (rc, output), process in zip(results, processes):
        assert rc == 0, f'{process.name}:\n{output}'
        assert 'Traceback' not in output


def test_demo_table_reports_each_phase() -> None:
    # The table of `make demo`, on the offline loop (the DDS run is the next test).
    run = run_closed_loop(MotorParams(), ControllerConfig(), demo_scenario())
    lines = phase_table(run, SETPOINT_STEPS, DURATION)
    assert len(lines) == 2 + len(SETPOINT_STEPS)
    for line, (_, target) in zip(lines[2:], SETPOINT_STEPS):
        reached = float(line.split()[3])
        assert reached == pytest.approx(target, abs=0.01 * abs(target) + 0.05)


def test_a_recording_starts_when_the_recorder_has_a_publisher_for_each_topic() -> None:
    # The recorder's log (record's MATCHED lines): the latest count of a topic counts.
    log = ('[INFO] [1.0] [airmotor_recorder]: /joint_states: matched 1 publisher(s)\n'
           '[INFO] [1.1] [airmotor_recorder]: /valve_a/command: matched 1 publisher(s)\n')
    assert recorder_matched(log, ['joint_states', 'valve_a/command'])
    assert not recorder_matched(log, ['joint_states', 'valve_b/command'])    # none yet
    gone = log + '[INFO] [2.0] [airmotor_recorder]: /joint_states: matched 0 publisher(s)\n'
    assert not recorder_matched(gone, ['joint_states'])


def test_demo_runs_both_nodes_and_prints_what_was_reached(ros_domain_id, tmp_path) -> None:
    result = subprocess.run([sys.executable, '-m', 'airmotor_sim.harness.demo', '--record', 'bag',
                             '--plot', 'demo.png'], capture_output=True, cwd=tmp_path,
                            text=True, timeout=120.0, start_new_session=True)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = [line.split() for line in result.stdout.splitlines()
            if re.match(r'\s+\d+\s+\d', line)]
    assert [float(row[2]) for row in rows] == [target for _, target in SETPOINT_STEPS]
    for row in rows:
        target, reached = float(row[2]), float(row[3])
        assert reached == pytest.approx(target, abs=0.05 * abs(target) + 0.5)
    # The recording: the bag's summary, with the same steps seen in the bag.
    lines = result.stdout.splitlines()
    assert 'wrote demo.png' in lines and (tmp_path / 'demo.png').stat().st_size > 10_000
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    topics = {line.split()[0]: int(line.split()[2]) for line in lines if line.startswith('/')}
    assert {'/joint_states', '/speed_setpoint', '/valve_a/command', '/diagnostics'} <= set(topics)
    assert topics['/joint_states'] > 100 * DURATION * 0.8        # 100 Hz for the whole run
    steps = [[float(x) for x in line.split()] for line in
             lines[lines.index(next(x for x in lines if 'per setpoint step' in x)) + 2:]
             if re.match(r'\s+-?\d+\.\d+\s', line)]
    for step in steps:
        assert step[3] == pytest.approx(step[2], abs=0.05 * abs(step[2]) + 0.5)
    assert [step[2] for step in steps][-3:] == [40.0, -20.0, 0.0]
    assert any(x.startswith('air consumption: ') and ' g/s (from /diagnostics' in x
               for x in lines)
