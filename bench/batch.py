"""Benchmark 2 of issues 7 and 29: a sweep of M motors, the sweep against solve_ivp.

M = 1000 motors (N in 4, 6, 8, 12, 16; supply pressure 3-6 bar absolute; load torque
-1 to +0.5 N m; valves +2 mm / -2 mm) are each simulated for 1 s from rest as
``python -m airmotor_sim sweep`` does it: :func:`airmotor_sim.offline.batch.sweep_rows`
(every case checked, then made, run on all CPUs and summarised one at a time, at the
sweep's default solver, BS3 at rtol = atol = 1e-6) streamed into the CSV. Beside it,
the batch API as it was used before issue 29 (every case made first, then
:func:`~airmotor_sim.offline.batch.run_batch`, the summaries in a list). The baseline,
solve_ivp (LSODA, rtol 1e-6, events at the vane passages) over the same right-hand
side on one core, is timed on a random subset of the same motors in the same run and
its throughput (simulated motor-seconds per wall second) taken from that subset; the
baseline and the sweeps alternate, ``--repeat`` rounds, best of each. Accuracy: mean
speed over the second half against solve_ivp at rtol 1e-10 on the subset.

Memory: the peak of the Python heap (tracemalloc) of a sweep of 100 and of 1000 motors
(0.05 s each, untimed), streamed as the sweep does and collected as before; and the
process's peak RSS. Beside the wall times, the CPU times: on a loaded machine the
sweep's two threads wait for cores more than the baseline's one, and the CPU time per
motor, on two cores, gives the throughput the sweep has when both are free. Targets:
at least 250 times the baseline's one-core throughput on 2 cores (issue 29; 100 before
it), mean-speed error <= 1e-3, memory flat in the number of motors.

Usage: python bench/batch.py [--motors 1000] [--subset 12] [--repeat 2]
       [--output out/bench/batch.csv]
"""

from __future__ import annotations

import argparse
import csv
import os
import random
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Callable

import numpy as np

from airmotor_sim.harness.host import load_average, machine, peak_rss_mib
from airmotor_sim.offline.accuracy import BASELINE_RTOL, REFERENCE_RTOL, adaptive_run
from airmotor_sim.offline.batch import SUMMARY_COLUMNS, grid, run_batch, sweep_rows
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

DURATION = 1.0
TIMES = np.arange(1, 1001) * 1e-3
COMMAND = ValveCommand(0.002, -0.002)


