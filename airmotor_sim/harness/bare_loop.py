"""A bare sleep loop in a process of its own: the baseline of the real-time benchmarks.

The loop is motor_node's physics loop with nothing in it: a thread paced by the same
:class:`~airmotor_sim.driver.pacing.Pacer` and the same sleep, whose ticks are late by
the node's own rule: more than :data:`LATE_MARGIN` (half the node's default physics
period) after they were due, which at 1 kHz is an interval above
:data:`~airmotor_sim.driver.loop_clock.LATE_FACTOR` periods. Run next to the nodes under
test for the same window, it shows how late a loop that does no work is on this machine
at this moment, so that the nodes' late ticks can be given as a ratio to it
(bench/realtime.py, bench/flood.py): at 1 kHz, the rate of a tick per physics period,
and at the node's own loop rate (the publish rate, with batched ticks), since a loop
that wakes ten times less often meets a stall of the machine in a ten times larger
share of its ticks.

``python -P -m airmotor_sim.harness.bare_loop --seconds S [--rate HZ]`` prints one JSON
line: ticks, late ticks, late fraction and CPU share of one core.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

from airmotor_sim.driver.loop_clock import LATE_FACTOR
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.pacing import Pacer

#: A tick is late when it comes more than this many s after it was due (the node's rule
#: at its default physics period).
LATE_MARGIN = (LATE_FACTOR - 1.0) * NodeConfig().physics_period


@dataclass(frozen=True)
class LoopFigures:
    """What a bare loop measured over its window.

    Attributes
    ----------
    ticks : int
        Intervals measured.
    late : int
        Intervals longer than LATE_FACTOR periods.
    cpu_share : float
        CPU time of the process per wall second.
    """

    ticks: int
    late: int
    cpu_share: float

    @property
    def late_fraction(self) -> float:
        """Late intervals as a fraction of all intervals."""
        return self.late / self.ticks if self.ticks else float('nan')


def run_loop(seconds: float, rate: float = 1000.0) -> LoopFigures:
    """Run the sleep loop in a thread for ``seconds`` and count its late intervals."""
    period = 1.0 / rate
    counts = [0, 0]

    def loop() -> None:
        pacer = Pacer()
        last = time.monotonic()
        end = last + seconds
        while last < end:
            delay = pacer.delay(period, 1.0)
            if delay > 0.0:
                time.sleep(delay)
            now = time.monotonic()
            counts[0] += 1
            counts[1] += now - last > period + LATE_MARGIN
            last = now

    cpu, wall = time.process_time(), time.monotonic()
    thread = threading.Thread(target=loop, name='bare_loop')
    thread.start()
    thread.join()
    return LoopFigures(counts[0], counts[1],
                       (time.process_time() - cpu) / (time.monotonic() - wall))


class BareLoopProcess:
    """The bare loop started as a process of its own; :meth:`result` waits for its figures.

    Parameters
    ----------
    seconds : float
        Length of the loop's window.
    rate : float
        Loop rate in Hz.
    """

    def __init__(self, seconds: float, rate: float = 1000.0) -> None:
        self.process = subprocess.Popen(
            [sys.executable, '-P', '-m', 'airmotor_sim.harness.bare_loop', '--seconds',
             str(seconds), '--rate', str(rate)], stdout=subprocess.PIPE, text=True,
            start_new_session=True)

    def result(self, timeout: float = 60.0) -> LoopFigures:
        """Wait for the loop to end and return its figures."""
        out, _ = self.process.communicate(timeout=timeout)
        return LoopFigures(**json.loads(out))


def main(argv: list[str] | None = None) -> int:
    """Run the loop and print its figures as one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, required=True)
    parser.add_argument('--rate', type=float, default=1000.0)
    args = parser.parse_args(argv)
    figures = run_loop(args.seconds, args.rate)
    print(json.dumps({'ticks': figures.ticks, 'late': figures.late,
                      'cpu_share': figures.cpu_share}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
