"""The excitation of a calibration recording: valve steps and levels, loads, coast-downs.

``python -m airmotor_sim.harness.excitation`` publishes :data:`EXCITATION` to a running
motor (``valve_a/command``, ``valve_b/command``, ``load_torque``, each every
:data:`REPEAT_PERIOD` s, so that a recorder that matched late, and the valve watchdog,
miss nothing), while ``ros2 run airmotor_sim record`` (or ``ros2 bag record``) records
it; ``python -m airmotor_sim calibrate --recording BAG`` then fits the model to the bag
(docs/characteristics.md, "Calibrating from a recording"). What each step excites:

- first, 1 s with both valves on exhaust: the motor at rest with vented chambers, while
  discovery completes in both directions (a publisher may see a subscriber match
  before the subscriber takes its samples: a step published then would reach the
  recorder but not the motor);
- forward at full, medium, small and very small symmetric openings (A on supply, B on
  exhaust): steady speeds and pressures over the range, so the valves' conductance and
  the friction's speed law;
- asymmetric openings: the split of the pressure drop between valve A and valve B;
- both valves on exhaust: a coast-down to rest with the chambers vented, friction
  against inertia;
- reverse (B on supply): the valves in their other roles;
- both valves closed: leakage (the change of the trapped air's pressures);
- load steps at two openings: the drive torque against friction.

The sequence is for a motor of the stroke of config/motor.yaml (5 mm); ``--stroke``
scales the openings to another, ``--load-scale`` the loads (N m) to a larger motor.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from typing import Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64

from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.interfaces import LOAD_TORQUE, VALVE_A_COMMAND, VALVE_B_COMMAND

#: Period of the repeated commands in s (motor_node's watchdog closes the valves after
#: its ``command_timeout``, 0.5 s by default).
REPEAT_PERIOD = 0.05
#: The stroke the openings of :data:`EXCITATION` are given for, in m.
STROKE = 0.005


@dataclass(frozen=True)
class Step:
    """One level of the excitation, held for ``duration`` s.

    Attributes
    ----------
    valve_a, valve_b : float
        Spool displacements in m (> 0 supply, < 0 exhaust, 0 closed).
    load_torque : float
        Load in N m (negative: braking a rotor that turns forward).
    duration : float
        How long the level is held, s.
    """

    valve_a: float
    valve_b: float
    load_torque: float = 0.0
    duration: float = 1.0


#: The standard excitation, 14 s (see the module docstring for what each step excites).
EXCITATION = (
    Step(-0.005, -0.005),
    Step(0.005, -0.005), Step(0.002, -0.002), Step(0.001, -0.001), Step(0.0005, -0.0005),
    Step(0.005, -0.002), Step(0.002, -0.005), Step(-0.005, -0.005),
    Step(-0.003, 0.003), Step(-0.001, 0.001), Step(0.0, 0.0),
    Step(0.005, -0.005, -1.5), Step(0.002, -0.002, -1.0), Step(-0.005, -0.005),
)


def scaled(steps: Sequence[Step], stroke: float, load_scale: float) -> list[Step]:
    """Return ``steps`` with the openings scaled to ``stroke`` (m) and the loads by
    ``load_scale``."""
    factor = stroke / STROKE
    return [Step(s.valve_a * factor, s.valve_b * factor, s.load_torque * load_scale,
                 s.duration) for s in steps]


class ExcitationDriver:
    """A node that publishes the motor's inputs, repeated, and steps them through a sequence.

    Parameters
    ----------
    context : Context
        The rclpy context to create the node in.
    """

    def __init__(self, context: Context) -> None:
        self.node = Node('excitation', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._publishers = [self.node.create_publisher(Float64, topic, 10)
                            for topic in (VALVE_A_COMMAND, VALVE_B_COMMAND, LOAD_TORQUE)]
        self._values = (0.0, 0.0, 0.0)
        self.node.create_timer(REPEAT_PERIOD, self._publish)

    def _publish(self) -> None:
        for publisher, value in zip(self._publishers, self._values):
            publisher.publish(Float64(data=float(value)))

    def wait_for_subscribers(self, count: int, timeout: float) -> None:
        """Wait until ``count`` subscribers (motor, recorders) take each input topic."""
        spin_until(self.executor, lambda: all(p.get_subscription_count() >= count
                                              for p in self._publishers),
                   timeout, f'{count} subscribers of the valve and load topics')

    def run(self, steps: Sequence[Step]) -> None:
        """Hold each step for its duration (wall time), then close the valves."""
        for step in steps:
            self._values = (step.valve_a, step.valve_b, step.load_torque)
            self._publish()
            deadline = time.monotonic() + step.duration
            while time.monotonic() < deadline:
                self.executor.spin_once(timeout_sec=0.005)
        self._values = (0.0, 0.0, 0.0)
        self._publish()

    def destroy(self) -> None:
        """Destroy the node and its executor."""
        self.executor.shutdown()
        self.node.destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    """Publish the excitation to a running motor; exit code 0, or 2 if none subscribes."""
    parser = argparse.ArgumentParser(
        prog='python -m airmotor_sim.harness.excitation',
        description='Step a running motor through the excitation of a calibration '
                    'recording (docs/characteristics.md).')
    parser.add_argument('--subscribers', type=int, default=2, metavar='N',
                        help='wait for N subscribers of each input topic before starting '
                             '(default 2: the motor and a recorder)')
    parser.add_argument('--stroke', type=float, default=STROKE, metavar='M',
                        help=f'the valves\' stroke in m (default {STROKE:g})')
    parser.add_argument('--load-scale', type=float, default=1.0, metavar='F',
                        help='factor of the loads (default 1)')
    parser.add_argument('--timeout', type=float, default=30.0, metavar='S',
                        help='how long to wait for the subscribers, s (default 30)')
    args = parser.parse_args(argv)
    context = Context()
    rclpy.init(context=context)
    driver = ExcitationDriver(context)
    try:
        driver.wait_for_subscribers(args.subscribers, args.timeout)
        steps = scaled(EXCITATION, args.stroke, args.load_scale)
        print(f'excitation: {len(steps)} steps, {sum(s.duration for s in steps):g} s')
        driver.run(steps)
    except TimeoutError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    finally:
        driver.destroy()
        rclpy.shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
