"""airmotor_sim.ros.recorder_node: the installed ``record`` executable over DDS, against
publishers created by the test.

Every message a reliable publisher got acknowledged before the stop signal must be in
the bag: the test waits for the acknowledgements (the messages are then in the
recorder's subscription queues, not necessarily written) and signals at once, so a
recorder that does not drain its queues on stop loses the last ones and fails here.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from airmotor_sim.harness.dds_loop import recorder_matched
from recording_helpers import (
    installed_executable,
    read_bag,
    read_metadata,
    recorder_running,
    wait_until,
)

RELIABLE = QoSProfile(depth=10)
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
ROUNDS = 100
PUBLISH_PERIOD = 0.005
WARM_UP = -1.0
FINAL = [1000.0 + i for i in range(10)]


def _message(msgtype: str, value: float, node: Node):
    """A message of ``msgtype`` that carries ``value`` (so the bag can be checked)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import Float64

    stamp = node.get_clock().now().to_msg()
    if msgtype == 'JointState':
        msg = JointState(name=['rotor_joint'], position=[value], velocity=[value],
                         effort=[0.0])
        msg.header.stamp = stamp
        return msg
    if msgtype == 'FluidPressure':
        msg = FluidPressure(fluid_pressure=1e5 + value)
        msg.header.stamp = stamp
        return msg
    if msgtype == 'DiagnosticArray':
        msg = DiagnosticArray(status=[DiagnosticStatus(
            name='test', values=[KeyValue(key='air supplied [kg]', value=repr(value))])])
        msg.header.stamp = stamp
        return msg
    return Float64(data=value)


def _value(msg) -> float:
    """Inverse of :func:`_message` on a message read back from the bag."""
    if hasattr(msg, 'velocity'):
        return float(msg.velocity[0])
    if hasattr(msg, 'fluid_pressure'):
        return msg.fluid_pressure - 1e5
    if hasattr(msg, 'status'):
        return float(msg.status[0].values[0].value)
    return msg.data


DEFAULTS = {  # absolute name -> (Python type name, bag type, QoS of the test's publisher)
    '/joint_states': ('JointState', 'sensor_msgs/msg/JointState', RELIABLE),
    '/chamber_a/pressure': ('FluidPressure', 'sensor_msgs/msg/FluidPressure', RELIABLE),
    '/chamber_b/pressure': ('FluidPressure', 'sensor_msgs/msg/FluidPressure', RELIABLE),
    '/valve_a/command': ('Float64', 'std_msgs/msg/Float64', RELIABLE),
    '/valve_b/command': ('Float64', 'std_msgs/msg/Float64', RELIABLE),
    '/speed_setpoint': ('Float64', 'std_msgs/msg/Float64', RELIABLE),
    '/load_torque': ('Float64', 'std_msgs/msg/Float64', BEST_EFFORT),
    '/diagnostics': ('DiagnosticArray', 'diagnostic_msgs/msg/DiagnosticArray', RELIABLE),
}


def _classes():
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import Float64
    return {'JointState': JointState, 'FluidPressure': FluidPressure, 'Float64': Float64,
            'DiagnosticArray': DiagnosticArray}


def _publish_all(pubs: dict, node: Node, value: float) -> None:
    for topic, pub in pubs.items():
        pub.publish(_message(DEFAULTS[topic][0], value, node))


def _wait_acked(pubs) -> None:
    # Fast DDS acknowledges on its heartbeat period (3 s by default), so this takes a
    # few seconds; all publishers are acknowledged together.
    for pub in pubs:
        assert pub.wait_for_all_acked(Duration(seconds=10))


def test_default_topics_recorded_completely_until_sigint(tmp_path: Path, ros_context) -> None:
    node = Node('test_publishers', context=ros_context)
    classes = _classes()
    pubs = {topic: node.create_publisher(classes[kind], topic, qos)
            for topic, (kind, _, qos) in DEFAULTS.items()}
    with recorder_running('-o', 'run', cwd=tmp_path) as stopped:
        # The best-effort publisher matches only once the recorder has re-subscribed
        # with best-effort QoS (it starts reliable, the ROS default).
        wait_until(lambda: all(p.get_subscription_count() == 1 for p in pubs.values()),
                   30.0, 'the recorder to subscribe to every default topic')
        _publish_all(pubs, node, WARM_UP)
        # Acknowledged means the recorder's side has matched each publisher too; only
        # then is a message published at the motor's rate sure to reach it.
        _wait_acked(pubs.values())
        for i in range(ROUNDS):
            _publish_all(pubs, node, float(i))
            time.sleep(PUBLISH_PERIOD)     # publishers at 200 Hz, like the motor's topics
        # A final burst and the signal right after it: these messages are still in the
        # recorder's queues (or on their way) when it is told to stop.
        for value in FINAL:
            _publish_all(pubs, node, value)
    assert stopped.code == 0, stopped.err
    assert 'Traceback' not in stopped.err
    assert 'stopped by SIGINT' in stopped.err
    # It said when each subscription had its publisher (what the demo waits for).
    assert recorder_matched(stopped.err, [topic.lstrip('/') for topic in DEFAULTS]), stopped.err

    bag = tmp_path / 'run'
    topics = read_bag(bag)
    assert set(topics) == set(DEFAULTS)
    sent = [WARM_UP] + [float(i) for i in range(ROUNDS)] + FINAL
    for topic, (_, bag_type, qos) in DEFAULTS.items():
        entry = topics[topic]
        assert entry['type'] == bag_type
        values = [_value(m) for m in entry['messages']]
        if qos.reliability == ReliabilityPolicy.RELIABLE:
            assert values == pytest.approx(sent), topic       # none lost, in order
        else:  # best effort: delivery on localhost is not guaranteed, order is
            assert values and values == sorted(values), topic
        stamps = entry['stamps']
        assert all(b > a for a, b in zip(stamps, stamps[1:])), topic

    info = read_metadata(bag)
    assert info['version'] == 8 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap'] and info['ros_distro'] == 'jazzy'
    assert (bag / 'run_0.mcap').is_file()
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {topic: len(entry['messages']) for topic, entry in topics.items()}
    assert info['message_count'] == sum(counts.values())
    all_stamps = [s for entry in topics.values() for s in entry['stamps']]
    assert info['starting_time']['nanoseconds_since_epoch'] == min(all_stamps)
    assert info['duration']['nanoseconds'] == max(all_stamps) - min(all_stamps)
    for item in info['topics_with_message_count']:
        meta = item['topic_metadata']
        assert meta['serialization_format'] == 'cdr'
        publishers = node.get_publishers_info_by_topic(meta['name'])
        assert meta['type_description_hash'] == str(publishers[0].topic_type_hash)
        offered = meta['offered_qos_profiles']
        assert len(offered) == 1     # the test's publisher, as the recorder saw it
        assert offered[0]['reliability'] == DEFAULTS[meta['name']][2].reliability.value
        assert offered[0]['durability'] == DurabilityPolicy.VOLATILE.value
    node.destroy_node()


