"""Benchmark of issues 8 and 15: command floods against the physics loop of motor_node.

Runs the installed ``motor_node`` (config/motor.yaml) as a process. This process holds
the valves at +2 mm / -2 mm at 50 Hz for a quiet window, then publishes both valve
commands at 1 kHz per topic (a fast external controller) and at ``--rate`` (10 kHz,
as fast as a Python publisher goes), each for ``--seconds``, from a thread of its own.
Ticks, late ticks (more than half a physics period after they were due) and dropped
simulated time come from the node's /diagnostics over the windows between reports;
*behind* is the share of the ticks due in the window (its length on the node clock
times the loop's nominal rate: ``publish_rate`` with batched ticks, the default, else
``physics_rate``) that did not run. Baselines of each window: bare sleep loops in
processes of their own (:mod:`airmotor_sim.harness.bare_loop`) measured alongside, at
1 kHz and at the node's loop rate (100 Hz: batched ticks at the default publish rate).
Targets: at 1 kHz the late ticks at most twice the bare loop's; at 10 kHz no simulated
time dropped. *Stolen*: the share of the machine's CPU time the host (a virtual
machine's hypervisor) took in the window, lateness no process here can avoid.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/flood.py [--rate 10000] [--seconds 10] [--output out/bench/flood.csv]
"""

from __future__ import annotations

import argparse
import time

import rclpy
from rclpy.context import Context

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.bare_loop import BareLoopProcess
from airmotor_sim.harness.flooding import Flooder, wait_for_report
from airmotor_sim.harness.host import load_average, machine, machine_cpu_times, stolen_share
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.offline.tables import print_table, write_table_csv

#: Rate of the controller-like flood, commands per second per topic.
CONTROLLER_RATE = 1000.0
#: The node's loop rate at the defaults (batched ticks: the publish rate), the rate of
#: the second bare loop.
LOOP_RATE = NodeConfig().publish_rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=10000.0,
                        help='commands per second on each valve topic of the hard flood')
    parser.add_argument('--seconds', type=float, default=10.0, help='length of each window, s')
    parser.add_argument('--output', default='out/bench/flood.csv')
    options = parser.parse_args()
    print(f'machine: {machine()}; {load_average()} at the start')
    context = Context()
    rclpy.init(context=context)
    rows, table = [], []
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml'))])
    flooder = Flooder(context)
    try:
        wait_for_report(flooder.reports)
        time.sleep(2.0)                      # past the start-up transient
        for label, rate in (('quiet, 50 Hz', 50.0), ('1 kHz per topic', CONTROLLER_RATE),
                            (f'{options.rate:g} Hz per topic', options.rate)):
            bare = BareLoopProcess(options.seconds)
            bare_at_loop_rate = BareLoopProcess(options.seconds, LOOP_RATE)
            machine0 = machine_cpu_times()
            ticks, due, late, dropped, sent = flooder.run(options.seconds, rate)
            stolen = stolen_share(machine0)
            loop = bare.result(options.seconds + 30.0)
            loop_at_rate = bare_at_loop_rate.result(options.seconds + 30.0)
            share = late / max(ticks, 1)
            ratio = share / loop.late_fraction if loop.late else float('inf')
            ratio_at_rate = (share / loop_at_rate.late_fraction if loop_at_rate.late
                             else float('inf'))
            behind = 1.0 - ticks / due
            table.append([label, f'{sent:.0f}', str(ticks), f'{100 * behind:.2f}',
                          f'{100 * share:.2f}', f'{100 * loop.late_fraction:.2f}',
                          f'{ratio:.2f}', f'{100 * loop_at_rate.late_fraction:.2f}',
                          f'{ratio_at_rate:.2f}', f'{dropped:.4f}', f'{100 * stolen:.2f}'])
            rows.append([label, sent, ticks, due, behind, late, share, loop.late_fraction,
                         ratio, loop_at_rate.late_fraction, ratio_at_rate, dropped, stolen])
    finally:
        flooder.destroy()
        code, _ = motor.stop()
    print_table(['window', 'commands/s per topic', 'ticks', 'behind %', 'late %',
                 'bare 1 kHz late %', 'ratio', f'bare {LOOP_RATE:g} Hz late %', 'ratio',
                 'dropped s', 'stolen %'], table)
    print(f'{load_average()} at the end; motor_node exit code {code}')
    rclpy.shutdown(context=context)
    written = write_table_csv(options.output, [
        'window', 'commands per s per topic', 'ticks', 'ticks due', 'behind fraction',
        'late ticks', 'late fraction', 'bare loop late fraction', 'late ratio to bare loop',
        'bare loop at the loop rate late fraction', 'late ratio to bare loop at the loop rate',
        'dropped time s', 'stolen share'], rows)
    print(f'wrote {written}')


if __name__ == '__main__':
    main()
