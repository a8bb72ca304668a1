"""Benchmark 1 of issue 7: one motor offline, the package's integrator against solve_ivp.

For N = 4, 8, 16 and both vane transitions, 1 s from rest with valve A at +2 mm and valve
B at -2 mm, sampled every 1 ms:

- ``fixed``: the package's FixedStepIntegrator (max_step 1e-4 s), as the node uses it;
- ``baseline``: scipy.integrate.solve_ivp (LSODA, rtol 1e-6) with terminal events at the
  vane passages over the same right-hand side, what a user would otherwise write;
- ``reference``: the same adaptive solver at rtol 1e-10, the accuracy reference.

Printed and written as CSV: wall time per simulated second, the speed-up over the
baseline, and the errors against the reference (relative mean speed over the second half,
max |p_a - p_a_ref|). Targets: >= 10x faster than the baseline, mean-speed error <= 1e-3,
pressure error <= 1 kPa.

Usage: python bench/offline.py [--output bench/results/offline.csv] [--repeat 3]
"""

from __future__ import annotations

import argparse
import csv
import platform
import time
from pathlib import Path

import numpy as np

from airmotor_sim.integrators import AdaptiveIntegrator, FixedStepIntegrator
from airmotor_sim.model import AirMotorModel, ValveCommand
from airmotor_sim.params import MotorParams

COMMAND = ValveCommand(0.002, -0.002)
DURATION = 1.0
SAMPLE = 1e-3


def run_fixed(model: AirMotorModel) -> np.ndarray:
    integrator = FixedStepIntegrator(model, max_step=1e-4)
    state = model.initial_state()
    rows = []
    for _ in range(int(round(DURATION / SAMPLE))):
        state = integrator.advance(state, COMMAND, SAMPLE)
        rows.append((state.t, state.omega, state.p_a))
    return np.array(rows)


def run_adaptive(model: AirMotorModel, rtol: float) -> np.ndarray:
    times = np.arange(1, int(round(DURATION / SAMPLE)) + 1) * SAMPLE
    states = AdaptiveIntegrator(model, method='LSODA', rtol=rtol).trajectory(
        model.initial_state(), COMMAND, times)
    return np.array([(s.t, s.omega, s.p_a) for s in states])


def timed(function, repeat: int) -> tuple[float, np.ndarray]:
    best, result = float('inf'), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def errors(run: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    half = run[:, 0] >= DURATION / 2
    mean_ref = reference[half, 1].mean()
    speed_error = abs(run[half, 1].mean() - mean_ref) / abs(mean_ref)
    pressure_error = float(np.max(np.abs(run[:, 2] - reference[:, 2])))
    return float(speed_error), pressure_error


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='bench/results/offline.csv')
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    print(f'machine: {platform.processor() or platform.machine()}, '
          f'Python {platform.python_version()}; best of {args.repeat}')
    header = ('vanes', 'transition', 'solver', 'wall_s_per_sim_s', 'speedup_vs_baseline',
              'mean_speed_rel_error', 'max_p_a_error_Pa')
    rows = []
    for vanes in (4, 8, 16):
        for transition in ('paper', 'conservative'):
            model = AirMotorModel(MotorParams(vanes=vanes, vane_transition=transition)
                                  .validated())
            _, reference = timed(lambda: run_adaptive(model, 1e-10), 1)
            t_base, baseline = timed(lambda: run_adaptive(model, 1e-6), args.repeat)
            t_fixed, fixed = timed(lambda: run_fixed(model), args.repeat)
            for solver, wall, run in (('baseline LSODA 1e-6', t_base, baseline),
                                      ('fixed RK4 1e-4', t_fixed, fixed)):
                speed_error, pressure_error = errors(run, reference)
                rows.append((vanes, transition, solver, wall / DURATION, t_base / wall,
                             speed_error, pressure_error))
    widths = (5, 12, 20, 16, 19, 20, 16)
    print(' '.join(f'{h[:w]:>{w}}' for h, w in zip(header, widths)))
    for row in rows:
        cells = (f'{row[0]}', row[1], row[2], f'{row[3] * 1e3:.2f} ms', f'{row[4]:.2f}x',
                 f'{row[5]:.2e}', f'{row[6]:.1f}')
        print(' '.join(f'{c:>{w}}' for c, w in zip(cells, widths)))
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(rows)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
