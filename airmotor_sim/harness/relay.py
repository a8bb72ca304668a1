"""A relay node: every Float64 on ``relay/in`` goes out again on ``relay/out``.

The baseline of the command-latency benchmark (bench/realtime.py): a Python node spun as
motor_node is (EventsExecutor, the same QoS), doing nothing but republish. The round
trip through it is what DDS and two Python callbacks cost on this machine at this
moment; motor_node's latency adds the wait for its next tick and publication slot.

``python -P -m airmotor_sim.harness.relay`` runs it until SIGINT or SIGTERM.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import Float64

from airmotor_sim.ros.qos import TOPIC_QOS
from airmotor_sim.ros.support import run_node

#: Topics of the relay, relative.
RELAY_IN, RELAY_OUT = 'relay/in', 'relay/out'


class RelayNode(Node):
    """Republishes each message of ``relay/in`` on ``relay/out`` from its callback."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('relay', **kwargs)
        self._out = self.create_publisher(Float64, RELAY_OUT, TOPIC_QOS)
        self.create_subscription(Float64, RELAY_IN, self._out.publish, TOPIC_QOS)


def main(args: Sequence[str] | None = None) -> int:
    """Run the relay until SIGINT or SIGTERM (exit code 0)."""
    return run_node(RelayNode, 'relay', (), args, EventsExecutor)


if __name__ == '__main__':
    sys.exit(main())
