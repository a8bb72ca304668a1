"""The rclpy internals motor_node's input fast path relies on (airmotor_sim.ros.rclpy_fast_path),
and the jump callbacks by which its physics thread follows an external /clock
(airmotor_sim.ros.physics_thread.CLOCK_MOVED).

Real rclpy and DDS: each test fails when the internal it names changes (checked against
rclpy 7.1.6, Jazzy).
"""

from __future__ import annotations

import inspect
import struct
import time

import pytest
from node_harness import QOS, spin_until
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from rclpy.subscription import Subscription
from std_msgs.msg import Float64

from airmotor_sim.ros.rclpy_fast_path import (
    CDR_LE,
    RECEIVED_TIMESTAMP,
    HiddenSubscriptions,
    arrival_ns,
    float64_data,
    take_float64,
    take_waiting,
)
from airmotor_sim.ros.physics_thread import CLOCK_MOVED

TOPIC = 'fast_path/value'
MARKER_TOPIC = 'fast_path/marker'


@pytest.mark.parametrize('received, expected', [
    (9_995_000_000, 9_995_000_000),        # received 5 ms before it was taken
    (10_000_000_000, 10_000_000_000),
    (0, 10_000_000_000),                   # an RMW that does not fill the receive time
    (10_000_100_000, 10_000_000_000),      # after the clock reading: not a reception
    (9_000_000_000, 10_000_000_000),       # 1 s old: beyond a tick's catch-up bound
])
def test_an_input_acts_from_its_receive_time_when_that_is_known(received: int,
                                                                 expected: int) -> None:
    assert arrival_ns(received, 10_000_000_000) == expected


@pytest.mark.parametrize('value', [0.0, -0.0025, 1e300, float('inf')])
def test_a_serialized_float64_is_read_in_either_byte_order(value: float) -> None:
    little = serialize_message(Float64(data=value))
    assert little[:2] == CDR_LE                       # what this machine's Fast DDS writes
    # The same sample big-endian (encapsulation 0x0000, CDR_BE) goes through rclpy.
    big = b'\x00\x00' + little[2:4] + struct.pack('>d', value)
    assert float64_data(little) == value
    assert float64_data(big) == value


def test_the_subscription_handle_is_the_binding_with_the_take_the_executors_use() -> None:
    assert isinstance(inspect.getattr_static(Subscription, 'handle'), property)
    assert hasattr(_rclpy.Subscription, '__enter__') and hasattr(_rclpy.Subscription, '__exit__')
    # pybind11 writes the signature first in the docstring: (message type, raw) -> object.
    signature = _rclpy.Subscription.take_message.__doc__.splitlines()[0]
    assert signature == ('take_message(self: rclpy._rclpy_pybind11.Subscription, arg0: object, '
                         'arg1: bool) -> object')


def test_node_subscriptions_is_a_property_a_node_can_override() -> None:
    assert isinstance(inspect.getattr_static(Node, 'subscriptions'), property)
    assert isinstance(inspect.getattr_static(HiddenSubscriptions, 'subscriptions'), property)


@pytest.mark.parametrize('executor_type', [SingleThreadedExecutor, EventsExecutor])
def test_an_executor_leaves_a_hidden_subscription_to_take_waiting(ros_context,
                                                                  executor_type: type) -> None:
    node = HiddenSubscriptions('fast_path', context=ros_context)
    executor = executor_type(context=ros_context)
    try:
        called = []
        hidden = node.create_subscription(Float64, TOPIC, called.append, QOS, raw=True)
        node.hidden_subscriptions = frozenset({hidden})
        seen: list[Float64] = []
        visible = node.create_subscription(Float64, TOPIC, seen.append, QOS)
        marks: list[Float64] = []
        marker = node.create_subscription(Float64, MARKER_TOPIC, marks.append, QOS)
        assert list(node.subscriptions) == [visible, marker]
        publisher = node.create_publisher(Float64, TOPIC, QOS)
        marking = node.create_publisher(Float64, MARKER_TOPIC, QOS)
        executor.add_node(node)
        spin_until(executor, lambda: publisher.get_subscription_count() == 2
                   and marking.get_subscription_count() == 1, 10.0, 'the subscriptions matched')
        before = time.time_ns()
        publisher.publish(Float64(data=0.0025))
        spin_until(executor, lambda: bool(seen), 10.0, 'the message on the visible subscription')
        # An executor that ran the hidden subscription would have taken its message by
        # the time it runs the marker's, published after it; then it never comes here.
        marking.publish(Float64(data=1.0))
        spin_until(executor, lambda: bool(marks), 10.0, 'the marker')
        taken: list = []
        spin_until(executor, lambda: bool(taken.extend(take_waiting(hidden)) or taken), 10.0,
                   'the message on the hidden subscription')
        after = time.time_ns()
        assert called == []
        [(message, info)] = taken
        assert isinstance(message, bytes) and message[:2] == CDR_LE
        assert float64_data(message) == 0.0025 == seen[0].data
        # The receive time the inputs act from: system time, when DDS received it.
        assert before <= info[RECEIVED_TIMESTAMP] <= after
        assert take_waiting(hidden) == []
    finally:
        executor.shutdown()
        node.destroy_node()


def test_take_float64_gives_receive_time_key_and_value_oldest_first(ros_context) -> None:
    node = HiddenSubscriptions('fast_path', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        subscription = node.create_subscription(Float64, TOPIC, lambda _: None, QOS, raw=True)
        node.hidden_subscriptions = frozenset({subscription})
        publisher = node.create_publisher(Float64, TOPIC, QOS)
        executor.add_node(node)
        spin_until(executor, lambda: publisher.get_subscription_count() == 1, 10.0,
                   'the subscription matched')
        for value in (1.0, 2.0, 3.0):
            publisher.publish(Float64(data=value))
        taken: list = []
        spin_until(executor, lambda: len(taken.extend(take_float64([('key', subscription)]))
                                         or taken) == 3, 10.0, 'three messages')
        assert [(key, value) for _, key, value in taken] == [('key', 1.0), ('key', 2.0),
                                                            ('key', 3.0)]
        stamps = [received for received, _, _ in taken]
        assert stamps == sorted(stamps) and stamps[0] > 0
    finally:
        executor.shutdown()
        node.destroy_node()


def test_every_clock_message_that_moves_the_clock_calls_the_jump_callback_after_setting_it(
        ros_context) -> None:
    node = Node('follower', context=ros_context,
                parameter_overrides=[Parameter('use_sim_time', value=True)])
    simulator = Node('simulator', context=ros_context)
    executor = EventsExecutor(context=ros_context)
    try:
        clock = node.get_clock()
        seen: list[int] = []
        handle = clock.create_jump_callback(
            CLOCK_MOVED, post_callback=lambda _jump: seen.append(clock.now().nanoseconds))
        publisher = simulator.create_publisher(Clock, '/clock', 10)
        executor.add_node(node)
        spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0,
                   "the time source's subscription")
        # Moves (the first from 0), a repeat that does not move it, and a move on.
        for stamp in (5_000_000_000, 5_001_000_000, 5_001_000_000, 5_002_000_000):
            publisher.publish(Clock(clock=Time(nanoseconds=stamp).to_msg()))
            spin_until(executor, lambda: clock.now().nanoseconds == stamp, 10.0, 'the clock')
        assert seen == [5_000_000_000, 5_001_000_000, 5_002_000_000]
        handle.unregister()
    finally:
        executor.shutdown()
        simulator.destroy_node()
        node.destroy_node()
