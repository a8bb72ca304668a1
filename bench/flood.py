"""Benchmark of issue 8's command flood: late physics ticks with 10 kHz valve commands.

Runs the installed ``motor_node`` (config/motor.yaml) as a process. This process holds
the valves at +2 mm / -2 mm (50 Hz) for a quiet window, the baseline of the same run,
then publishes both valve commands at ``--rate`` per topic for ``--seconds``, from a
thread of its own. Late ticks (interval above 1.5 periods) and ticks come from the
node's /diagnostics, over the windows between reports: ticks run against ticks due
(window length on the node clock times ``physics_rate``), late ticks, and simulated
time dropped (by which the model would lag the clock). Rows: the defaults, and
``physics_priority`` 50 (SCHED_FIFO for the physics thread, where the machine allows
it). Target: the loop falls behind by under 1 % of its ticks during the flood; the
stricter reading, under 1 % late ticks, is the "late %" column.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/flood.py [--rate 10000] [--seconds 10] [--output out/bench/flood.csv]
"""

from __future__ import annotations

import argparse
import time

import rclpy
from rclpy.context import Context

from airmotor_sim.harness.flooding import Flooder, wait_for_report
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.offline.benchmarking import machine, print_table, write_csv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=10000.0,
                        help='commands per second on each valve topic')
    parser.add_argument('--seconds', type=float, default=10.0, help='flood duration, s')
    parser.add_argument('--output', default='out/bench/flood.csv')
    options = parser.parse_args()
    print(f'machine: {machine()}')
    context = Context()
    rclpy.init(context=context)
    rows, table = [], []
    for name, extra in (('defaults', []), ('physics_priority 50',
                                           ['-p', 'physics_priority:=50'])):
        motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                           *extra])
        flooder = Flooder(context)
        try:
            wait_for_report(flooder.reports)
            time.sleep(2.0)                  # past the start-up transient
            quiet = flooder.run(options.seconds / 2, 50.0)
            flood = flooder.run(options.seconds, options.rate)
        finally:
            flooder.destroy()
            code, output = motor.stop()
        refused = 'SCHED_FIFO refused' in output
        for label, (ticks, due, late, dropped, sent) in (('quiet (baseline)', quiet),
                                                         ('flood', flood)):
            behind = 100.0 * (1.0 - ticks / due)
            share = 100.0 * late / max(ticks, 1)
            table.append([name + (' (refused)' if refused else ''), label, f'{sent:.0f}',
                          str(ticks), f'{due:.0f}', f'{behind:.2f}', str(late), f'{share:.2f}',
                          f'{dropped:.3f}'])
            rows.append([name, label, f'{sent:.0f}', ticks, f'{due:.1f}', f'{behind:.3f}',
                         late, f'{share:.3f}', f'{dropped:.4f}', code])
    print_table(['motor_node', 'window', 'commands/s per topic', 'ticks', 'due',
                 'behind %', 'late', 'late %', 'dropped s'], table)
    rclpy.shutdown(context=context)
    write_csv(options.output, ['motor_node', 'window', 'commands per s per topic', 'ticks',
                               'ticks due', 'behind percent', 'late ticks', 'late percent',
                               'dropped time s', 'exit code'], rows)


if __name__ == '__main__':
    main()