def test_sigterm_namespace_and_discovered_latched_topic(tmp_path: Path, ros_context) -> None:
    from sensor_msgs.msg import JointState, Temperature

    node = Node('test_publishers', context=ros_context)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    temperature = node.create_publisher(Temperature, '/lab/temperature', latched)
    joints = node.create_publisher(JointState, '/m1/joint_states', RELIABLE)
    # Published before the recorder exists: only a transient-local subscription, chosen
    # because the only publisher offers it, can still record it.
    temperature.publish(Temperature(temperature=21.5))
    with recorder_running('-o', 'bag', '--topics', 'joint_states', '/lab/temperature',
                          '--ros-args', '-r', '__ns:=/m1', cwd=tmp_path,
                          stop_signal=signal.SIGTERM) as stopped:
        wait_until(lambda: joints.get_subscription_count() == 1
                   and temperature.get_subscription_count() == 1, 30.0,
                   'the recorder to subscribe to /m1/joint_states and /lab/temperature')
        joints.publish(_message('JointState', 0.0, node))
        # Matched on the writer's side is not yet received: the late-joining reader
        # fetches 21.5 from the writer's history, which 22.0 would replace (depth 1).
        _wait_acked([joints, temperature])
        for i in range(1, 5):
            joints.publish(_message('JointState', float(i), node))
        temperature.publish(Temperature(temperature=22.0))
        _wait_acked([joints, temperature])
    assert stopped.code == 0, stopped.err
    assert 'Traceback' not in stopped.err and 'stopped by SIGTERM' in stopped.err
    topics = read_bag(tmp_path / 'bag')
    assert set(topics) == {'/m1/joint_states', '/lab/temperature'}
    assert topics['/lab/temperature']['type'] == 'sensor_msgs/msg/Temperature'
    assert [m.temperature for m in topics['/lab/temperature']['messages']] == [21.5, 22.0]
    assert [_value(m) for m in topics['/m1/joint_states']['messages']] == [0., 1., 2., 3., 4.]
    info = read_metadata(tmp_path / 'bag')
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    assert qos['/lab/temperature'][0]['durability'] == DurabilityPolicy.TRANSIENT_LOCAL.value
    node.destroy_node()


def test_a_known_topic_latched_before_the_recorder_started_is_recorded(
        tmp_path: Path, ros_context) -> None:
    # motor_node's faults: a known type (the recorder subscribes at once, before it
    # knows the publisher) latched by the node at its start.
    from std_msgs.msg import String

    node = Node('test_publishers', context=ros_context)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    faults = node.create_publisher(String, '/faults', latched)
    faults.publish(String(data=''))
    with recorder_running('-o', 'bag', '--topics', '/faults', cwd=tmp_path) as stopped:
        wait_until(lambda: [i.qos_profile.durability
                            for i in node.get_subscriptions_info_by_topic('/faults')]
                   == [DurabilityPolicy.TRANSIENT_LOCAL], 30.0,
                   'the recorder to subscribe to /faults transient local')
        _wait_acked([faults])
        faults.publish(String(data='leak'))
        _wait_acked([faults])
    assert stopped.code == 0, stopped.err
    assert '/faults: every publisher latches: re-subscribing' in stopped.err
    assert [m.data for m in read_bag(tmp_path / 'bag')['/faults']['messages']] == ['', 'leak']
    node.destroy_node()


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    """No DDS: the recorder checks its output before it starts ROS."""
    existing = tmp_path / 'old'
    existing.mkdir()
    (existing / 'notes.txt').write_text('keep me')
    for extra in ([], ['--overwrite']):
        proc = subprocess.run([str(installed_executable('record')), '-o', 'old', *extra],
                              cwd=tmp_path, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 1
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('record: error: '), proc.stderr
        assert "'old'" in lines[0]
        assert ('--overwrite' in lines[0]) if not extra else ('not a rosbag2 bag' in lines[0])
        assert (existing / 'notes.txt').read_text() == 'keep me'


def test_invalid_topic_name_is_one_error_line(tmp_path: Path, ros_domain_id: int) -> None:
    proc = subprocess.run([str(installed_executable('record')), '-o', 'bag', '--topics',
                           'joint_states', 'bad name'], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("record: error: invalid topic name 'bad name': topic name must")
    assert not (tmp_path / 'bag').exists()
