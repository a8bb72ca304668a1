"""Start-up of motor_node: time from launch to the first joint_states, cold and warm.

Starts the installed ``motor_node`` (config/motor.yaml) as a process, with a subscriber
of ``joint_states`` and ``/diagnostics`` already running in this process, and measures
the wall time from the start of the process to its log line ``air motor ready`` (live),
to the first joint_states received (up to 3 s later where the node's new participant
learns of this process's only from its next periodic announcement, in the baseline too;
docs/performance.md),
to the first diagnostics that said ``kernels: compiled`` (on a cold cache the node goes
live on the plain-Python kernels and switches once a background process has compiled
them), the largest interval between joint_states stamps from the first until 2 s after
the switch (a gap there is a motor that froze; the publish period is 10 ms), the largest
while the node loaded the compiled kernels beside its loop, and the interval across the
switch. The first joint_states is also given as a ratio to the baseline's median, and
each row says whether it meets issue 27's target (first joint_states within
:data:`TARGET_FIRST` s, no interval over :data:`TARGET_GAP` s). Rows:

- cold: ``NUMBA_CACHE_DIR`` an empty directory, as on the first start after an install
  (the node goes live on the plain kernels while a child process compiles them);
- warm: the same directory again (the kernels are loaded from the cache before the node
  goes live);
- plain Python (the baseline of the same run): ``NUMBA_DISABLE_JIT=1``, nothing compiled
  or loaded, the start-up of the node without numba;
- the same, watched as long as the cold start before it was (tens of seconds): the
  baseline of the largest gap, what the machine's load does to a loop over that long.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/startup.py [--repeat 3] [--output out/bench/startup.csv]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from typing import Callable

import rclpy
from rclpy.context import Context

from airmotor_sim.harness.host import machine
from airmotor_sim.harness.startup import measure_start
from airmotor_sim.offline.tables import print_table, write_table_csv

COLD = 'cold (empty kernel cache)'
WARM = 'warm (cached kernels)'
PLAIN = 'plain Python (NUMBA_DISABLE_JIT=1)'
PLAIN_LONG = 'plain Python, watched as long as the cold start'
#: The longest wait in s for a cold start's kernels (a loaded machine).
TIMEOUT = 300.0
#: Issue 27's target: the first joint_states within this many s of the start, and no
#: interval between joint_states longer than this many s afterwards.
TARGET_FIRST = 3.0
TARGET_GAP = 0.1


def _figure(values: list[float | None], pick: Callable[[list[float]], float],
            scale: float = 1.0, digits: int = 2) -> str:
    """``pick`` of the known values, scaled; '-' where none is known (no switch)."""
    known = [v for v in values if v is not None]
    return f'{scale * pick(known):.{digits}f}' if known else '-'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3, help='starts per row')
    parser.add_argument('--output', default='out/bench/startup.csv')
    options = parser.parse_args()
    print(f'machine: {machine()}')
    context = Context()
    rclpy.init(context=context)
    runs: dict[str, list] = {COLD: [], WARM: [], PLAIN: [], PLAIN_LONG: []}
    try:
        for _ in range(options.repeat):
            with tempfile.TemporaryDirectory() as cache:
                for label in (COLD, WARM):      # the same directory: filled, then read
                    runs[label].append(measure_start(context, env={'NUMBA_CACHE_DIR': cache},
                                                     timeout=TIMEOUT))
            runs[PLAIN].append(measure_start(context, env={'NUMBA_DISABLE_JIT': '1'}))
            # The machine's own gaps over a window as long as the cold start's watch.
            cold = runs[COLD][-1]
            runs[PLAIN_LONG].append(measure_start(
                context, env={'NUMBA_DISABLE_JIT': '1'},
                watch=(cold.stamps[-1] - cold.stamps[0]) * 1e-9, timeout=TIMEOUT))
    finally:
        rclpy.shutdown(context=context)
    header = ['start', 'runs', 'live median [s]', 'first joint_states median [s]', 'min [s]',
              'max [s]', 'first joint_states / baseline', 'kernels compiled median [s]',
              'largest gap [ms]', 'largest gap while loading [ms]',
              'largest gap at the switch [ms]', 'target met']
    baseline = statistics.median(t.first_state for t in runs[PLAIN])
    rows = [[label, str(len(times)), _figure([t.live for t in times], statistics.median),
             f'{statistics.median(t.first_state for t in times):.2f}',
             f'{min(t.first_state for t in times):.2f}',
             f'{max(t.first_state for t in times):.2f}',
             f'{statistics.median(t.first_state for t in times) / baseline:.2f}',
             _figure([t.compiled for t in times], statistics.median),
             f'{1e3 * max(t.largest_gap for t in times):.1f}',
             _figure([t.load_gap for t in times], max, 1e3, 1),
             _figure([t.switch_gap for t in times], max, 1e3, 1),
             'yes' if all(t.first_state <= TARGET_FIRST and t.largest_gap <= TARGET_GAP
                          for t in times) else 'no']
            for label, times in runs.items()]
    print_table(header, rows)
    print(f'wrote {write_table_csv(options.output, header, rows)}')


if __name__ == '__main__':
    main()
