"""The installed motor_node executable as a subprocess, talked to over DDS."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from node_harness import Probe, periods_per_revolution, spin_until, stamp_seconds

from airmotor_sim.harness.processes import NodeProcess, shipped_config


def test_installed_node_uses_n_from_the_yaml_and_stops_cleanly_on_sigint(
        ros_context, executor) -> None:
    # 5 vanes from the shipped file: the chamber pressure ripples 5 times per revolution.
    # Publishing at 500 Hz resolves the ripple (about 43 Hz at this speed).
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor_n5.yaml')),
                                       '-p', 'publish_rate:=500.0'])
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_subscribers(timeout=20.0)
        probe.hold(0.002, -0.002)
        probe.wait_for_samples(0.3)
        # Six revolutions, however much wall time they take: a motor on a loaded machine
        # (or on the plain kernels of a cold start) may drop time, and a window of a few
        # revolutions is dominated by the run-up, not by the ripple.
        first = len(probe.joint_states)
        spin_until(executor, lambda: len(probe.joint_states) > first
                   and probe.joint_states[-1].position[0]
                   - probe.joint_states[first].position[0] >= 6 * 2 * np.pi,
                   60.0, 'six revolutions')
        samples = list(probe.joint_states[first:])
        # The pressures come on their own topic: wait until the window's last one is in.
        spin_until(executor, lambda: bool(probe.pressure_a) and stamp_seconds(
            probe.pressure_a[-1]) >= stamp_seconds(samples[-1]), 10.0, 'chamber_a/pressure')
    finally:
        rc, output = motor.stop(signal.SIGINT)
    assert rc == 0, output
    assert 'Traceback' not in output
    assert 'air motor ready: vanes = 5' in output
    speed = float(np.mean([m.velocity[0] for m in samples]))
    assert speed > 50.0
    by_stamp = {stamp_seconds(m): m.fluid_pressure for m in probe.pressure_a}
    matched = [(m.position[0], by_stamp[stamp_seconds(m)]) for m in samples
               if stamp_seconds(m) in by_stamp]
    assert len(matched) >= 0.95 * len(samples), 'chamber_a/pressure samples missing'
    angles, pressure = np.array(matched).T
    assert periods_per_revolution(angles, pressure) == pytest.approx(5.0, abs=0.3)


def test_installed_node_exits_zero_on_sigterm(ros_context, executor) -> None:
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml'))])
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_samples(0.1, timeout=20.0)
    finally:
        rc, output = motor.stop(signal.SIGTERM)
    assert rc == 0, output
    assert 'Traceback' not in output


#: Start-up files that break a rule, and what the one error line must say.
INVALID_START_UPS = [
    ('vanes: 2', "parameter 'vanes' = 2: must be an integer >= 3 and <= 256"),
    ('rotor_radius: 0.034', 'rotor_radius + eccentricity must be <= body_radius'),
    ('vane_transition: 5', "parameter 'vane_transition' = 5: must be one of 'paper'"),
    ('publish_rate: 2000.0', "parameter 'publish_rate' = 2000.0: must be <= physics_rate"),
    ('inertia: -1.0', "parameter 'inertia' = -1.0: must be a finite number > 0"),
    ('real_time_factor: 5.0', "parameter 'real_time_factor' = 5.0: must be 1 unless "
                              'publish_clock is true'),
    ('lockstep: true', "parameter 'lockstep' = True: needs publish_clock true"),
    ('publish_clock: 1', "parameter 'publish_clock' = 1: must be true or false"),
    ('vanes: [8', 'is not valid YAML'),
    (None, 'cannot be read: No such file or directory'),
]


def test_invalid_start_up_gives_one_error_line_and_exit_code_2(
        ros_domain_id, tmp_path: Path) -> None:
    # All at once: each process spends its seconds importing, and they do not meet.
    processes = []
    for index, (yaml_text, message) in enumerate(INVALID_START_UPS):
        path = tmp_path / f'motor_{index}.yaml'
        if yaml_text is not None:
            path.write_text(f'/**:\n  ros__parameters:\n    {yaml_text}\n')
        processes.append(NodeProcess('motor_node', ['--params-file', str(path)]))
    wrong = []
    for motor, (yaml_text, message) in zip(processes, INVALID_START_UPS):
        try:
            motor.process.wait(timeout=60.0)
        finally:
            rc, output = motor.stop()
        lines = output.strip().splitlines()
        if not (rc == 2 and len(lines) == 1 and '[ERROR]' in lines[0]
                and message in lines[0]):
            wrong.append(f'{yaml_text!r}: exit code {rc}, said {output!r}')
    assert not wrong, '\n'.join(wrong)


def _fifo_permitted() -> bool:
    """Whether this environment lets a process put a thread on SCHED_FIFO."""
    probe = subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler('
                            '0, os.SCHED_FIFO, os.sched_param(50))'], capture_output=True)
    return probe.returncode == 0


def _fifo_threads(pid: int) -> list[int]:
    threads = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            if os.sched_getscheduler(int(task.name)) == os.SCHED_FIFO:
                threads.append(int(task.name))
        except (ProcessLookupError, FileNotFoundError):
            pass
    return threads


@pytest.mark.skipif(not _fifo_permitted(), reason='this environment does not allow SCHED_FIFO')
def test_physics_priority_puts_the_physics_thread_on_sched_fifo(ros_context, executor) -> None:
    motor = NodeProcess('motor_node', ['-p', 'physics_priority:=50'])
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_samples(0.2, timeout=20.0)
        threads = _fifo_threads(motor.process.pid)
        priorities = [os.sched_getparam(tid).sched_priority for tid in threads]
    finally:
        rc, output = motor.stop(signal.SIGINT)
    assert rc == 0, output
    assert priorities == [50]                 # the physics thread only
    assert 'physics thread on SCHED_FIFO, priority 50' in output


def test_a_refused_physics_priority_is_reported_and_the_node_runs_on(
        ros_context, executor) -> None:
    # Without CAP_SYS_NICE (root) or with an rtprio limit of 0 (anyone else).
    prefix = (['setpriv', '--bounding-set=-sys_nice'] if os.geteuid() == 0
              else ['prlimit', '--rtprio=0'])
    motor = NodeProcess('motor_node', ['-p', 'physics_priority:=50'], prefix=prefix)
    try:
        probe = Probe(ros_context, executor)
        probe.wait_for_samples(0.2, timeout=20.0)
        threads = _fifo_threads(motor.process.pid)
    finally:
        rc, output = motor.stop(signal.SIGINT)
    assert rc == 0, output
    assert threads == []
    assert ('physics_priority = 50: SCHED_FIFO refused ([Errno 1] Operation not permitted); '
            'the physics thread runs on normal scheduling') in output
