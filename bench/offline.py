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

Usage: python bench/offline.py [--output out/bench/offline.csv] [--repeat 3]
"""

from __future__ import annotations

import argparse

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
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.params import MotorParams

#: The package's solvers of the table, by label: the offline default, a tight tolerance
#: and the node's integrator.
SOLVERS = {**PACKAGE_SOLVERS, 'BS3 1e-9 (tight)': SolverConfig(rtol=1e-9, atol=1e-9)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='out/bench/offline.csv')
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    print(f'{machine()}; best of {args.repeat}; {load_average()}')
    header = ('vanes', 'transition', 'solver', 'wall_ms_per_sim_s', 'speedup_vs_baseline',
              'mean_speed_rel_error', 'max_p_a_error_Pa')
    rows = []
    package_run(MotorParams(), SolverConfig())     # load the compiled kernels
    for vanes in (4, 8, 16):
        for transition in ('paper', 'conservative'):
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


if __name__ == '__main__':
    main()
