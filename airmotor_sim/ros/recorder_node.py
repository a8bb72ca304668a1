"""``record``: write ROS 2 topics into a rosbag2 bag, like ``ros2 bag record``.

Node ``airmotor_recorder``. It subscribes to each topic as serialized messages (the CDR
bytes that a bag stores), stamps each with its receive time on the node clock and hands
it to :class:`airmotor_sim.recording.bag.BagWriter`. With ``--use-sim-time`` (as ``ros2 bag record
--use-sim-time``) the node clock follows ``/clock``, so the receive times are simulated
times (0 until the first ``/clock`` message arrives); its own timers stay on the steady
clock. On SIGINT or SIGTERM it stops taking new
work, drains what the subscriptions have already received, closes the bag and exits 0.
Every :data:`FLUSH_PERIOD` s it writes what it has as a complete chunk, so that a
recorder killed with SIGKILL leaves a bag that :func:`airmotor_sim.recording.bag.recover` reads.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import time
from datetime import datetime
from functools import partial
from typing import Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
)

from airmotor_sim.interfaces import RECORDER_NODE, TOPIC_TYPES
from airmotor_sim.recording.bag import (
    BagExistsError,
    BagWriter,
    duration_to_qos_time,
    incompatibility,
    plan_topics,
    requested_qos,
)
from airmotor_sim.ros.support import (
    SIGNAL_POLL_PERIOD,
    message_class,
    resolve_topic,
    stop_on_signals,
)

#: Period of the ROS graph check (new topics to discover, publishers with other QoS).
GRAPH_POLL_PERIOD = 0.2
#: After a stop signal: time in s during which messages still arrive and are written
#: (local delivery takes well under that), and the longest time spent draining.
STOP_GRACE = 0.1
DRAIN_TIMEOUT = 2.0
#: Period in s of :meth:`~airmotor_sim.recording.bag.BagWriter.flush`: at most this much of the
#: recording (plus what is in transit) is lost if the recorder is killed with SIGKILL.
FLUSH_PERIOD = 1.0
#: The log line when the publishers a subscription is matched with change: a harness
#: that records a run starts it once the recorder has its publishers
#: (:func:`airmotor_sim.harness.processes.recorder_matched`).
MATCHED = '{topic}: matched {count} publisher(s)'


def _to_bag_qos(profile: QoSProfile) -> Qos:
    """Convert an rclpy QoS profile to the rosbags form (both use the rmw enum values)."""
    return Qos(QosHistory(profile.history.value), profile.depth,
               QosReliability(profile.reliability.value),
               QosDurability(profile.durability.value),
               duration_to_qos_time(profile.deadline.nanoseconds),
               duration_to_qos_time(profile.lifespan.nanoseconds),
               QosLiveliness(profile.liveliness.value),
               duration_to_qos_time(profile.liveliness_lease_duration.nanoseconds),
               profile.avoid_ros_namespace_conventions)


def _to_rclpy_qos(qos: Qos) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy(qos.history.value), depth=qos.depth,
                      reliability=ReliabilityPolicy(qos.reliability.value),
                      durability=DurabilityPolicy(qos.durability.value),
                      liveliness=LivelinessPolicy(qos.liveliness.value))


class Recorder(Node):
    """Subscribe to the planned topics and write every message into a bag.

    Parameters
    ----------
    bag : BagWriter
        Open bag; the caller closes it.
    topics : sequence of str or None
        Topic names to record; None for the defaults
        (:data:`airmotor_sim.interfaces.TOPIC_TYPES`).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``context``).
    """

    def __init__(self, bag: BagWriter, topics: Sequence[str] | None = None,
                 **kwargs: object) -> None:
        super().__init__(RECORDER_NODE, **kwargs)
        self._bag = bag
        self._plan = plan_topics(topics, partial(resolve_topic, self))
        self._subscriptions_by_topic: dict[str, tuple[Subscription, Qos]] = {}
        self._types: dict[str, str] = {}
        self._warned: set[str] = set()
        for topic in self._plan:
            if topic.msgtype is not None:
                self._subscribe(topic.name, topic.msgtype, offers=())
        # Steady clock: with use_sim_time, simulated time may stand still or race.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._graph_timer = self.create_timer(GRAPH_POLL_PERIOD, self._check_graph, clock=steady)
        self._flush_timer = self.create_timer(FLUSH_PERIOD, bag.flush, clock=steady)
        self.get_logger().info(
            f'recording {len(self._plan)} topics to {bag.path}: '
            + ', '.join(t.name for t in self._plan))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _offers(self, topic: str, msgtype: str) -> list[Qos]:
        return [_to_bag_qos(info.qos_profile)
                for info in self.get_publishers_info_by_topic(topic)
                if info.topic_type == msgtype]

    def _subscribe(self, topic: str, msgtype: str, offers: Sequence[Qos]) -> None:
        try:
            msg_class = message_class(msgtype, self._bag.typestore.fielddefs)
        except ValueError as exc:
            self._warn_once(topic, f'{topic}: {exc}; not recorded')
            return
        qos = requested_qos(offers)
        subscription = self.create_subscription(
            msg_class, topic, lambda data, topic=topic: self._on_message(topic, data),
            _to_rclpy_qos(qos), raw=True,
            event_callbacks=SubscriptionEventCallbacks(matched=partial(self._on_matched,
                                                                       topic)))
        self._subscriptions_by_topic[topic] = (subscription, qos)
        self._types[topic] = msgtype

    def _on_matched(self, topic: str, status: object) -> None:
        self.get_logger().info(MATCHED.format(topic=topic, count=status.current_count))

    def _on_message(self, topic: str, data: bytes) -> None:
        stamp = self.get_clock().now().nanoseconds
        if not self._bag.has_topic(topic):
            # Added on the first message, when the publishers are known, so that their
            # offered QoS profiles go into the metadata as ros2 bag record does.
            msgtype = self._types[topic]
            self._bag.add_topic(topic, msgtype, self._offers(topic, msgtype))
        self._bag.write(topic, stamp, data)

    def _check_graph(self) -> None:
        """Subscribe to planned topics that have appeared, re-subscribe on QoS mismatch."""
        graph = dict(self.get_topic_names_and_types())
        for topic in self._plan:
            types = graph.get(topic.name, [])
            if topic.name not in self._subscriptions_by_topic:
                if topic.msgtype is None and types:
                    if len(types) > 1:
                        self._warn_once(topic.name, f'{topic.name} has several types '
                                                    f'{types}; recording {types[0]}')
                    self._subscribe(topic.name, types[0],
                                    self._offers(topic.name, types[0]))
                continue
            if types and self._types[topic.name] not in types:
                self._warn_once(topic.name, f'{topic.name} is published as {types}, '
                                            f'not {self._types[topic.name]}; not recorded')
            self._adapt_qos(topic.name)

    def _adapt_qos(self, topic: str) -> None:
        subscription, qos = self._subscriptions_by_topic[topic]
        offers = self._offers(topic, self._types[topic])
        reasons = {r for r in (incompatibility(qos, offer) for offer in offers) if r}
        # A topic of a known type is subscribed before its publishers are known, volatile.
        # If they all turn out to latch and nothing has come yet, the latched messages
        # (published before the recorder started: motor_node's faults) only reach a
        # transient-local subscription. With a message already recorded, re-subscribing
        # would record the latched one twice.
        if (not reasons and not self._bag.has_topic(topic)
                and requested_qos(offers).durability != qos.durability):
            reasons = {'every publisher latches'}
        if not reasons:
            return
        self.get_logger().info(f'{topic}: {"; ".join(sorted(reasons))}: '
                               're-subscribing with QoS that every publisher matches')
        self.destroy_subscription(subscription)
        del self._subscriptions_by_topic[topic]
        self._subscribe(topic, self._types[topic], offers)

    def drain(self, executor: SingleThreadedExecutor) -> None:
        """Write the messages received up to the stop and those still on the way.

        Messages published just before the stop signal may still be in transit: for
        :data:`STOP_GRACE` s the recorder goes on taking messages, then it takes what the
        subscriptions hold without waiting for more, for at most :data:`DRAIN_TIMEOUT` s
        (publishers that keep the queues full cannot hold it up longer).

        Parameters
        ----------
        executor : SingleThreadedExecutor
            The executor spinning this node.
        """
        self._graph_timer.cancel()
        now = time.monotonic()
        grace_end, deadline = now + STOP_GRACE, now + DRAIN_TIMEOUT
        idle_passes = 0
        # Each spin_once runs at most one callback; after the grace period, two passes
        # in a row that write nothing mean every subscription queue is empty.
        while time.monotonic() < deadline:
            in_grace = time.monotonic() < grace_end
            if not in_grace and idle_passes >= 2:
                break
            before = sum(self._bag.counts.values())
            executor.spin_once(timeout_sec=0.01 if in_grace else 0.0)
            idle_passes = idle_passes + 1 if sum(self._bag.counts.values()) == before else 0


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of the non-ROS command line arguments of ``record``."""
    parser = argparse.ArgumentParser(
        prog='record',
        description='Record ROS 2 topics into a rosbag2 bag (MCAP storage), '
                    'like ros2 bag record. Stop with Ctrl-C (SIGINT) or SIGTERM.')
    parser.add_argument('-o', '--output', metavar='DIR',
                        help='bag directory to create (default: rosbag2_<date>-<time>)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='topics to record (default: ' + ' '.join(TOPIC_TYPES) + ')')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an existing bag at DIR')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='stamp messages with the time on /clock (simulated time)')
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM; return the exit code."""
    argv = list(sys.argv if args is None else args)
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    output = options.output or datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    try:
        bag = BagWriter(output, overwrite=options.overwrite)
    except BagExistsError as exc:
        print(f'record: error: {exc}', file=sys.stderr)
        return 1

    # rclpy's own handlers would shut the context down at once; ours only ask the loop to
    # stop, so that the messages already received can still be taken and written.
    with stop_on_signals() as stop_signal:
        return _record(bag, options, argv, stop_signal)


def _record(bag: BagWriter, options: argparse.Namespace, argv: list[str],
            stop_signal: list[int]) -> int:
    node = None
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            # Only when asked: an override here would beat -p use_sim_time:=true.
            sim_time = [Parameter('use_sim_time', value=True)] if options.use_sim_time else []
            node = Recorder(bag, options.topics, parameter_overrides=sim_time)
        except ValueError as exc:
            print(f'record: error: {exc}', file=sys.stderr)
            bag.close()
            shutil.rmtree(bag.path)   # created above, still empty
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop_signal and rclpy.ok():
            executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
        node.drain(executor)
        counts = bag.counts
        node.get_logger().info(
            f'stopped by {signal.Signals(stop_signal[0]).name if stop_signal else "shutdown"}; '
            f'{sum(counts.values())} messages on {len(counts)} topics in {bag.path}')
    finally:
        bag.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
