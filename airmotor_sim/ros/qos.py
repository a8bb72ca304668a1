"""The QoS of the package's topics: one profile per kind of topic, for every node.

A publisher and a subscription match only if their profiles are compatible, so the
nodes, the harness and the benchmarks take the profiles from here.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Reliable, keep last 10, volatile: every message reaches a recorder (issue 6) and a
#: late joiner gets no stale command. Publishers of the command topics must be
#: reliable too (the ROS 2 default).
TOPIC_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: /clock as rclcpp's ClockQoS and rclpy's TimeSource: best effort, keep last 1 (a
#: clock reader wants the newest time, not every one).
CLOCK_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
#: The faults topic: reliable, transient local, keep last 1 (a late joiner, a recorder
#: too, gets the faults in force).
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
