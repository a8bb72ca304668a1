"""Benchmark 1 of issues 7 and 15: one motor offline, the package's solvers against solve_ivp.

For N = 4, 8, 16 and both vane transitions, 1 s from rest with valve A at +2 mm and valve
B at -2 mm, sampled every 1 ms:

- ``BS3 1e-6``: the offline simulator (`simulate`) at its defaults, Bogacki-Shampine 3(2)
  under error control at rtol = atol = 1e-6; ``BS3 1e-9``: the same at a tight tolerance;
- ``RK4 node``: the node's integrator at its defaults (RK4, max_step 1e-4 s);
- ``baseline``: scipy.integrate.solve_ivp (LSODA, rtol 1e-6) with terminal events at the
  vane passages over the same right-hand side, what a user would otherwise write;
- the reference: the same adaptive solver at rtol 1e-10.

Printed and written as CSV: wall time per simulated second, the speed-up over the
baseline, and the errors against the reference (relative mean speed over the second half,
max |p_a - p_a_ref|). Targets: >= 10x faster than the baseline at the default and at the
tight tolerance, mean-speed error <= 1e-3, pressure error <= 1 kPa.

Second table (issue 29): ``python -m airmotor_sim simulate`` at its defaults (1 ms
samples) for ``--seconds`` simulated seconds from rest, through ``cli.main`` in this
process (the interpreter's start-up, 1-2 s, is not the model's), with the CSV written,
with an NPZ written and with no file, against the baseline sampling alike (LSODA 1e-6,
events at the vane passages, the states at every 1 ms), per simulated second from the
difference between runs of ``--seconds`` and of a fifth of it (so that a call's
start-up and the first moments from rest cancel); and where the time goes: the
integration without samples, the samples, the CSV formatting by the compiled writer and
by the csv module (the writer before issue 29; its row is the "before" of the CSV run).
Each variant once per round, the rounds repeated and the best of each kept, so that all
saw the same load; wall time, and the process's CPU time beside it (what a loaded
machine inflates less: the time the process ran, not the time it waited for a core).
Target: simulate with the CSV >= 50x the baseline.

Usage: python bench/offline.py [--output out/bench/offline.csv] [--repeat 3] [--seconds 10]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from airmotor_sim import cli
from airmotor_sim.harness.host import best_time, load_average, machine
from airmotor_sim.offline.accuracy import (
    BASELINE_RTOL,
    BENCH_COMMAND,
    BENCH_DURATION,
    BENCH_TIMES,
    PACKAGE_SOLVERS,
    REFERENCE_RTOL,
    adaptive_run,
    package_run,
    run_errors,
)
from airmotor_sim.offline.simulate import (
    CSV_COLUMNS,
    SolverConfig,
    simulate,
    write_csv,
    write_npz,
)
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.params import MotorParams

#: The package's solvers of the table, by label: the offline default, a tight tolerance
#: and the node's integrator.
SOLVERS = {**PACKAGE_SOLVERS, 'BS3 1e-9 (tight)': SolverConfig(rtol=1e-9, atol=1e-9)}


#: The motors of both tables.
MOTORS = [(vanes, transition) for vanes in (4, 8, 16) for transition in ('paper', 'conservative')]


def _cli(argv: list[str]) -> Callable[[], None]:
    """``python -m airmotor_sim`` with ``argv`` in this process, its output swallowed."""
    def run() -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            if cli.main(argv) != 0:
                raise RuntimeError(f'simulate {argv} failed')
    return run


def simulate_rows(seconds: float, repeat: int) -> list[tuple]:
    """The second table: simulate through the CLI and its parts against the baseline.

    The runs of the CLI and the baseline are timed over ``seconds`` and over a fifth of
    it, and their cost per simulated second is the difference over the difference of
    the durations: what the start-up of a call costs (the CLI's argument parser alone
    takes some 15 ms) and the first moments from rest cancel. The parts are timed over
    ``seconds``.
    """
    short = seconds / 5.0
    rows = []
    with tempfile.TemporaryDirectory() as directory:
        out = Path(directory)
        for vanes, transition in MOTORS:
            params = MotorParams(vanes=vanes, vane_transition=transition)

            def runs(duration: float) -> dict[str, Callable[[], object]]:
                model = ['simulate', '--duration', f'{duration:g}', '--valve-a', '0.002',
                         '--valve-b', '-0.002', '--set', f'vanes={vanes}', '--set',
                         f'vane_transition={transition}']
                times = np.arange(1, round(duration * 1e3) + 1) * 1e-3
                return {
                    f'solve_ivp LSODA {BASELINE_RTOL:g}, 1 ms samples (baseline)':
                        lambda: adaptive_run(params, BENCH_COMMAND, times, BASELINE_RTOL),
                    'simulate --output run.csv': _cli(model + ['--output', str(out / 'r.csv')]),
                    'simulate --output run.npz': _cli(model + ['--output', str(out / 'r.npz')]),
                    'simulate, no file': _cli(model)}

            run = simulate(params, BENCH_COMMAND, seconds)
            data = np.column_stack([run[name] for name in CSV_COLUMNS])
            parts: dict[str, Callable[[], object]] = {
                'part: integration, no samples': lambda: simulate(
                    params, BENCH_COMMAND, seconds, SolverConfig(sample_interval=seconds)),
                'part: integration with 1 ms samples': lambda: simulate(
                    params, BENCH_COMMAND, seconds),
                'part: CSV, compiled writer': lambda: write_csv(run, out / 'w.csv'),
                'part: CSV, csv module (before)': lambda: write_table_csv(
                    out / 'o.csv', CSV_COLUMNS, data.tolist()),
                'part: NPZ': lambda: write_npz(run, out / 'w.npz'),
            }
            long_runs, short_runs = runs(seconds), runs(short)
            timed = {**{(label, 'long'): f for label, f in long_runs.items()},
                     **{(label, 'short'): f for label, f in short_runs.items()},
                     **{(label, 'long'): f for label, f in parts.items()}}
            for function in timed.values():            # load kernels, warm the caches
                function()
            wall = dict.fromkeys(timed, float('inf'))
            cpu = dict.fromkeys(timed, float('inf'))
            for _ in range(repeat):
                for key, function in timed.items():
                    start, start_cpu = time.perf_counter(), time.process_time()
                    function()
                    wall[key] = min(wall[key], time.perf_counter() - start)
                    cpu[key] = min(cpu[key], time.process_time() - start_cpu)
            costs = []
            for best in (wall, cpu):
                cost = {label: (best[label, 'long'] - best[label, 'short']) / (seconds - short)
                        for label in long_runs}
                cost.update({label: best[label, 'long'] / seconds for label in parts})
                costs.append(cost)
            base_wall, base_cpu = (cost[next(iter(long_runs))] for cost in costs)
            for label in costs[0]:
                rows.append((vanes, transition, label, costs[0][label] * 1e3,
                             base_wall / costs[0][label], costs[1][label] * 1e3,
                             base_cpu / costs[1][label]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='out/bench/offline.csv')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='simulated time of the second table (default 10; each run '
                             'also over a fifth of it)')
    args = parser.parse_args()
    print(f'{machine()}; best of {args.repeat}; {load_average()}')
    header = ('vanes', 'transition', 'solver', 'wall_ms_per_sim_s', 'speedup_vs_baseline',
              'mean_speed_rel_error', 'max_p_a_error_Pa')
    rows = []
    package_run(MotorParams(), SolverConfig())     # load the compiled kernels
    for vanes, transition in MOTORS:
        params = MotorParams(vanes=vanes, vane_transition=transition)
        reference = adaptive_run(params, BENCH_COMMAND, BENCH_TIMES, REFERENCE_RTOL)
        t_base, baseline = best_time(
            lambda: adaptive_run(params, BENCH_COMMAND, BENCH_TIMES, BASELINE_RTOL),
            args.repeat)
        runs = [(f'solve_ivp LSODA {BASELINE_RTOL:g}', t_base, baseline)]
        for label, solver in SOLVERS.items():
            wall, run = best_time(lambda solver=solver: package_run(params, solver), args.repeat)
            runs.append((label, wall, run))
        for solver, wall, run in runs:
            rows.append((vanes, transition, solver, wall / BENCH_DURATION * 1e3,
                         t_base / wall, *run_errors(run, reference)))
    print_table(header, [(str(r[0]), r[1], r[2], f'{r[3]:.2f}', f'{r[4]:.1f}x', f'{r[5]:.1e}',
                          f'{r[6]:.1f}') for r in rows])
    print(f'wrote {write_table_csv(args.output, header, rows)}')
    print(f'\nsimulate at 1 ms samples, {args.seconds:g} s from rest; {load_average()}')
    cli_header = ('vanes', 'transition', 'run', 'wall_ms_per_sim_s', 'speedup_vs_baseline',
                  'cpu_ms_per_sim_s', 'cpu_speedup_vs_baseline')
    cli_rows = simulate_rows(args.seconds, args.repeat)
    print_table(cli_header, [(str(r[0]), r[1], r[2], f'{r[3]:.2f}', f'{r[4]:.1f}x',
                              f'{r[5]:.2f}', f'{r[6]:.1f}x') for r in cli_rows])
    second = Path(args.output).with_name(Path(args.output).stem + '_simulate.csv')
    print(f'wrote {write_table_csv(second, cli_header, cli_rows)}')


if __name__ == '__main__':
    main()
