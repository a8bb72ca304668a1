"""Benchmark 4 of issue 7 (offline part): cost per simulated second against N and H.

One motor, 1 s from rest, valves +2 mm / -2 mm, simulated by the package's offline
simulator with the node's integrator (RK4, max_step 1e-4 s) and at the offline default
(BS3, rtol = atol = 1e-6):

- the exact model for N = 3 ... 64: the number of RK4 steps is set by max_step, but
  each vane passage adds the few sub-steps that locate it, N times per revolution;
- the Fourier model at N = 8 for H = 1 ... 100 harmonics: the series costs O(H) per
  right-hand side.

The baseline of the same run is the exact model at N = 8 with the same solver.

Usage: python bench/scaling.py [--output out/bench/scaling.csv] [--repeat 3]
"""

from __future__ import annotations

import argparse

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.host import best_time, load_average, machine
from airmotor_sim.offline.simulate import SolverConfig, simulate
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

COMMAND = ValveCommand(0.002, -0.002)


#: The solvers of the table, by label.
SOLVERS = {'RK4 node (max_step 1e-3)': SolverConfig(method='rk4', max_step=NodeConfig().max_step),
           'BS3 1e-6 (offline default)': SolverConfig()}


def cost(params: MotorParams, repeat: int, solver: SolverConfig) -> tuple[float, float]:
    """Return (wall ms per simulated second, mean speed) of a 1 s run."""
    wall, result = best_time(lambda: simulate(params, COMMAND, 1.0, solver), repeat)
    return wall * 1e3, float(result['omega'][500:].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='out/bench/scaling.csv')
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    print(f'{machine()}; best of {args.repeat}; {load_average()}')
    simulate(MotorParams(), COMMAND, 0.01)          # load the compiled kernel
    rows = []
    for label, solver in SOLVERS.items():
        baseline, _ = cost(MotorParams(), args.repeat, solver)
        for vanes in (3, 4, 5, 6, 8, 12, 16, 24, 32, 48, 64):
            wall, speed = cost(MotorParams(vanes=vanes), args.repeat, solver)
            rows.append((label, 'exact', vanes, 0, wall, wall / baseline, speed))
        for harmonics in (1, 3, 10, 30, 100):
            params = MotorParams(volume_model='fourier', fourier_harmonics=harmonics)
            wall, speed = cost(params, args.repeat, solver)
            rows.append((label, 'fourier', 8, harmonics, wall, wall / baseline, speed))
    header = ('solver', 'volume_model', 'vanes', 'harmonics', 'wall_ms_per_sim_s',
              'relative_to_N8_exact', 'mean_speed_rad_s')
    print_table(header, [(r[0], r[1], str(r[2]), str(r[3]), f'{r[4]:.2f}', f'{r[5]:.2f}',
                          f'{r[6]:.2f}') for r in rows])
    print(f'wrote {write_table_csv(args.output, header, rows)}')


if __name__ == '__main__':
    main()
