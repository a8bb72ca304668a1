"""Start-up of motor_node: time from launch to the first joint_states, cold and warm.

Starts the installed ``motor_node`` (config/motor.yaml) as a process, with a subscriber
of ``joint_states`` already running in this process, and measures the wall time from
the start of the process to the first joint_states received, and the largest interval
between joint_states stamps in the 2 s after it (a gap there is a motor that froze after
going live; the publish period is 10 ms). Rows:

- cold: ``NUMBA_CACHE_DIR`` an empty directory, as on the first start after an install
  (the kernels are compiled);
- warm: the same directory again (the kernels are loaded from the cache);
- plain Python (the baseline of the same run): ``NUMBA_DISABLE_JIT=1``, nothing compiled
  or loaded, the start-up of the node without numba.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/startup.py [--repeat 3] [--output out/bench/startup.csv]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile

import rclpy
from rclpy.context import Context

from airmotor_sim.harness.host import machine
from airmotor_sim.harness.startup import measure_start
from airmotor_sim.offline.tables import print_table, write_table_csv

COLD = 'cold (empty kernel cache)'
WARM = 'warm (cached kernels)'
PLAIN = 'plain Python (NUMBA_DISABLE_JIT=1)'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3, help='starts per row')
    parser.add_argument('--output', default='out/bench/startup.csv')
    options = parser.parse_args()
    print(f'machine: {machine()}')
    context = Context()
    rclpy.init(context=context)
    runs: dict[str, list] = {COLD: [], WARM: [], PLAIN: []}
    try:
        for _ in range(options.repeat):
            with tempfile.TemporaryDirectory() as cache:
                for label in (COLD, WARM):      # the same directory: filled, then read
                    runs[label].append(measure_start(context, env={'NUMBA_CACHE_DIR': cache}))
            runs[PLAIN].append(measure_start(context, env={'NUMBA_DISABLE_JIT': '1'}))
    finally:
        rclpy.shutdown(context=context)
    header = ['start', 'runs', 'first joint_states median [s]', 'min [s]', 'max [s]',
              'largest gap after it [ms]']
    rows = [[label, str(len(times)),
             f'{statistics.median(t.first_state for t in times):.2f}',
             f'{min(t.first_state for t in times):.2f}',
             f'{max(t.first_state for t in times):.2f}',
             f'{1e3 * max(t.largest_gap for t in times):.1f}']
            for label, times in runs.items()]
    print_table(header, rows)
    print(f'wrote {write_table_csv(options.output, header, rows)}')


if __name__ == '__main__':
    main()
