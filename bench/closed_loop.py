"""Closed-loop figures of the tuned speed controller for N = 4, 8 and 16, with targets.

Runs the scenario of :data:`airmotor_sim.evaluation.scenario.STANDARD_SCENARIO` (0 -> 40
rad/s, -1 N m load, stop and rest, 0 -> -30 rad/s, +1 N m load) offline and deterministic, model
and PID in one process:

- ``PID``: the defaults of config/speed_controller.yaml, feedback every sample;
- ``PID, fb 100 Hz +5 ms`` and ``+15 ms``: the same, fed as over DDS from
  motor_node's 100 Hz joint_states, each measurement 5 ms or 15 ms old on arrival;
- ``open loop``: the baseline, measured in the same run: each setpoint gets the fixed
  valve opening the PID settled at (no feedback), so the load steps show what the
  integral removes;
- ``DDS: two nodes`` (with ``--ros``): the installed motor_node and speed_controller
  as processes with the shipped params files, the scenario played in real time by a
  recorder node over DDS (ROS_DOMAIN_ID from the environment); the figures come from
  the recorded joint_states and include the latency of the setpoint message. CPU is
  not given for it (it runs in real time).

Prints one table, the targets on top, and writes the figures as CSV.
Usage: python -P bench/closed_loop.py [--ros] [--output out/bench/closed_loop.csv]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from airmotor_sim.control.speed_loop import ControllerConfig, LoopOutput, valve_commands
from airmotor_sim.evaluation.metrics import StandardFigures, measure_standard
from airmotor_sim.evaluation.runners import ClosedLoopResult, run_closed_loop, run_loop
from airmotor_sim.evaluation.scenario import STANDARD_SCENARIO, TARGETS
from airmotor_sim.offline.tables import write_table_csv
from airmotor_sim.physics.params import MotorParams

VANES = (4, 8, 16)
COLUMNS = ('N', 'case', 'settle_fwd_s', 'overshoot_fwd_pct', 'sse_fwd_pct', 'ripple_fwd_rad_s',
           'recovery_fwd_s', 'load_error_fwd_pct', 'rest_peak_rad_s', 'rest_breakaways',
           'settle_bwd_s', 'overshoot_bwd_pct', 'sse_bwd_pct', 'recovery_bwd_s',
           'load_error_bwd_pct', 'cpu_s_per_sim_s')


class OpenLoop:
    """Baseline: a fixed opening for each setpoint, valve_a = u, valve_b = -u."""

    def __init__(self, openings: dict[float, float]) -> None:
        self._openings = openings
        self._u = 0.0

    def set_setpoint(self, speed: float) -> None:
        self._u = self._openings[speed]

    def measure(self, speed: float, t: float) -> None:
        pass

    def step(self, t: float) -> LoopOutput:
        return LoopOutput(*valve_commands(self._u), self._u, 'open_loop')


def run_over_dds(vanes: int) -> ClosedLoopResult:
    """Play the standard scenario on motor_node and speed_controller; the recording."""
    import rclpy
    from rclpy.context import Context

    from airmotor_sim.harness.dds_loop import run_scenario

    context = Context()
    rclpy.init(context=context)
    try:
        run, diagnostics = run_scenario(context, STANDARD_SCENARIO, vanes=vanes)
    finally:
        rclpy.shutdown(context=context)
    print(f"N = {vanes} over DDS: motor_node late ticks {diagnostics.get('late ticks', '?')}, "
          f"dropped time {diagnostics.get('dropped time [s]', '?')} s")
    return run


def settled_opening(run: ClosedLoopResult, t0: float, t1: float) -> float:
    """Mean output of a run over [t0, t1): the opening the PID needed there."""
    return float(np.mean(run.u[(run.t >= t0) & (run.t < t1)]))


def row(vanes: int, case: str, f: StandardFigures, cpu: float) -> list:
    return [vanes, case, f.forward.settling_time, f.forward.overshoot,
            f.forward.steady_state_error, f.forward.ripple, f.forward_recovery,
            f.forward_load_error, f.rest.peak_speed, f.rest.breakaways,
            f.backward.settling_time, f.backward.overshoot, f.backward.steady_state_error,
            f.backward_recovery, f.backward_load_error, cpu]


def timed(function, *args, **kwargs):
    start = time.process_time()
    result = function(*args, **kwargs)
    return result, (time.process_time() - start) / STANDARD_SCENARIO.duration


def fmt(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(value)
    if math.isinf(value):
        return 'never'
    if math.isnan(value):
        return '-'
    return f'{value:.3f}' if abs(value) < 100 else f'{value:.0f}'


def print_table(rows: list[list]) -> None:
    headers = ('N', 'case', 'fwd t_s', 'os %', 'sse %', 'ripple', 'load rec', 'load err %',
               'rest pk', 'brkaway', 'bwd t_s', 'os %', 'sse %', 'load rec', 'load err %',
               'CPU/sim s')
    targets = ['', 'target', f"<={TARGETS['settling_time']:g}", f"<={TARGETS['overshoot']:g}",
               f"+-{TARGETS['steady_state_error']:g}", '', f"<={TARGETS['recovery_time']:g}", '',
               f"<={TARGETS['rest_speed']:g}", f"{TARGETS['rest_breakaways']}",
               f"<={TARGETS['settling_time']:g}", f"<={TARGETS['overshoot']:g}",
               f"+-{TARGETS['steady_state_error']:g}", f"<={TARGETS['recovery_time']:g}", '',
               '']
    table = [list(headers), targets] + [[fmt(v) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(headers))]
    for i, line in enumerate(table):
        print('  '.join(cell.rjust(w) if j != 1 else cell.ljust(w)
                        for j, (cell, w) in enumerate(zip(line, widths))))
        if i == 1:
            print('  '.join('-' * w for w in widths))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='out/bench/closed_loop.csv', metavar='FILE',
                        help='where to write the figures (default out/bench/closed_loop.csv)')
    parser.add_argument('--ros', action='store_true',
                        help='also run the two real nodes over DDS (about 10 s per N)')
    args = parser.parse_args()
    config = ControllerConfig()
    print(f'speed controller defaults: kp = {config.kp:g} m/(rad/s), ki = {config.ki:g} m/rad, '
          f'kd = {config.kd:g} m s^2/rad, T_f = {config.derivative_filter_time:g} s, '
          f'{config.control_rate:g} Hz')
    print('speeds are averaged over one vane pitch (settling, overshoot, recovery) or over '
          'whole pitches (errors); ripple is the instantaneous peak-to-peak at 40 rad/s; '
          'times in s, speeds in rad/s')
    rows = []
    for vanes in VANES:
        params = MotorParams(vanes=vanes).validated()
        run, cpu = timed(run_closed_loop, params, config, STANDARD_SCENARIO)
        rows.append(row(vanes, 'PID', measure_standard(run), cpu))
        for lag in (1, 3):
            late, cpu_late = timed(run_closed_loop, params, config, STANDARD_SCENARIO,
                                   feedback_every=2, feedback_lag=lag)
            age = lag * 1000.0 / config.control_rate
            rows.append(row(vanes, f'PID, fb 100 Hz +{age:g} ms', measure_standard(late),
                            cpu_late))
        openings = {0.0: 0.0, 40.0: settled_opening(run, 0.6, 1.0),
                    -30.0: settled_opening(run, 5.5, 5.9)}
        baseline, cpu_open = timed(run_loop, params, OpenLoop(openings),
                                   1.0 / config.control_rate, STANDARD_SCENARIO)
        rows.append(row(vanes, 'open loop (baseline)', measure_standard(baseline), cpu_open))
        if args.ros:
            rows.append(row(vanes, 'DDS: two nodes', measure_standard(run_over_dds(vanes)),
                            math.nan))
    print_table(rows)
    print(f'wrote {write_table_csv(args.output, COLUMNS, rows)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
