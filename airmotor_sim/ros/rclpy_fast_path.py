"""motor_node's input fast path: where the package relies on rclpy beyond its public API.

Checked against rclpy 7.1.6 (ROS 2 Jazzy) by ``test/test_rclpy_fast_path.py``, which fails
when one of these internals changes. On this kind of machine a wake-up of the executor per
input message cost more than the physics, and building a Python message was the larger
part of taking one; so motor_node's physics thread takes its inputs itself, serialized,
once per tick:

- :func:`take_waiting` takes through ``Subscription.handle``, the private
  ``_rclpy.Subscription`` binding, exactly as rclpy's executors do
  (``Executor._take_subscription``): ``with handle:`` keeps it from being destroyed
  meanwhile, and ``handle.take_message(msg_type, raw)`` returns ``(message, info)`` or
  None. rclpy has no public call that takes a message outside an executor.
- :class:`HiddenSubscriptions` keeps the executor from taking those messages first: the
  executors (the Python ones and the C++ EventsExecutor) run what the node's
  ``subscriptions`` property yields, which is not a documented extension point. The
  subscriptions stay ordinary subscriptions of the node (in the graph, remapped,
  destroyed with it).
- :func:`float64_data` reads a raw std_msgs/Float64 sample: the 4-byte encapsulation
  header (OMG DDS-XTypes 7.6.3; ``CDR_LE`` from Fast DDS here) and the double. Any other
  encoding goes through rclpy's deserializer.
- :func:`arrival_ns` uses the message info's ``received_timestamp`` (the system time in
  ns when DDS in this process received the sample; 0 where the RMW does not fill it), a
  key of the dict the binding returns.

The serialized publish templates (:mod:`airmotor_sim.ros.serialized`) stay a module of
their own: they use only rclpy's public serializer and ``Publisher.publish`` of bytes,
and check their own layout assumption when they are built.
"""

from __future__ import annotations

import struct
from typing import Any, Hashable, Iterable, Iterator, TypeVar

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from std_msgs.msg import Float64

from airmotor_sim.driver.loop_clock import MAX_CATCH_UP

#: The encapsulation identifier of a little-endian plain-CDR sample (OMG DDS-XTypes 7.6.3).
CDR_LE = b'\x00\x01'
#: The message-info key of the time DDS received a sample (ns of system time).
RECEIVED_TIMESTAMP = 'received_timestamp'

Key = TypeVar('Key', bound=Hashable)


def take_waiting(subscription: Subscription) -> list[tuple[Any, dict[str, int]]]:
    """Take every message waiting on a subscription that no executor runs.

    As rclpy's executors take a message (``Executor._take_subscription``).

    Parameters
    ----------
    subscription : rclpy.subscription.Subscription
        Its messages come serialized (bytes) if it was created with ``raw=True``.

    Returns
    -------
    list of (message, dict)
        Each message with its message info (``received_timestamp``: system time in ns
        when DDS in this process received it; ``source_timestamp``), oldest first.
    """
    taken = []
    with subscription.handle:
        while (message := subscription.handle.take_message(subscription.msg_type,
                                                           subscription.raw)) is not None:
            taken.append(message)
    return taken


def take_float64(subscriptions: Iterable[tuple[Key, Subscription]]
                 ) -> list[tuple[int, Key, float]]:
    """Take every std_msgs/Float64 waiting on raw subscriptions that no executor runs.

    Parameters
    ----------
    subscriptions : iterable of (key, Subscription)
        Raw (``raw=True``) Float64 subscriptions, each with the key it is reported by.

    Returns
    -------
    list of (int, key, float)
        For each message: the time DDS received it (ns of system time, 0 if unknown),
        its subscription's key and its value; per subscription oldest first.
    """
    return [(info[RECEIVED_TIMESTAMP], key, float64_data(message))
            for key, subscription in subscriptions
            for message, info in take_waiting(subscription)]


def float64_data(serialized: bytes) -> float:
    """Return the value of a serialized std_msgs/Float64.

    A little-endian plain-CDR sample (what Fast DDS writes on this kind of machine) is
    the encapsulation header and the double; any other encoding is deserialized by
    rclpy.
    """
    if serialized[:2] == CDR_LE and len(serialized) >= 12:
        return struct.unpack_from('<d', serialized, 4)[0]
    return deserialize_message(serialized, Float64).data


def arrival_ns(received_ns: int, now_ns: int) -> int:
    """Return the node-clock time an input taken at ``now_ns`` acts from.

    The time DDS received it if that is known and recent (within
    :data:`~airmotor_sim.driver.loop_clock.MAX_CATCH_UP` before ``now_ns``); else
    ``now_ns``: an RMW that does not fill the receive time gives 0, and a time outside
    that window cannot be a reception since the last tick.
    """
    if 0 <= now_ns - received_ns <= MAX_CATCH_UP * 1e9:
        return received_ns
    return now_ns


class HiddenSubscriptions(Node):
    """A node whose subscriptions in :attr:`hidden_subscriptions` no executor runs.

    Their messages wait until the node takes them (:func:`take_waiting`). Set
    :attr:`hidden_subscriptions` before the executor next rebuilds its wait set: in the
    node's constructor, or in a callback the executor runs (a lifecycle transition).
    """

    #: The subscriptions left out of :attr:`subscriptions` (none until the node sets them).
    hidden_subscriptions: frozenset[Subscription] = frozenset()

    @property
    def subscriptions(self) -> Iterator[Subscription]:
        """The subscriptions an executor runs: all but :attr:`hidden_subscriptions`."""
        hidden = self.hidden_subscriptions
        return (sub for sub in super().subscriptions if sub not in hidden)
