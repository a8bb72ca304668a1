"""``live_view``: the motor's topics live in the Foxglove app, over the Foxglove WebSocket protocol.

Node ``live_view``. It subscribes to each topic of its ``topics`` parameter (default:
every topic of motor_node and speed_controller, :data:`airmotor_sim.interfaces.TOPIC_TYPES`;
relative names resolve in the node's namespace, so ``-r __ns:=/left`` views the motor in
``/left`` and remapping works as for any node) and serves them with foxglove-sdk's
WebSocket server on ``host``:``port`` (127.0.0.1:8765). In the Foxglove app: Open
connection, Foxglove WebSocket, ``ws://127.0.0.1:8765``. Each topic is a channel under its
fully qualified name, JSON-encoded (:mod:`airmotor_sim.recording.live`). The server
itself listens on a free port of 127.0.0.1 behind a front on ``host``:``port``
(:mod:`airmotor_sim.recording.subprotocol_front`) that takes clients asking for the
protocol's former subprotocol name ``foxglove.websocket.v1`` (Lichtblick, older Foxglove
apps) as well as those asking for ``foxglove.sdk.v1``, which foxglove-sdk alone takes.

A topic that is not one of the package's is served once it appears in the ROS graph,
with the type its publishers give it. Subscriptions are best effort, keep last 10: they
match every publisher, reliable or not, and a slow viewer never holds one up. A message
is converted only while a client is subscribed to its channel.

foxglove-sdk is optional (pip only, like numba): without it the package works and
``live_view`` says how to install it, exit code 1. An invalid parameter, or a host and
port the server cannot listen on, ends it with one error line and exit code 2.
"""

from __future__ import annotations

import sys
from functools import partial
from typing import Any, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.typesys import Stores, get_typestore

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.recording.bag import plan_topics
from airmotor_sim.recording.live import (
    FOXGLOVE_MISSING,
    LIVE_VIEW_SPECS,
    NODE_NAME,
    LiveViewConfig,
    json_schema,
    log_time,
    message_to_json,
)
from airmotor_sim.recording.subprotocol_front import SubprotocolFront
from airmotor_sim.ros.support import (
    declare_from_spec,
    logger_name,
    message_class,
    remapped_name,
    resolve_topic,
    run_node,
)

try:
    import foxglove
except ImportError:  # pragma: no cover - exercised by a subprocess test
    foxglove = None

#: Best effort matches reliable and best-effort publishers alike.
VIEW_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
#: Where foxglove-sdk's server listens, on a free port, behind the front.
SERVER_HOST = '127.0.0.1'
#: Period in s of the look for topics of unknown type in the ROS graph.
GRAPH_POLL_PERIOD = 0.5


class LiveView(Node):
    """Serve ROS topics to Foxglove: one JSON channel per topic.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).

    Raises
    ------
    ParameterError
        For an invalid parameter, or a host and port the server cannot listen on (the
        node is destroyed first).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._server = None
        self._front: SubprotocolFront | None = None
        self._warned: set[str] = set()
        try:
            defaults = LiveViewConfig().as_dict()
            config = LiveViewConfig.from_mapping({
                name: declare_from_spec(self, spec, list(defaults[name]) if spec.kind is list
                                        else defaults[name])
                for name, spec in LIVE_VIEW_SPECS.items()})
            try:
                plan = plan_topics(config.topics, partial(resolve_topic, self))
            except ValueError as exc:
                raise ParameterError('topics', list(config.topics), str(exc)) from None
            self._server, self._front = self._start_server(config)
        except ParameterError:
            self.destroy_node()
            raise
        self._pending = [topic.name for topic in plan if topic.msgtype is None]
        for topic in plan:
            if topic.msgtype is not None:
                self._serve(topic.name, topic.msgtype)
        self._graph_timer = self.create_timer(
            GRAPH_POLL_PERIOD, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'serving {len(plan)} topics to Foxglove on ws://{config.host}:{self._front.port}: '
            + ', '.join(topic.name for topic in plan))

    def _start_server(self, config: LiveViewConfig) -> tuple[Any, SubprotocolFront]:
        """Start foxglove-sdk's server on a free local port and the front on host:port."""
        try:
            server = foxglove.start_server(name=self.get_fully_qualified_name(),
                                           host=SERVER_HOST, port=0)
        except RuntimeError as exc:
            reason = str(exc).removeprefix('FoxgloveError: ')
            raise ParameterError('port', config.port,
                                 f'cannot be served on host {SERVER_HOST!r}: {reason}') from None
        try:
            return server, SubprotocolFront(config.host, config.port, server.port)
        except OSError as exc:
            server.stop()
            # In the words of foxglove-sdk's own server, which listened there before.
            raise ParameterError('port', config.port,
                                 f'cannot be served on host {config.host!r}: Failed to bind '
                                 f'port: {exc.strerror} (os error {exc.errno})') from None

    def _warn_once(self, topic: str, text: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self.get_logger().warning(text)

    def _serve(self, topic: str, msgtype: str) -> None:
        try:
            subscribed_class = message_class(msgtype, self._typestore.fielddefs)
        except ValueError as exc:
            self._warn_once(topic, f'{topic}: {exc}; not served')
            return
        channel = foxglove.Channel(topic, schema=json_schema(msgtype, self._typestore))
        self.create_subscription(subscribed_class, topic,
                                 partial(self._forward, channel, msgtype), VIEW_QOS, raw=True)

    def _forward(self, channel: Any, msgtype: str, data: bytes) -> None:
        if not channel.has_sinks():
            return
        received = self.get_clock().now().nanoseconds
        message = self._typestore.deserialize_cdr(data, msgtype)
        channel.log(message_to_json(message, self._typestore),
                    log_time=log_time(message, received))

    def _discover(self) -> None:
        """Serve the topics of unknown type that have appeared in the graph."""
        if not self._pending:
            self._graph_timer.cancel()
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in [name for name in self._pending if graph.get(name)]:
            self._pending.remove(topic)
            types = graph[topic]
            if len(types) > 1:
                self.get_logger().warning(f'{topic} has several types {types}; serving '
                                          f'{types[0]}')
            self._serve(topic, types[0])

    def destroy_node(self) -> None:
        """Stop the front and the WebSocket server, then destroy the node."""
        if self._front is not None:
            self._front.stop()
            self._front = None
        if self._server is not None:
            self._server.stop()
            self._server = None
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run live_view until SIGINT or SIGTERM.

    Parameters
    ----------
    args : sequence of str, optional
        Command line (default ``sys.argv``), with ROS arguments after ``--ros-args``.

    Returns
    -------
    int
        0 after a clean stop, 1 without foxglove-sdk, 2 for an invalid parameter or
        params file, or a host and port the server cannot listen on (one error line).
    """
    argv = list(sys.argv if args is None else args)
    if foxglove is None:
        rclpy.logging.get_logger(logger_name(remapped_name(argv, NODE_NAME))).error(
            FOXGLOVE_MISSING)
        return 1
    return run_node(LiveView, NODE_NAME, LIVE_VIEW_SPECS, argv, EventsExecutor)


if __name__ == '__main__':
    sys.exit(main())
