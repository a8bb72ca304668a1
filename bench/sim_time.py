"""Benchmark of issue 9: simulated time, real-time factors and lockstep.

Three tables, all with the installed nodes as processes:

1. motor_node alone (valves +2 mm / -2 mm held by this process): the real-time
   factor it achieves and its CPU share of one core, on the node clock (the baseline:
   ``publish_clock`` false) and on its simulated clock at ``real_time_factor`` 1, 5
   and 0 (as fast as possible), at the default 1 kHz physics and at 200 Hz. The
   factor is the motor's own figure from /diagnostics over the last report window.
2. The free-running closed loop (speed_controller with ``use_sim_time`` on its timer)
   stepping 0 -> 40 rad/s, at factors 1 and 5, physics and control at 100 Hz: the
   step figures against issue 5's targets. Settling is timed from the first sample
   at 10 % of the step, because the setpoint reaches the controller at a simulated
   time this process cannot pin down.
3. The lockstep closed loop (the same step from the controller's initial setpoint,
   200 Hz) at factors 0, 1 and 5: achieved factor (simulated over wall time of the
   run), step figures, and whether the joint_states equal those of the factor-0 run.
4. What ``ros2 launch airmotor_sim airmotor.launch.py real_time_factor:=F record:=true``
   runs: the shipped params files and rates (physics 1 kHz, joint_states 100 Hz,
   control 200 Hz), the controller on ``/clock`` and the recorder on simulated time, at
   factors 1, 2, 3 and 5, stepping 0 -> 40 rad/s: the factor the motor achieves, the
   controller's command rate in simulated time against its 200 Hz, the longest gap
   between valve commands (simulated s) against the motor's 0.5 s ``command_timeout``,
   and the step figures. The baseline is factor 1.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/sim_time.py [--seconds 4] [--output out/bench/sim_time.csv]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context

from airmotor_sim.evaluation.metrics import step_figures
from airmotor_sim.evaluation.scenario import TARGETS, Event, Scenario
from airmotor_sim.harness.flooding import Flooder, wait_for_report
from airmotor_sim.harness.host import machine, process_cpu_seconds
from airmotor_sim.harness.dds_loop import (
    ScenarioDriver,
    play_scenario,
    run_lockstep,
    run_scenario,
)
from airmotor_sim.harness.processes import (
    NodeProcess,
    shipped_config,
    start_loop,
    stopped_afterwards,
)
from airmotor_sim.offline.tables import print_table, write_table_csv

SETPOINT = 40.0


def motor_alone(context: Context, seconds: float, extra: list[str]) -> tuple[str, float]:
    """Run motor_node for ``seconds`` with the valves open; return (factor, CPU share)."""
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                       *extra])
    driver = Flooder(context)
    try:
        wait_for_report(driver.reports)
        start_cpu, start = process_cpu_seconds(motor.process.pid), time.monotonic()
        driver.run(seconds, 10.0)             # valves held open at 10 Hz
        share = (process_cpu_seconds(motor.process.pid) - start_cpu) / (time.monotonic() - start)
        factor = driver.reports[-1].get('real time factor', 'n/a')
    finally:
        driver.destroy()
        motor.stop()
    return factor, share


def launch_set(context: Context, factor: float, seconds: float) -> list[str]:
    """Run motor, controller and recorder as the launch file does at ``factor``.

    Returns the row of table 4: achieved factor, command rate (Hz of simulated time),
    longest command gap (simulated s) and the step figures.
    """
    scenario = Scenario(duration=seconds, events=(Event(0.0, setpoint=SETPOINT),))
    with tempfile.TemporaryDirectory() as scratch:
        recorder = NodeProcess('record', args=['-o', str(Path(scratch) / 'bag'),
                                                '--use-sim-time'])
        processes = start_loop(
            motor_args=['-p', 'publish_clock:=true', '-p', f'real_time_factor:={factor}'],
            controller_args=['-p', 'use_sim_time:=true'])
        driver = ScenarioDriver(context, use_sim_time=True)
        try:
            with stopped_afterwards([*processes, recorder]):
                driver.wait_for_loop(recorders=1)
                start = driver.now()
                run = play_scenario(driver, scenario, vanes=8)
                achieved = driver.diagnostics.get('real time factor', 'n/a')
        finally:
            driver.destroy()
    times = np.array([t for t, _ in driver.commands if start <= t <= start + seconds])
    rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0
    gap = float(np.max(np.diff(times))) if len(times) > 1 else float('inf')
    figures, _ = rise_aligned(run, SETPOINT)
    return [achieved, f'{rate:.0f}', f'{gap:.3f}', *figures_row(figures)]


def rise_aligned(run, target: float):
    """Step figures timed from the first sample at 10 % of the step."""
    t10 = float(run.t[np.argmax(run.omega >= 0.1 * target)])
    return step_figures(run, t10, float(run.t[-1]), 0.0, target), t10


def figures_row(figures) -> list[str]:
    ok = (figures.settling_time <= TARGETS['settling_time']
          and figures.overshoot <= TARGETS['overshoot']
          and abs(figures.steady_state_error) <= TARGETS['steady_state_error'])
    return [f'{figures.settling_time:.3f}', f'{figures.overshoot:.1f}',
            f'{figures.steady_state_error:+.2f}', 'yes' if ok else 'NO']


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=4.0,
                        help='wall time per motor-alone row, s')
    parser.add_argument('--output', default='out/bench/sim_time.csv')
    parser.add_argument('--tables', default='1234',
                        help='which tables to run, e.g. 4 (default: all)')
    options = parser.parse_args()
    print(f'machine: {machine()}')
    context = Context()
    rclpy.init(context=context)
    rows = []

    if '1' in options.tables:
        print('\n1. motor_node alone: achieved real-time factor and CPU')
        cases = [('node clock (baseline)', []),
                 ('sim, factor 1', ['-p', 'publish_clock:=true']),
                 ('sim, factor 5', ['-p', 'publish_clock:=true', '-p', 'real_time_factor:=5.0']),
                 ('sim, factor 0', ['-p', 'publish_clock:=true', '-p', 'real_time_factor:=0.0']),
                 ('sim, factor 0, physics 200 Hz', ['-p', 'publish_clock:=true', '-p',
                                                    'real_time_factor:=0.0', '-p',
                                                    'physics_rate:=200.0'])]
        table = []
        for name, extra in cases:
            factor, share = motor_alone(context, options.seconds, extra)
            table.append([name, factor, f'{100 * share:.0f}'])
            rows.append(['motor alone', name, factor, f'{share:.3f}', '', '', '', ''])
        print_table(['case', 'achieved factor', 'CPU %'], table)

    if '2' in options.tables:
        print('\n2. free-running closed loop on /clock (physics and control 100 Hz), '
              'step 0 -> 40 rad/s')
        scenario = Scenario(duration=1.5, events=(Event(0.0, setpoint=SETPOINT),))
        table = []
        for factor in (1.0, 5.0):
            run, _ = run_scenario(
                context, scenario,
                motor_args=['-p', 'publish_clock:=true', '-p', f'real_time_factor:={factor}',
                            '-p', 'physics_rate:=100.0'],
                controller_args=['-p', 'use_sim_time:=true', '-p', 'control_rate:=100.0'],
                use_sim_time=True)
            figures, _ = rise_aligned(run, SETPOINT)
            table.append([f'{factor:g}', *figures_row(figures)])
            rows.append(['free-running', f'factor {factor:g}', '', '', *figures_row(figures)])
        print_table(['factor', 'settling s (from 10 %)', 'overshoot %', 'ss error %',
                     'targets met'], table)

    if '3' in options.tables:
        print('\n3. lockstep closed loop (200 Hz), step 0 -> 40 rad/s over 1.5 s')
        table, reference = [], None
        for factor in (0.0, 1.0, 5.0):
            run = run_lockstep(context, duration=1.5, setpoint=SETPOINT, real_time_factor=factor)
            reference = reference or run.states
            figures = step_figures(run.result(SETPOINT, vanes=8), 0.0, 1.5, 0.0, SETPOINT)
            achieved = f'{1.5 / run.wall_time:.2f}'
            same = 'yes' if run.states == reference else 'NO'
            table.append([f'{factor:g}', achieved, *figures_row(figures), same])
            rows.append(['lockstep', f'factor {factor:g}', achieved, '', *figures_row(figures)])
        print_table(['factor', 'achieved', 'settling s', 'overshoot %', 'ss error %',
                     'targets met', 'same as factor 0'], table)

    if '4' in options.tables:
        print('\n4. the launch file with record:=true (shipped rates: physics 1 kHz, '
              'joint_states 100 Hz, control 200 Hz), step 0 -> 40 rad/s')
        table = []
        for factor in (1.0, 2.0, 3.0, 5.0):
            row = launch_set(context, factor, 3.0)
            table.append([f'{factor:g}', *row])
            rows.append(['launch with recorder', f'factor {factor:g}', row[0], '', *row[3:]])
        print_table(['factor', 'achieved', 'commands Hz (of 200)', 'longest gap s (timeout 0.5)',
                     'settling s (from 10 %)', 'overshoot %', 'ss error %', 'targets met'], table)

    rclpy.shutdown(context=context)
    written = write_table_csv(options.output, [
        'table', 'case', 'achieved factor', 'cpu share', 'settling s', 'overshoot %',
        'steady-state error %', 'targets met'], rows)
    print(f'wrote {written}')


if __name__ == '__main__':
    main()
