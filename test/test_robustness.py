"""Faults between the nodes: the installed motor_node and speed_controller killed and restarted.

Each node runs as ``ros2 run`` would run it, in its own process group
(:class:`~airmotor_sim.closed_loop_ros.NodeProcess`); :class:`Recorder` publishes the
setpoint from the test and records joint_states, valve_a/command and /diagnostics.
"""

from __future__ import annotations

import signal
from typing import Iterator

import pytest

from airmotor_sim.closed_loop_ros import NodeProcess, Recorder, shipped_config, start_loop
from airmotor_sim.node_config import NodeConfig
from airmotor_sim.speed_control import ControllerConfig

SETPOINT = 30.0         # rad/s
TOLERANCE = 0.02        # of the setpoint, on the mean speed over 0.5 s
#: Slack on top of a timeout for a loaded 2-core machine (scheduling, discovery, 1 Hz
#: diagnostics).
MARGIN = 2.0            # s
AT_REST = 0.05          # rad/s


@pytest.fixture
def loop(ros_context) -> Iterator[tuple[dict[str, NodeProcess], Recorder]]:
    """Both nodes running and connected, the setpoint reached; every process stopped after."""
    motor, controller = start_loop()
    processes = {'motor': motor, 'controller': controller}
    recorder = Recorder(ros_context)
    try:
        recorder.wait_for_loop()
        reach_setpoint(recorder)
        yield processes, recorder
    finally:
        recorder.destroy()
        for process in processes.values():
            process.stop(signal.SIGINT)


def reach_setpoint(recorder: Recorder, timeout: float = 20.0) -> None:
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


