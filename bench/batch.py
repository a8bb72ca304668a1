"""Benchmark 2 of issue 7: a sweep of M motors, the batch API against solve_ivp.

M = 1000 motors (N in 4, 6, 8, 12, 16; supply pressure 3-6 bar absolute; load torque
-1 to +0.5 N m; valves +2 mm / -2 mm) are each simulated for 1 s from rest by
:func:`airmotor_sim.offline.batch.run_batch` (the sweep's default solver, BS3 at
rtol = atol = 1e-6, on all CPUs). The
baseline, solve_ivp (LSODA, rtol 1e-6, events at the vane passages) over the same
right-hand side, is timed on a random subset of the same motors in the same run and its
throughput (simulated motor-seconds per wall second) taken from that subset. Accuracy:
mean speed over the second half against solve_ivp at rtol 1e-10 on the subset.
Target: at least 100 times the baseline's throughput, mean-speed error <= 1e-3.

Usage: python bench/batch.py [--motors 1000] [--subset 12] [--output out/bench/batch.csv]
"""

from __future__ import annotations

import argparse
import random
import time

import numpy as np

from airmotor_sim.harness.host import load_average, machine, peak_rss_mib
from airmotor_sim.offline.accuracy import BASELINE_RTOL, REFERENCE_RTOL, adaptive_run
from airmotor_sim.offline.batch import grid, run_batch
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

DURATION = 1.0
TIMES = np.arange(1, 1001) * 1e-3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--motors', type=int, default=1000)
    parser.add_argument('--subset', type=int, default=12)
    parser.add_argument('--output', default='out/bench/batch.csv')
    args = parser.parse_args()
    print(f'{machine()}; {load_average()}')
    loads = args.motors // 25
    _, cases = grid(MotorParams(), ValveCommand(0.002, -0.002), {
        'vanes': [4, 6, 8, 12, 16],
        'supply_pressure': list(np.linspace(3e5, 6e5, 5)),
        'load_torque': list(np.linspace(-1.0, 0.5, loads))})
    solver = SolverConfig()
    run_batch(cases[:2], 0.01, solver)                     # compile outside the timing
    start = time.perf_counter()
    summaries = run_batch(cases, DURATION, solver)
    batch_wall = time.perf_counter() - start
    subset = random.Random(7).sample(range(len(cases)), args.subset)
    start = time.perf_counter()
    for i in subset:
        adaptive_run(cases[i].params, cases[i].command, TIMES, BASELINE_RTOL)
    base_wall = time.perf_counter() - start
    worst = 0.0
    for i in subset:
        ref = adaptive_run(cases[i].params, cases[i].command, TIMES, REFERENCE_RTOL)
        mean_ref = ref[ref[:, 0] >= DURATION / 2, 1].mean()
        worst = max(worst, abs(summaries[i]['mean_speed'] - mean_ref) / max(abs(mean_ref), 1.0))
    batch_rate = len(cases) * DURATION / batch_wall
    base_rate = len(subset) * DURATION / base_wall
    header = ('solver', 'motors', 'wall_s', 'motor_s_per_wall_s', 'ratio_to_baseline',
              'worst_mean_speed_rel_error', 'peak_rss_MiB')
    rows = [(f'solve_ivp LSODA {BASELINE_RTOL:g} (subset)', len(subset), base_wall, base_rate,
             1.0, float('nan'), float('nan')),
            ('run_batch, BS3 1e-6', len(cases), batch_wall, batch_rate, batch_rate / base_rate,
             worst, peak_rss_mib())]
    print_table(header, [(r[0], str(r[1]), f'{r[2]:.2f}', f'{r[3]:.1f}', f'{r[4]:.1f}x',
                          f'{r[5]:.1e}', f'{r[6]:.0f}') for r in rows])
    print(f'wrote {write_table_csv(args.output, header, rows)}')


if __name__ == '__main__':
    main()
