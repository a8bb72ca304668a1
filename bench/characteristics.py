"""Benchmark of issue 17: catalogue characteristics and calibration to a datasheet.

- ``characteristics``: 5 supply pressures (3 to 7 bar gauge) x 20 load points and the
  held rotor at 24 angles, for the paper's motor (config/motor.yaml) and the realistic
  profile (config/motor_realistic.yaml), on all CPUs. Baseline, same run: the same
  measurement on one worker thread (what a serial loop over the points would take).
- ``calibrate``: config/example_datasheet.yaml from the realistic profile, all CPUs and
  one worker. Target of the issue: within 30 s.

Wall times exclude the interpreter's and the compiled kernels' start-up (a warm-up run
first). Usage: python bench/characteristics.py [--output out/bench/characteristics.csv]
"""

from __future__ import annotations

import argparse
import os
import time

from airmotor_sim.characteristics.calibrate import calibrate
from airmotor_sim.characteristics.datasheet import read_datasheet
from airmotor_sim.characteristics.measure import measure_characteristics
from airmotor_sim.cli import load_params
from airmotor_sim.harness.host import machine
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.offline.tables import print_table, write_table_csv

PRESSURES = [g * 1e5 + 101325.0 for g in (3.0, 4.0, 5.0, 6.3, 7.0)]


def timed(function) -> tuple[float, object]:
    """Return (wall time in s, result) of one call."""
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='out/bench/characteristics.csv')
    args = parser.parse_args()
    print(machine())
    realistic = load_params(str(shipped_config('motor_realistic.yaml')), [])
    measure_characteristics(realistic, PRESSURES[:1], points=3)  # warm up the kernels
    rows = []
    for name in ('motor.yaml', 'motor_realistic.yaml'):
        params = load_params(str(shipped_config(name)), [])
        wall = {}
        for workers in (1, os.cpu_count() or 1):
            wall[workers], curves = timed(lambda w=workers: measure_characteristics(
                params, PRESSURES, workers=w))
        runs = sum(len(c.points) for c in curves)
        for workers, seconds in wall.items():
            rows.append(('characteristics', name, str(workers), f'{seconds:.2f}',
                         f'{wall[1] / seconds:.2f}', f'{runs} points'))
    sheet = read_datasheet(shipped_config('example_datasheet.yaml'), realistic)
    wall = {}
    for workers in (1, os.cpu_count() or 1):
        wall[workers], result = timed(lambda w=workers: calibrate(sheet, realistic, w))
        worst = max(abs(r) for r in result.residuals.values())
        rows.append(('calibrate', 'example_datasheet.yaml', str(workers),
                     f'{wall[workers]:.2f}', f'{wall[1] / wall[workers]:.2f}',
                     f'{result.evaluations} sets, worst residual {worst:.2%}'))
    header = ('task', 'input', 'workers', 'wall s', 'x 1 worker', 'note')
    print_table(header, rows)
    print(f'wrote {write_table_csv(args.output, header, rows)}')


if __name__ == '__main__':
    main()
