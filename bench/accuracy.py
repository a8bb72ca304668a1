"""Benchmark of issue 15: accuracy over the parameter envelope, without tuning a step.

``--motors`` random motors (seeded) drawn inside
:data:`airmotor_sim.offline.accuracy.PARAMETER_RANGES` (both vane transitions, a fifth
with the Fourier volumes, openings up to max_spool_displacement, a load torque), each
``--duration`` s from rest, sampled every 1 ms, against the reference (LSODA, rtol 1e-10,
events located). Per solver: the worst relative mean-speed error over the second half,
the worst pressure error at a sample (samples on either side of a vane passage of the
run and the reference left out, and counted), the worst speed error at a sample
(relative to the run's largest |omega|), how many motors miss a target (mean speed
1e-3, pressures 1 kPa) and the mean wall time per simulated second. Baseline of the same
run: solve_ivp LSODA at rtol 1e-6 over the same motors (time only).

Usage: python -P bench/accuracy.py [--motors 200] [--duration 0.3] [--seed 15]
       [--output out/bench/accuracy.csv]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.host import load_average, machine
from airmotor_sim.offline.accuracy import (
    BASELINE_RTOL,
    REFERENCE_RTOL,
    integrator_errors,
    random_case,
    reference_rows,
)
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.model import AirMotorModel

INTERVAL = 1e-3
#: The package's solvers of the table, by label.
SOLVERS = {
    'BS3 1e-6 (offline default)': SolverConfig(),
    'BS3 1e-9 (tight)': SolverConfig(rtol=1e-9, atol=1e-9),
    'RK4 max_step 1e-4 (the node before issue 15)': SolverConfig(method='rk4', max_step=1e-4),
    'RK4 node (max_step 1e-3)': SolverConfig(method='rk4', max_step=NodeConfig().max_step),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--motors', type=int, default=200)
    parser.add_argument('--duration', type=float, default=0.3)
    parser.add_argument('--seed', type=int, default=15)
    parser.add_argument('--output', default='out/bench/accuracy.csv')
    args = parser.parse_args()
    print(f'{machine()}; {args.motors} motors x {args.duration:g} s; {load_average()}')
    rng = np.random.default_rng(args.seed)
    cases = [random_case(rng) for _ in range(args.motors)]
    count = round(args.duration / INTERVAL)
    references = [reference_rows(case, INTERVAL, count, REFERENCE_RTOL) for case in cases]
    start = time.perf_counter()
    for case in cases:
        reference_rows(case, INTERVAL, count, BASELINE_RTOL)
    baseline = (time.perf_counter() - start) / (args.motors * args.duration)
    header = ('solver', 'worst_mean_speed_rel_error', 'worst_pressure_error_Pa',
              'worst_sample_speed_rel_error', 'motors_missing_a_target',
              'samples_left_out', 'wall_ms_per_sim_s', 'speedup_vs_baseline')
    rows = [(f'solve_ivp LSODA {BASELINE_RTOL:g} (baseline)', float('nan'), float('nan'),
             float('nan'), 0, 0, baseline * 1e3, 1.0)]
    SolverConfig().integrator(AirMotorModel(cases[0].params)).sample(
        AirMotorModel(cases[0].params).initial_state(), cases[0].command, INTERVAL, 2)
    for label, solver in SOLVERS.items():
        worst = [0.0, 0.0, 0.0]
        missing = left_out = 0
        wall = 0.0
        for case, reference in zip(cases, references):
            model = AirMotorModel(case.params)
            integrator = solver.integrator(model)
            start = time.perf_counter()
            integrator.sample(model.initial_state(), case.command, INTERVAL, count)
            wall += time.perf_counter() - start
            errors = integrator_errors(case, integrator, args.duration, INTERVAL, reference)
            worst = [max(worst[0], errors.mean_speed), max(worst[1], errors.pressure),
                     max(worst[2], errors.speed)]
            missing += errors.mean_speed > 1e-3 or errors.pressure > 1000.0
            left_out += errors.mismatched
        per_second = wall / (args.motors * args.duration)
        rows.append((label, *worst, missing, left_out, per_second * 1e3, baseline / per_second))
    print_table(header, [(r[0], f'{r[1]:.1e}', f'{r[2]:.0f}', f'{r[3]:.1e}', str(r[4]),
                          str(r[5]), f'{r[6]:.2f}', f'{r[7]:.1f}x') for r in rows])
    print(f'wrote {write_table_csv(args.output, header, rows)}')


if __name__ == '__main__':
    main()
