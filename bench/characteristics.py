"""Benchmark of issue 17: catalogue characteristics and calibration to a datasheet.

- ``characteristics``: 5 supply pressures (3 to 7 bar gauge) x 20 load points and the
  held rotor at 24 angles, for the paper's motor (config/motor.yaml) and the realistic
  profile (config/motor_realistic.yaml), on all CPUs. Baseline, same run: the same
  measurement on one worker thread (what a serial loop over the points would take).
- ``calibrate``: the presets' sheets (config/datasheets/) and config/example_datasheet.yaml
  from the realistic profile, on all CPUs and on one worker. Target of issue 28: at most
  60 s for a sheet on 2 cores (an unloaded machine). Baseline, same run: one parameter
  set's measurement (the scaled motor at the rated pressure and at 4 bar gauge, as the
  fit measures it: :func:`evaluate`), so that
  the fit's time is also given as a multiple of its evaluations' cost, and the
  calibration's CPU time (on a loaded machine what the work costs; unloaded, the wall
  time on 2 cores is about the CPU time over the threads' gain).

Wall times exclude the interpreter's and the compiled kernels' start-up (a warm-up run
first). Usage: python bench/characteristics.py [--output out/bench/characteristics.csv]
"""

from __future__ import annotations

import argparse
import os
import time

from airmotor_sim.characteristics.calibrate import calibrate, evaluate
from airmotor_sim.characteristics.scaling import design_params, start_design
from airmotor_sim.characteristics.datasheet import read_datasheet
from airmotor_sim.characteristics.measure import measure_characteristics
from airmotor_sim.cli import load_params
from airmotor_sim.harness.host import load_average, machine
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.offline.tables import print_table, write_table_csv

PRESSURES = [g * 1e5 + 101325.0 for g in (3.0, 4.0, 5.0, 6.3, 7.0)]


def timed(function) -> tuple[float, object]:
    """Return (wall time in s, result) of one call."""
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def cpu_timed(function) -> tuple[float, float, object]:
    """Return (wall time in s, CPU time of the process in s, result) of one call: on a
    loaded machine the CPU time, not the wall time, says what the work costs."""
    cpu = time.process_time()
    wall, result = timed(function)
    return wall, time.process_time() - cpu, result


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
    for name in ('datasheets/small_0.2kW.yaml', 'datasheets/medium_0.5kW.yaml',
                 'datasheets/large_3.5kW.yaml', 'example_datasheet.yaml'):
        sheet = read_datasheet(shipped_config(name), realistic)
        start = realistic.replace(supply_pressure=sheet.supply_pressure)
        scaled = design_params(start, start_design(sheet.figures, start))
        # The scaled motor at the rated pressure and the catalogue's 4 bar gauge.
        item = ((scaled, scaled.replace(supply_pressure=start.exhaust_pressure + 4e5)),
                (9, 9))
        one, _ = timed(lambda: evaluate(item))
        wall = {}
        for workers in (1, os.cpu_count() or 1):
            wall[workers], cpu, result = cpu_timed(
                lambda w=workers: calibrate(sheet, realistic, w))
            worst = max(abs(r) for r in result.residuals.values())
            rows.append(('calibrate', name, str(workers), f'{wall[workers]:.2f}',
                         f'{wall[1] / wall[workers]:.2f}',
                         f'{cpu:.1f} s CPU; {result.evaluations} sets ({result.stopped}) = '
                         f'{wall[workers] / one:.0f} x one set ({one:.3f} s); worst residual '
                         f'{worst:.2%}; {load_average()}'))
    header = ('task', 'input', 'workers', 'wall s', 'x 1 worker', 'note')
    print_table(header, rows)
    print(f'wrote {write_table_csv(args.output, header, rows)}')


if __name__ == '__main__':
    main()