def axes(motors: int) -> dict[str, list]:
    """The grid of ``motors`` motors (a multiple of 25)."""
    return {'vanes': [4, 6, 8, 12, 16],
            'supply_pressure': [float(v) for v in np.linspace(3e5, 6e5, 5)],
            'load_torque': [float(v) for v in np.linspace(-1.0, 0.5, max(motors // 25, 1))]}


def streamed(motors: int, duration: float, path: Path) -> Callable[[], None]:
    """The sweep as ``python -m airmotor_sim sweep`` runs it, rows streamed to ``path``."""
    grid_axes = axes(motors)

    def run() -> None:
        write_table_csv(path, [*grid_axes, *SUMMARY_COLUMNS],
                        sweep_rows(MotorParams(), COMMAND, grid_axes, duration))
    return run


def collected(motors: int, duration: float) -> Callable[[], list]:
    """The batch API as used before issue 29: every case made, the summaries in a list."""
    def run() -> list:
        _, cases = grid(MotorParams(), COMMAND, axes(motors))
        return run_batch(cases, duration)
    return run


def heap_peak_mib(function: Callable[[], object]) -> float:
    """The peak of the Python heap while ``function`` runs, in MiB (tracemalloc)."""
    tracemalloc.start()
    try:
        function()
        return tracemalloc.get_traced_memory()[1] / 2 ** 20
    finally:
        tracemalloc.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--motors', type=int, default=1000)
    parser.add_argument('--subset', type=int, default=12)
    parser.add_argument('--repeat', type=int, default=2)
    parser.add_argument('--output', default='out/bench/batch.csv')
    args = parser.parse_args()
    print(f'{machine()}; {os.cpu_count()} worker threads; best of {args.repeat}; '
          f'{load_average()}')
    _, cases = grid(MotorParams(), COMMAND, axes(args.motors))
    subset = random.Random(7).sample(range(len(cases)), args.subset)
    with tempfile.TemporaryDirectory() as directory:
        sweep_csv = Path(directory) / 'sweep.csv'
        run_batch(cases[:2], 0.01)                     # load the kernels outside the timing
        timed: dict[str, Callable[[], object]] = {
            f'solve_ivp LSODA {BASELINE_RTOL:g}, one core (subset)':
                lambda: [adaptive_run(cases[i].params, cases[i].command, TIMES, BASELINE_RTOL)
                         for i in subset],
            'sweep, rows streamed (BS3 1e-6)': streamed(len(cases), DURATION, sweep_csv),
            'cases made, then run_batch (as before)': collected(len(cases), DURATION),
        }
        best = dict.fromkeys(timed, float('inf'))
        cpu = dict.fromkeys(timed, float('inf'))
        for _ in range(args.repeat):
            for label, function in timed.items():
                start, start_cpu = time.perf_counter(), time.process_time()
                function()
                best[label] = min(best[label], time.perf_counter() - start)
                cpu[label] = min(cpu[label], time.process_time() - start_cpu)
        with sweep_csv.open(newline='') as stream:
            speeds = [float(row['mean_speed']) for row in csv.DictReader(stream)]
        memory = {label: (heap_peak_mib(make(100, 0.05)), heap_peak_mib(make(1000, 0.05)))
                  for label, make in (('sweep, rows streamed (BS3 1e-6)',
                                       lambda m, d: streamed(m, d, sweep_csv)),
                                      ('cases made, then run_batch (as before)', collected))}
    worst = 0.0
    for i in subset:
        ref = adaptive_run(cases[i].params, cases[i].command, TIMES, REFERENCE_RTOL)
        mean_ref = ref[ref[:, 0] >= DURATION / 2, 1].mean()
        worst = max(worst, abs(speeds[i] - mean_ref) / max(abs(mean_ref), 1.0))
    labels = list(timed)
    base_rate = len(subset) * DURATION / best[labels[0]]
    base_cpu_rate = len(subset) * DURATION / cpu[labels[0]]
    # cpu_ratio_2_cores: the throughput on two cores of the CPU time each motor took,
    # against the baseline's on one: what the wall ratio is when both cores are free.
    header = ('run', 'motors', 'wall_s', 'motor_s_per_wall_s', 'ratio_to_baseline',
              'cpu_s', 'cpu_ratio_2_cores', 'worst_mean_speed_rel_error', 'heap_peak_MiB_100',
              'heap_peak_MiB_1000')
    rows = [(labels[0], len(subset), best[labels[0]], base_rate, 1.0, cpu[labels[0]], 1.0,
             float('nan'), float('nan'), float('nan'))]
    for label in labels[1:]:
        rate = len(cases) * DURATION / best[label]
        cpu_rate = 2 * len(cases) * DURATION / cpu[label]
        rows.append((label, len(cases), best[label], rate, rate / base_rate, cpu[label],
                     cpu_rate / base_cpu_rate, worst if 'streamed' in label else float('nan'),
                     *memory[label]))
    print_table(header, [(r[0], str(r[1]), f'{r[2]:.2f}', f'{r[3]:.1f}', f'{r[4]:.1f}x',
                          f'{r[5]:.2f}', f'{r[6]:.1f}x', f'{r[7]:.1e}', f'{r[8]:.2f}',
                          f'{r[9]:.2f}') for r in rows])
    print(f'peak RSS of the process {peak_rss_mib():.0f} MiB; {load_average()}')
    print(f'wrote {write_table_csv(args.output, header, rows)}')


if __name__ == '__main__':
    main()
