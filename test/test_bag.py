"""The rclpy-free bag core: topic plan, QoS choice, bag writer and output checks."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
)
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from airmotor_sim.interfaces import TOPIC_TYPES
from airmotor_sim.recording.bag import (
    BAG_VERSION,
    SUBSCRIPTION_DEPTH,
    BagExistsError,
    BagWriter,
    UnknownTypeError,
    duration_to_qos_time,
    incompatibility,
    plan_topics,
    recover,
    requested_qos,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def resolve_in_m1(name: str) -> str:
    """Name expansion of a node in namespace /m1 (no remapping)."""
    return name if name.startswith('/') else '/m1/' + name


def offer(reliability: QosReliability, durability: QosDurability) -> Qos:
    t = duration_to_qos_time(0)
    return Qos(QosHistory.KEEP_LAST, 10, reliability, durability, t, t,
               QosLiveliness.AUTOMATIC, t, False)


def test_default_plan_resolves_relative_names_and_knows_their_types() -> None:
    plan = plan_topics(None, resolve_in_m1)
    assert [t.name for t in plan] == [
        '/m1/joint_states', '/m1/chamber_a/pressure', '/m1/chamber_b/pressure',
        '/m1/chamber_a/temperature', '/m1/chamber_b/temperature', '/m1/cell_pressures',
        '/m1/valve_a/command', '/m1/valve_b/command', '/m1/speed_setpoint',
        '/m1/load_torque', '/diagnostics', '/m1/ground_truth/joint_states',
        '/m1/ground_truth/chamber_a/pressure', '/m1/ground_truth/chamber_b/pressure',
        '/m1/faults']
    assert [t.msgtype for t in plan] == list(TOPIC_TYPES.values())


def test_requested_plan_keeps_order_drops_duplicates_and_leaves_unknown_types_open() -> None:
    plan = plan_topics(['/lab/temp', 'joint_states', '/m1/joint_states', 'other'],
                       resolve_in_m1)
    assert plan == [('/lab/temp', None), ('/m1/joint_states', 'sensor_msgs/msg/JointState'),
                    ('/m1/other', None)]
    with pytest.raises(ValueError, match='empty topic name'):
        plan_topics([' '], resolve_in_m1)


def test_requested_qos_matches_every_offer() -> None:
    reliable = offer(QosReliability.RELIABLE, QosDurability.VOLATILE)
    best_effort = offer(QosReliability.BEST_EFFORT, QosDurability.VOLATILE)
    latched = offer(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    for offers, reliability, durability in [
            ((), QosReliability.RELIABLE, QosDurability.VOLATILE),
            ((reliable,), QosReliability.RELIABLE, QosDurability.VOLATILE),
            ((reliable, best_effort), QosReliability.BEST_EFFORT, QosDurability.VOLATILE),
            ((latched,), QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
            ((latched, reliable), QosReliability.RELIABLE, QosDurability.VOLATILE)]:
        qos = requested_qos(offers)
        assert (qos.reliability, qos.durability) == (reliability, durability)
        assert qos.history == QosHistory.KEEP_LAST and qos.depth == SUBSCRIPTION_DEPTH
        assert all(incompatibility(qos, o) is None for o in offers)
    assert 'best effort' in incompatibility(requested_qos(()), best_effort)
    assert 'volatile' in incompatibility(requested_qos((latched,)), reliable)


def test_duration_split_and_infinity() -> None:
    assert duration_to_qos_time(1_500_000_000) == (1, 500_000_000)
    assert duration_to_qos_time(2**63 - 1) == (9223372036, 854775807)


def _float64(value: float) -> bytes:
    msg = TYPESTORE.types['std_msgs/msg/Float64'](data=value)
    return bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/Float64'))


def test_writer_output_reads_back_with_metadata(tmp_path: Path) -> None:
    latched = offer(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/x', 'std_msgs/msg/Float64', [latched])
        bag.add_topic('/y', 'std_msgs/msg/Float64')
        for i in range(5):
            bag.write('/x', 1000 + 10 * i, _float64(i))
        bag.write('/y', 1005, _float64(-1.0))
        assert bag.counts == {'/x': 5, '/y': 1}
        with pytest.raises(ValueError, match='already in the bag'):
            bag.add_topic('/x', 'std_msgs/msg/Float64')
        with pytest.raises(UnknownTypeError, match='my_pkg/msg/Thing'):
            bag.add_topic('/z', 'my_pkg/msg/Thing')
    assert bag.closed
    with pytest.raises(ValueError, match='closed'):
        bag.write('/x', 2000, _float64(0))
    bag.close()  # a second close does nothing

    # As rosbag2 names them: <bag>_0.mcap for the first file.
    assert sorted(p.name for p in (tmp_path / 'b').iterdir()) == ['b_0.mcap', 'metadata.yaml']
    with Reader(tmp_path / 'b') as reader:
        read = [(c.topic, t, TYPESTORE.deserialize_cdr(raw, c.msgtype).data)
                for c, t, raw in reader.messages()]
        assert reader.start_time == 1000
    assert read == [('/x', 1000, 0.0), ('/y', 1005, -1.0), ('/x', 1010, 1.0),
                    ('/x', 1020, 2.0), ('/x', 1030, 3.0), ('/x', 1040, 4.0)]
    info = yaml.safe_load((tmp_path / 'b/metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == BAG_VERSION == 8
    assert info['storage_identifier'] == 'mcap' and info['message_count'] == 6
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['b_0.mcap']
    assert [f['path'] for f in info['files']] == ['b_0.mcap']
    # The rosbag2 metadata record at the end of the MCAP file says the same.
    embedded = (tmp_path / 'b' / 'b_0.mcap').read_bytes()
    assert b'ros_distro: jazzy' in embedded and b'ros_distro: rosbags' not in embedded
    assert info['starting_time']['nanoseconds_since_epoch'] == 1000
    assert info['duration']['nanoseconds'] == 40
    x = info['topics_with_message_count'][0]
    assert x['message_count'] == 5
    qos_text = x['topic_metadata']['offered_qos_profiles']
    assert isinstance(qos_text, str)      # version 8: a YAML string, as Jazzy reads it
    assert yaml.safe_load(qos_text)[0]['durability'] == QosDurability.TRANSIENT_LOCAL.value
    assert x['topic_metadata']['type_description_hash'] == \
        TYPESTORE.hash_rihs01('std_msgs/msg/Float64')


def test_existing_output_is_refused_unless_overwrite_and_a_bag(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/x', 'std_msgs/msg/Float64')
        bag.write('/x', 1, _float64(1.0))
    with pytest.raises(BagExistsError, match="'.*b' already exists.*--overwrite"):
        BagWriter(tmp_path / 'b')
    with BagWriter(tmp_path / 'b', overwrite=True) as bag:   # replaces the old bag
        pass
    with Reader(tmp_path / 'b') as reader:
        assert reader.message_count == 0
    (tmp_path / 'empty').mkdir()
    BagWriter(tmp_path / 'empty', overwrite=True).close()
    (tmp_path / 'file.txt').write_text('data')
    (tmp_path / 'dir').mkdir()
    (tmp_path / 'dir' / 'keep.txt').write_text('data')
    for name in ('file.txt', 'dir'):
        with pytest.raises(BagExistsError, match='not a rosbag2 bag directory'):
            BagWriter(tmp_path / name, overwrite=True)
    assert (tmp_path / 'file.txt').read_text() == 'data'
    assert (tmp_path / 'dir' / 'keep.txt').read_text() == 'data'


def float64(value: float) -> bytes:
    return TYPESTORE.serialize_cdr(TYPESTORE.types['std_msgs/msg/Float64'](data=value),
                                   'std_msgs/msg/Float64')


def test_recover_reads_what_was_flushed_before_the_writer_died(tmp_path: Path) -> None:
    reliable = offer(QosReliability.RELIABLE, QosDurability.VOLATILE)
    bag = BagWriter(tmp_path / 'live')
    bag.add_topic('/a', 'std_msgs/msg/Float64', [reliable])
    for i in range(10):
        bag.write('/a', 1000 + i, float64(i))
    bag.flush()
    bag.add_topic('/b', 'std_msgs/msg/Float64')
    for i in range(10, 15):
        bag.write('/a', 1000 + i, float64(i))
        bag.write('/b', 1000 + i, float64(-i))
    bag.flush()
    bag.write('/a', 2000, float64(99.0))        # never flushed: lost with the process
    # A copy of the directory now is what SIGKILL leaves: no summary, no metadata.yaml.
    shutil.copytree(tmp_path / 'live', tmp_path / 'killed')
    bag.close()
    assert not (tmp_path / 'killed' / 'metadata.yaml').exists()
    assert recover(tmp_path / 'killed', tmp_path / 'recovered') == {'/a': 15, '/b': 5}
    with Reader(tmp_path / 'recovered') as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert by_topic['/a'].ext.offered_qos_profiles == [reliable]
        rows = [(c.topic, t, TYPESTORE.deserialize_cdr(raw, c.msgtype).data)
                for c, t, raw in reader.messages()]
    assert [r for r in rows if r[0] == '/a'] == [('/a', 1000 + i, float(i)) for i in range(15)]
    assert [r for r in rows if r[0] == '/b'] == [('/b', 1000 + i, -float(i))
                                                 for i in range(10, 15)]
    assert sorted(p.name for p in (tmp_path / 'recovered').iterdir()) == [
        'metadata.yaml', 'recovered_0.mcap']
    # A closed bag recovers whole (its summary records are skipped).
    assert recover(tmp_path / 'live', tmp_path / 'again') == {'/a': 16, '/b': 5}


def test_recover_refuses_what_is_not_one_mcap_file(tmp_path: Path) -> None:
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ValueError, match='expected one .mcap file, found 0'):
        recover(tmp_path / 'empty', tmp_path / 'out')
    (tmp_path / 'text').mkdir()
    (tmp_path / 'text' / 'text.mcap').write_text('hello')
    with pytest.raises(ValueError, match='not an MCAP file'):
        recover(tmp_path / 'text', tmp_path / 'out')
