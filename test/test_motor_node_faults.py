"""The installed motor_node with sensor models and faults, over DDS, recorded.

One node start-up for: the ground-truth topics beside the measurements, the delay of the
stamps, the FluidPressure variance, the fault services (inject, clear by ~/reset), the
faults topic (transient local, in the bag), /diagnostics naming the faults, the log line
once. (Bad values are refused by the rules of NODE_SPECS: test_sensors.py; the node's
start-up refusal of any such value: test_motor_node_process.py.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from node_harness import Probe, stamp_seconds
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from recording_helpers import read_bag, recorder_running, wait_until
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from airmotor_sim.harness.processes import NodeProcess
from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.interfaces import (
    FAULT_SERVICE_PREFIX,
    FAULTS,
    GROUND_TRUTH_JOINT_STATES,
    GROUND_TRUTH_PRESSURE_A,
    MOTOR_NODE,
    RESET_SERVICE,
)
from airmotor_sim.recording.bag import recover

DELAY = 0.02
NOISE = 1000.0
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _service_name(name: str) -> str:
    return '/' + MOTOR_NODE + '/' + name.removeprefix('~/')


def _recorded_faults(directory: Path) -> int:
    """Faults messages in the complete chunks of the bag being recorded in ``directory``."""
    if not list((directory / 'bag').glob('*.mcap')):
        return 0
    try:
        recovered = recover(directory / 'bag', directory / 'peek', overwrite=True)
    except ValueError:          # just created: its first bytes (the magic) not written yet
        return 0
    return recovered.get('/' + FAULTS, 0)


def _call(probe: Probe, client, request):
    assert client.wait_for_service(timeout_sec=20.0), client.srv_name
    future = client.call_async(request)
    spin_until(probe.executor, future.done, 10.0, client.srv_name)
    return future.result()


def test_sensor_models_and_faults_over_dds_and_in_the_bag(ros_context, executor,
                                                          tmp_path: Path) -> None:
    motor = NodeProcess('motor_node', ['-p', f'sensor_delay:={DELAY}', '-p',
                                       f'pressure_noise_std:={NOISE}', '-p',
                                       'encoder_counts_per_rev:=4096', '-p',
                                       'command_timeout:=0.0'])
    try:
        with recorder_running('-o', 'bag', '--topics', FAULTS, '/diagnostics',
                              cwd=tmp_path) as stopped:
            probe = Probe(ros_context, executor)
            node = probe.node
            truth, truth_pressure, faults = [], [], []
            node.create_subscription(JointState, GROUND_TRUTH_JOINT_STATES, truth.append, 1000)
            node.create_subscription(FluidPressure, GROUND_TRUTH_PRESSURE_A,
                                     truth_pressure.append, 1000)
            node.create_subscription(String, FAULTS, lambda m: faults.append(m.data), LATCHED)
            fault = {name: node.create_client(SetBool, _service_name(FAULT_SERVICE_PREFIX + name))
                     for name in ('leak', 'feedback_loss')}
            reset = node.create_client(Trigger, _service_name(RESET_SERVICE))
            probe.wait_for_subscribers(timeout=60.0)       # numba may compile first
            probe.hold(0.002, -0.002)
            spin_until(executor, lambda: len(probe.joint_states) > 50 and len(truth) > 50
                       and faults == [''], 20.0, 'measurements, ground truth and the faults')
            # The recorder, slow to start on a loaded machine, has the faults in force
            # in its bag (its chunks are flushed every second) before any is injected:
            # a change published before its reader matched would not reach it.
            wait_until(lambda: _recorded_faults(tmp_path) > 0, 30.0,
                       'the faults in force in the recording')

            # Measurements are DELAY old, stamped with their time: the measurement
            # published with each true state is the state DELAY before it.
            measured = np.array([stamp_seconds(m) for m in probe.joint_states])
            gaps = [np.min(np.abs(stamp_seconds(t) - DELAY - measured)) for t in truth[-25:-5]]
            assert np.median(gaps) < 0.0015              # within one physics tick
            assert {p.variance for p in probe.pressure_a} == {NOISE ** 2}
            assert {p.variance for p in truth_pressure} == {0.0}
            step = 2 * np.pi / 4096
            assert all(abs(m.position[0] / step - round(m.position[0] / step)) < 1e-6
                       for m in probe.joint_states)

            answer = _call(probe, fault['leak'], SetBool.Request(data=True))
            assert answer.success and answer.message.startswith('fault injected: leak (')
            spin_until(executor, lambda: faults[-1] == 'leak', 10.0, 'faults = leak')
            # A report of the loop falling behind (a cold start's plain kernels on a
            # loaded machine) is a WARN too and names that instead: wait for the leak's.
            status = probe.latest_diagnostics(
                lambda s: s.level == b'\x01' and 'leak' in s.message, 15.0,
                'a WARN naming the leak')
            assert status.message == 'faults injected: leak'
            assert _call(probe, fault['leak'], SetBool.Request(data=True)).message == (
                'leak already injected')

            _call(probe, fault['feedback_loss'], SetBool.Request(data=True))
            spin_until(executor, lambda: faults[-1] == 'feedback_loss,leak', 10.0,
                       'both faults')
            truth_count = len(truth)
            probe.wait_for_silence(probe.joint_states, 0.3, 10.0,
                                   'joint_states to stop under feedback_loss')
            count = len(probe.joint_states)
            assert len(truth) > truth_count + 10              # the truth goes on

            assert _call(probe, reset, Trigger.Request()).success
            spin_until(executor, lambda: faults[-1] == '' and len(probe.joint_states) > count,
                       10.0, 'the faults cleared and joint_states back')
            wait_until(lambda: (tmp_path / 'bag').exists(), 10.0, 'the bag')
    finally:
        code, log = motor.stop()
    assert code == 0, log
    assert log.count('fault injected: leak') == 1 and log.count('fault cleared: leak') == 1
    assert stopped.code == 0, stopped.err
    bag = read_bag(tmp_path / 'bag')
    recorded = [m.data for m in bag['/' + FAULTS]['messages']]
    assert recorded == ['', 'leak', 'feedback_loss,leak', '']

